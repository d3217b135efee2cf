"""A dataset recorded with lerobot-record and the language teleoperator + its transcript -> the
same dataset with CLIP-RT's supervision columns.

lerobot-record stores numeric and image features only, so the words a person typed cannot reach
the dataset through it; ``--teleop.transcript`` keeps them (one JSON line per executed command:
``text`` and ``action``). Frames are matched to lines in order by their action: a line executed
while nothing was recorded (LeRobot's reset phase, a re-recorded episode) is skipped because no
frame has its action next. HOLD frames (nobody spoke) get no text.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets.dataset_tools import add_features
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION

from lerobot_clip_rt.supervision import MOTION_ID_KEY, SUPERVISION_FEATURES, SUPERVISION_KEY
from lerobot_clip_rt.vocabulary import NO_MOTION, MotionVocabulary, is_hold

from .writer import IMAGES_ONLY_VIDEO_BACKEND, OutputConfig, publish_staged, read_columns, staging_folder


@dataclass
class TranscriptConvertConfig(OutputConfig):
    # The recorded dataset (the folder holding meta/ and data/).
    dataset: Path = Path("recorded")
    # The language teleoperator's --teleop.transcript file.
    transcript: Path = Path("transcript.jsonl")
    # Folder the dataset with supervision is written to.
    output: Path = Path("outputs/dataset")
    repo_id: str = "local/clip_rt_recorded"


def _lines(path: Path) -> list[tuple[str, np.ndarray]]:
    lines = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        try:
            entry = json.loads(line)
            lines.append((str(entry["text"]), np.asarray(entry["action"], dtype=np.float32).reshape(8)))
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{path}:{number}: not a transcript line ({{'text', 'action'}}): {err}") from err
    return lines


def convert(config: TranscriptConvertConfig) -> dict[str, int]:
    if config.output.exists() and not config.overwrite:
        raise FileExistsError(f"{config.output} already exists (pass --overwrite=true to replace it)")
    actions = read_columns(config.dataset, [ACTION])[ACTION]
    if actions.ndim != 2 or actions.shape[1] != 8:
        raise ValueError(f"{config.dataset}: '{ACTION}' must be CLIP-RT's 8D delta, got shape {actions.shape[1:]}")
    lines, next_line = _lines(config.transcript), 0
    texts = np.full(len(actions), "", dtype=object)
    holds = is_hold(actions)
    for index in np.flatnonzero(~holds):
        while next_line < len(lines) and not np.allclose(lines[next_line][1], actions[index], atol=1e-6):
            next_line += 1
        if next_line == len(lines):
            raise ValueError(
                f"{config.dataset}: frame {index} (action {actions[index].tolist()}) has no line in "
                f"{config.transcript} after the previous frame's; is it this recording's transcript?"
            )
        texts[index] = lines[next_line][0]
        next_line += 1
    motion_ids = np.where(holds, NO_MOTION, MotionVocabulary.default().match_actions(actions))
    source = LeRobotDataset(config.repo_id, root=config.dataset, video_backend=IMAGES_ONLY_VIDEO_BACKEND)
    staging = staging_folder(config.output)
    add_features(source, {SUPERVISION_KEY: (texts, SUPERVISION_FEATURES[SUPERVISION_KEY]),
                          MOTION_ID_KEY: (motion_ids.astype(np.int64), SUPERVISION_FEATURES[MOTION_ID_KEY])},
                 output_dir=staging, repo_id=config.repo_id)  # fmt: skip
    publish_staged(staging, config.output, MotionVocabulary.default())
    config.publish()
    return {"frames": len(actions), "spoken": int((~holds).sum()), "lines": len(lines)}
