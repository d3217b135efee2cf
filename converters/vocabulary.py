"""Any LeRobotDataset -> the same dataset with CLIP-RT's supervision, from a vocabulary of its own actions.

CLIP-RT scores a list of motions named in words. A joint-position dataset (an SO-100/101 or Koch
arm recorded with lerobot-record) has no such list, and the paper's 8D end-effector primitives do
not fit its actions. As the paper's Appendix E-D does for LIBERO, each action dimension is
discretised by per-axis k-means, and every distinct discretised action becomes a primitive,
named with the dataset's action feature names ("shoulder_pan.pos +4.2, elbow_flex.pos -1.5,
gripper.pos 31.0").

With ``--relative_to_state=true`` (the default) the dimensions are discretised as offsets from
``observation.state``, the motion a joint target asks for, except those named in ``--absolute``
(the gripper); this is LeRobot's own relative-action convention (``RelativeActionsProcessorStep``),
so train with ``--policy.use_relative_actions=true`` and the policy adds the state back when it
acts. The recorded actions are kept as they are; the ``supervision`` and ``motion_id`` columns
name the primitive each frame is labelled with, and ``meta/clip_rt_vocabulary.json`` the list.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.dataset_tools import add_features
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.processor import RelativeActionsProcessorStep, TransitionKey
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_clip_rt.supervision import MOTION_ID_KEY, SUPERVISION_FEATURES, SUPERVISION_KEY
from lerobot_clip_rt.vocabulary import MotionVocabulary

from .discretize import discretize, distinct_texts, fit_discretizer
from .writer import IMAGES_ONLY_VIDEO_BACKEND, OutputConfig, publish_staged, read_columns, staging_folder


@dataclass
class VocabularyConvertConfig(OutputConfig):
    # The LeRobotDataset to label (the folder holding meta/ and data/).
    dataset: Path = Path("recorded")
    # Folder the labelled dataset is written to.
    output: Path = Path("outputs/dataset")
    repo_id: str = "local/clip_rt_vocabulary"
    # k-means centres per action dimension (the paper's Appendix E-D uses 8 to 128; 8 did best).
    k: int = 8
    # Discretise the offsets of the actions from observation.state (joint targets), not the actions.
    relative_to_state: bool = True
    # Action dimensions kept absolute with --relative_to_state (matched in their names, as LeRobot's
    # relative_exclude_joints are).
    absolute: list[str] = field(default_factory=lambda: ["gripper"])
    seed: int = 0

    def __post_init__(self) -> None:
        if self.k < 2:
            raise ValueError(f"--k must be at least 2, got {self.k}")


def relative_step(config: VocabularyConvertConfig, names: list[str]) -> RelativeActionsProcessorStep:
    """LeRobot's step that makes actions relative to the state, as the policy's preprocessor has it."""
    return RelativeActionsProcessorStep(enabled=config.relative_to_state, exclude_joints=list(config.absolute),
                                        action_names=names)  # fmt: skip


def _relative(step: RelativeActionsProcessorStep, actions: np.ndarray, state: np.ndarray) -> np.ndarray:
    observation = {OBS_STATE: torch.from_numpy(state)}
    transition = step({TransitionKey.OBSERVATION: observation, TransitionKey.ACTION: torch.from_numpy(actions)})
    return transition[TransitionKey.ACTION].numpy()


def describe(action: np.ndarray, names: list[str], relative: list[bool], decimals: int) -> str:
    """``name +offset`` for a relative dimension, ``name value`` for an absolute one (no "-0.0")."""
    values = [round(float(value), decimals) + 0.0 for value in action]
    return ", ".join(f"{name} {value:+.{decimals}f}" if rel else f"{name} {value:.{decimals}f}"
                     for name, value, rel in zip(names, values, relative, strict=True))  # fmt: skip


def convert(config: VocabularyConvertConfig) -> dict[str, float | int]:
    if config.output.exists() and not config.overwrite:
        raise FileExistsError(f"{config.output} already exists (pass --overwrite=true to replace it)")
    meta = LeRobotDatasetMetadata(config.repo_id, root=config.dataset)
    spec = meta.features.get(ACTION)
    if spec is None or len(spec["shape"]) != 1:
        raise ValueError(f"{config.dataset}: no 1D '{ACTION}' feature to derive a vocabulary from")
    if SUPERVISION_KEY in meta.features:
        raise ValueError(f"{config.dataset}: already has '{SUPERVISION_KEY}' (CLIP-RT trains on it as it is)")
    dim = spec["shape"][0]
    names = list(spec.get("names") or [f"{ACTION}_{i}" for i in range(dim)])
    needs_state = config.relative_to_state
    if needs_state and OBS_STATE not in meta.features:
        raise ValueError(f"{config.dataset}: --relative_to_state needs '{OBS_STATE}'; pass --relative_to_state=false")
    columns = read_columns(config.dataset, [ACTION, OBS_STATE] if needs_state else [ACTION])
    actions = columns[ACTION]
    step = relative_step(config, names)
    relative = [False] * dim
    if needs_state:
        actions = _relative(step, actions, columns[OBS_STATE])
        # the dimensions LeRobot's step made relative: those that a state of ones moves from zero
        ones = np.ones((1, columns[OBS_STATE].shape[1]), np.float32)
        relative = (_relative(step, np.zeros((1, dim), np.float32), ones)[0] != 0).tolist()
    discretized = discretize(actions, fit_discretizer(actions, config.k, config.seed)).astype(np.float32)
    distinct = np.unique(discretized, axis=0)
    texts = distinct_texts(distinct, lambda action, decimals: describe(action, names, relative, decimals))
    vocabulary = MotionVocabulary(tuple(texts), distinct)
    ids = vocabulary.match_actions(discretized)
    source = LeRobotDataset(config.repo_id, root=config.dataset, video_backend=IMAGES_ONLY_VIDEO_BACKEND)
    staging = staging_folder(config.output)
    supervision = np.array([texts[i] for i in ids], dtype=object)
    add_features(source, {SUPERVISION_KEY: (supervision, SUPERVISION_FEATURES[SUPERVISION_KEY]),
                          MOTION_ID_KEY: (ids.astype(np.int64), SUPERVISION_FEATURES[MOTION_ID_KEY])},
                 output_dir=staging, repo_id=config.repo_id)  # fmt: skip
    publish_staged(staging, config.output, vocabulary)
    config.publish()
    return {"frames": len(actions), "vocabulary": len(texts),
            "l1_to_original": round(float(np.abs(discretized - actions).mean()), 4)}  # fmt: skip
