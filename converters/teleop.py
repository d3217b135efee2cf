"""Language-teleop episodes (this project's and the authors' released layout) -> LeRobotDataset v3.

Per frame: the camera image, the state (tool pose before the step + gripper, 1 open), the 8D
action, the person's (or STA's) ``supervision`` text, its ``motion_id`` (primitive index, -1
for a free-form amount), whether it came from augmentation, and task = instruction. The
authors' final "done" step of each episode moves nothing and is left out.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.utils.constants import ACTION, OBS_STATE
from PIL import Image
from tqdm import tqdm

from lerobot_clip_rt.data.episodes import (
    DONE,
    Step,
    complete_episode_directories,
    episode_directories,
    episode_meta,
    read_episode,
)
from lerobot_clip_rt.supervision import IMAGE_KEY, MOTION_ID_KEY, SUPERVISION_FEATURES, SUPERVISION_KEY, TASK_KEY
from lerobot_clip_rt.vocabulary import MotionVocabulary, gripper_states_before

from .writer import DatasetWriter, OutputConfig, image_feature

AUGMENTED_KEY = "augmented"


@dataclass
class TeleopConvertConfig(OutputConfig):
    # Collection roots (each holding raw/task_<i>/episode_<j>), e.g. teleop demos and STA output.
    inputs: list[Path] = field(default_factory=list)
    # Folder the LeRobotDataset (v3) is written to.
    output: Path = Path("outputs/dataset")
    # Dataset id (<user>/<name>) in its metadata and on the hub.
    repo_id: str = "local/clip_rt_tabletop"
    # Frame rate written to the dataset (the sim steps at 5 Hz).
    fps: int = 5
    # Resize camera frames to this square size; None keeps them as recorded.
    image_size: int | None = None
    # Source of steps that do not say (the authors' archives): teleop or augmented.
    default_source: str = "teleop"
    # Robot name stored in the dataset's metadata.
    robot_type: str = "ur5_sim"
    # Keep only episodes whose episode.json says the task succeeded (episodes without a
    # verdict, such as the authors' archives, are kept).
    successful_only: bool = False


def features(image_shape: tuple[int, int, int]) -> dict[str, dict]:
    return {
        IMAGE_KEY: image_feature(image_shape),
        OBS_STATE: {"dtype": "float32", "shape": (7,), "names": None},
        ACTION: {"dtype": "float32", "shape": (8,), "names": None},
        AUGMENTED_KEY: {"dtype": "int64", "shape": (1,), "names": None},
        **SUPERVISION_FEATURES,
    }


def _image(step: Step, size: int | None) -> np.ndarray:
    with Image.open(step.image_path) as image:
        image = image.convert("RGB")
        if size is not None and image.size != (size, size):
            image = image.resize((size, size), Image.Resampling.BICUBIC)
        return np.asarray(image)


def _frames(steps: list[Step], size: int | None) -> Iterator[dict]:
    actions = np.stack([s.action for s in steps])
    gripper_before = gripper_states_before(actions[:, 7])
    motion_ids = MotionVocabulary.default().match_actions(actions)
    for step, gripper, motion_id in zip(steps, gripper_before, motion_ids, strict=True):
        if step.prev_eef_pose.shape != (6,):
            raise ValueError(f"{step.name}.json: 'prev_eef_pose' must hold 6 numbers")
        yield {
            IMAGE_KEY: _image(step, size),
            OBS_STATE: np.append(step.prev_eef_pose, gripper).astype(np.float32),
            ACTION: step.action,
            AUGMENTED_KEY: np.array([int(step.source == "augmented")], dtype=np.int64),
            SUPERVISION_KEY: step.supervision,
            MOTION_ID_KEY: np.array([motion_id], dtype=np.int64),
            TASK_KEY: step.instruction,
        }


def convert(config: TeleopConvertConfig) -> dict[str, int]:
    """Convert every complete episode under ``config.inputs``; returns counts."""
    if config.default_source not in ("teleop", "augmented"):
        raise ValueError("--default_source must be 'teleop' or 'augmented'")
    found = sum(len(episode_directories(Path(root))) for root in config.inputs)
    if not found:
        raise ValueError(f"no episodes (raw/task_<i>/episode_<j>) under {[str(p) for p in config.inputs]}")
    episodes = [d for root in config.inputs for d in complete_episode_directories(Path(root))]
    skipped = found - len(episodes)
    if skipped:
        logging.warning("skipping %d incomplete episodes (collection was interrupted)", skipped)
    if not episodes:
        raise ValueError(f"all {found} episodes under {[str(p) for p in config.inputs]} are incomplete")
    failed = 0
    if config.successful_only:
        kept = [d for d in episodes if episode_meta(d).get("success", True)]
        failed, episodes = len(episodes) - len(kept), kept
        if not episodes:
            raise ValueError(f"none of the {found} episodes under {[str(p) for p in config.inputs]} succeeded")
    first = next(s for s in read_episode(episodes[0]) if s.supervision.lower() != DONE)
    shape = (config.image_size, config.image_size, 3) if config.image_size else _image(first, None).shape
    with DatasetWriter(config.output, config.repo_id, config.fps, features(shape), config.robot_type,
                       overwrite=config.overwrite, vocabulary=MotionVocabulary.default()) as writer:  # fmt: skip
        for directory in tqdm(episodes, desc="convert teleop", unit="episode"):
            steps = [s for s in read_episode(directory, config.default_source) if s.supervision.lower() != DONE]
            if steps and _image(steps[0], config.image_size).shape != shape:
                raise ValueError(f"{directory}: image shape differs from the first episode's {shape}; set --image_size")
            writer.add_episode(_frames(steps, config.image_size), where=str(directory))
        counts = {"episodes": writer.episodes, "frames": writer.frames, "skipped_incomplete": skipped}
        if config.successful_only:
            counts["skipped_unsuccessful"] = failed
    config.publish()
    return counts
