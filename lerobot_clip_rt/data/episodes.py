"""Language-teleop episodes on disk, in the authors' released layout: the one module that
writes, lists and reads it (teleop, STA, rollout recording, the demo and the converter use it).

``<root>/raw/task_<i>/episode_<j>/`` holds one PNG and one JSON per step with the same base
name, a local timestamp such as ``2024_9_11_13_38_56`` (fields not zero-padded, so name order
is not time order). Step JSON keys: ``prev_eef_pose``, ``eef_pose`` (x, y, z in m + rotation
vector in rad, before / after the move), ``prev_joint``, ``joint`` (6 joint angles),
``instruction``, ``supervision``, ``action`` (8 floats, after safety clipping), ``image_path``.

This project adds, without changing those keys: a microsecond field to the timestamp (steps
come faster than one per second in simulation), ``source`` (``teleop``, ``augmented``,
``policy`` or ``correction``), ``utterance`` on a step the workspace clipped (what the operator
said; ``supervision`` then describes the executed action), ``task.json`` per task folder (which
task it holds) and ``episode.json`` per episode (task, seed, completeness) so an episode can be
replayed in the sim. Each step is written the moment it happens (PNG first, then the JSON
atomically), so a crash loses at most the step in flight.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
from PIL import Image

from lerobot_clip_rt.errors import ConfigError

EPISODE_META = "episode.json"
TASK_META = "task.json"
"""In ``task_<i>/``: which tabletop task the folder's episodes are of."""
DONE = "done"
HELP = "help"
_TIMESTAMP = re.compile(r"^\d+(_\d+){5,6}$")


def timestamp_name(moment: datetime) -> str:
    return (
        f"{moment.year}_{moment.month}_{moment.day}_{moment.hour}_{moment.minute}_{moment.second}_{moment.microsecond}"
    )


def parse_timestamp_name(stem: str) -> datetime:
    """Inverse of ``timestamp_name``; also reads the authors' 6-field names (whole seconds)."""
    if not _TIMESTAMP.match(stem):
        raise ValueError(f"'{stem}' is not a step timestamp like 2024_9_11_13_38_56")
    fields = [int(x) for x in stem.split("_")]
    return datetime(*fields[:6], fields[6] if len(fields) == 7 else 0)


def _write_json_atomically(path: Path, payload: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    os.replace(tmp, path)


@dataclass
class Step:
    """One recorded transition: the image seen before ``action`` was executed."""

    name: str
    image_path: Path
    instruction: str
    supervision: str
    action: np.ndarray
    prev_eef_pose: np.ndarray
    eef_pose: np.ndarray
    source: str
    prev_joint: np.ndarray | None = None
    """The arm's joint angles (rad) before and after the move, where the episode recorded them."""
    joint: np.ndarray | None = None

    def image(self) -> np.ndarray:
        with Image.open(self.image_path) as image:
            return np.asarray(image.convert("RGB"))


class EpisodeWriter:
    """Writes one episode as it happens."""

    def __init__(self, directory: Path, meta: dict):
        if directory.exists() and any(directory.iterdir()):
            raise FileExistsError(f"{directory} already holds an episode")
        directory.mkdir(parents=True, exist_ok=True)
        self.directory = directory
        self.meta = {**meta, "complete": False}
        _write_json_atomically(directory / EPISODE_META, self.meta)
        self._last = datetime.min
        self.steps_written = 0

    def write_step(
        self,
        image: np.ndarray,
        instruction: str,
        supervision: str,
        action: np.ndarray,
        prev_eef_pose: np.ndarray,
        eef_pose: np.ndarray,
        prev_joint: np.ndarray,
        joint: np.ndarray,
        source: str = "teleop",
        utterance: str | None = None,
    ) -> str:
        moment = max(datetime.now(), self._last + timedelta(microseconds=1))
        self._last = moment
        name = timestamp_name(moment)
        Image.fromarray(image).save(self.directory / f"{name}.png")
        _write_json_atomically(
            self.directory / f"{name}.json",
            {
                "prev_eef_pose": [float(x) for x in prev_eef_pose],
                "eef_pose": [float(x) for x in eef_pose],
                "prev_joint": [float(x) for x in prev_joint],
                "joint": [float(x) for x in joint],
                "instruction": instruction,
                "supervision": supervision,
                "action": [float(x) for x in action],
                "image_path": f"{name}.png",
                "source": source,
                **({"utterance": utterance} if utterance is not None else {}),
            },
        )
        self.steps_written += 1
        return name

    def finish(self, **extra: object) -> None:
        self.meta.update(extra, complete=True)
        _write_json_atomically(self.directory / EPISODE_META, self.meta)


def episode_meta(directory: Path) -> dict:
    """``episode.json`` of an episode; the authors' released episodes have none (complete)."""
    path = directory / EPISODE_META
    return json.loads(path.read_text()) if path.exists() else {"complete": True}


def read_episode(directory: Path, source: str = "teleop") -> list[Step]:
    """Steps of one episode in time order (``source`` applies where a step does not say).

    Raises ValueError naming the file for any step that is unreadable or misses a key.
    """
    steps = []
    for path in directory.glob("*.json"):
        if path.name == EPISODE_META:
            continue
        try:
            moment = parse_timestamp_name(path.stem)
            record = json.loads(path.read_text())
            action = np.asarray(record["action"], dtype=np.float32)
            if action.shape != (8,) or not np.isfinite(action).all():
                raise ValueError(f"'action' must be 8 finite numbers, got {record['action']}")
            step = Step(
                name=path.stem,
                image_path=directory / record.get("image_path", f"{path.stem}.png"),
                instruction=str(record["instruction"]),
                supervision=str(record["supervision"]),
                action=action,
                prev_eef_pose=np.asarray(record["prev_eef_pose"], dtype=np.float32),
                eef_pose=np.asarray(record["eef_pose"], dtype=np.float32),
                source=str(record.get("source", source)),
                prev_joint=np.asarray(record["prev_joint"], dtype=np.float64) if "prev_joint" in record else None,
                joint=np.asarray(record["joint"], dtype=np.float64) if "joint" in record else None,
            )
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{path}: {err}") from err
        if not step.image_path.exists():
            raise ValueError(f"{path}: image {step.image_path.name} is missing")
        steps.append((moment, step))
    steps.sort(key=lambda pair: pair[0])
    return [step for _, step in steps]


def task_folder(root: Path, index: int) -> Path:
    """``<root>/raw/task_<index>``: the folder of the ``index``-th task of a collection."""
    return root / "raw" / f"task_{index}"


def claim_task_folder(root: Path, index: int, task: str) -> Path:
    """Create (or reopen) ``task_<index>`` for ``task``; raises ConfigError if it holds another task.

    The authors' folder names carry only a number, so ``task.json`` records which task it holds.
    """
    folder = task_folder(root, index)
    meta = folder / TASK_META
    if meta.exists():
        recorded = json.loads(meta.read_text())["task"]
        if recorded != task:
            raise ConfigError(f"{folder} holds '{recorded}' episodes, not '{task}': keep the tasks in the same "
                              "order when resuming, or use another output folder")  # fmt: skip
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    meta.write_text(json.dumps({"task": task}))
    return folder


def episode_index(directory: Path) -> int:
    """``j`` of ``episode_<j>``."""
    return int(directory.name.rsplit("_", 1)[-1])


def episode_path(root: Path, task_folder_name: str, index: int) -> Path:
    """``<root>/raw/<task_folder_name>/episode_<index>``: where an episode derived from another
    (an STA trajectory, a subset's link) goes under a new root, in the same task folder."""
    return root / "raw" / task_folder_name / f"episode_{index}"


def next_free_episode(folder: Path) -> Path:
    """The lowest ``episode_<j>`` not yet taken in a task folder."""
    taken = {episode_index(d) for d in folder.glob("episode_*")}
    return folder / f"episode_{next(i for i in range(len(taken) + 1) if i not in taken)}"


def count_complete(folder: Path) -> int:
    """Finished episodes of one task folder."""
    return sum(1 for d in folder.glob("episode_*") if d.is_dir() and episode_meta(d).get("complete"))


def episode_directories(root: Path) -> list[Path]:
    """``raw/task_<i>/episode_<j>`` (or ``task_<i>/episode_<j>``) under ``root``, in numeric order."""
    base = root / "raw" if (root / "raw").is_dir() else root
    tasks = sorted((p for p in base.glob("task_*") if p.is_dir()), key=episode_index)
    return [e for t in tasks for e in sorted((p for p in t.glob("episode_*") if p.is_dir()), key=episode_index)]


def complete_episode_directories(root: Path) -> list[Path]:
    """The episodes under ``root`` whose collection finished (see ``episode_meta``)."""
    return [d for d in episode_directories(root) if episode_meta(d).get("complete")]
