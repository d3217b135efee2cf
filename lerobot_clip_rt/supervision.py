"""Per-frame natural-language supervision stored in a LeRobotDataset, and how training reads it.

Datasets written by this project carry two columns beside ``action``:

* ``supervision`` (string): what a person or an LLM said at that frame ("move left a lot"),
  or "" where nobody said anything (the policy then draws a fresh paraphrase every time);
* ``motion_id`` (int64): the index of the frame's action in the dataset's motion vocabulary
  (the paper's 58 primitives in Appendix B order unless the converter built its own), or -1.

Which vocabulary the ids refer to is saved with the dataset, in ``meta/clip_rt_vocabulary.json``,
so a policy never looks an id up in the wrong table.

LeRobot's preprocessor drops dataset columns that are not ``observation.*`` or ``action``
before the policy sees a batch, but it keeps the global frame ``index``. The policy therefore
reads these columns once from the dataset's parquet files and looks them up by ``index``; so
does CLIP-RT+ with the action chunks it regresses (``ActionChunkTable``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch
from lerobot.utils.constants import ACTION, OBS_IMAGES
from torch import Tensor

from lerobot_clip_rt.vocabulary import NO_MOTION, MotionVocabulary

TASK_KEY = "task"
"""The instruction column and batch key (LeRobot's datasets, envs and policies use the literal)."""
IMAGE_KEY = f"{OBS_IMAGES}.image"
"""The camera key of the project's datasets and env (and of LeRobot's LIBERO env's main camera)."""
INDEX = "index"
"""The global frame index LeRobot keeps in every training batch (the tables' key)."""
SUPERVISION_KEY = "supervision"
MOTION_ID_KEY = "motion_id"
VOCABULARY_FILE = "clip_rt_vocabulary.json"
"""In a dataset's ``meta/``: the vocabulary (texts and actions, in id order) its motion ids index."""

SUPERVISION_FEATURES = {
    SUPERVISION_KEY: {"dtype": "string", "shape": (1,), "names": None},
    MOTION_ID_KEY: {"dtype": "int64", "shape": (1,), "names": None},
}
"""LeRobotDataset feature specs of the two supervision columns."""


def parquet_files(root: str | Path) -> list[Path]:
    """A LeRobotDataset's frame files, ``root/data/**/*.parquet``, in order."""
    files = sorted(Path(root, "data").glob("**/*.parquet"))
    if not files:
        raise FileNotFoundError(f"no parquet files under {Path(root, 'data')}")
    return files


@dataclass(frozen=True)
class SupervisionTable:
    """Supervision text and motion id of every frame, indexed by the global frame ``index``."""

    texts: np.ndarray
    motion_ids: np.ndarray
    vocabulary: MotionVocabulary | None = None
    """What the ids index (None for a dataset written without ``meta/clip_rt_vocabulary.json``)."""

    @classmethod
    def from_dataset_root(cls, root: str | Path) -> SupervisionTable | None:
        """Read the columns from ``root/data/**/*.parquet``; None when the dataset has neither."""
        files = parquet_files(root)
        schema = pq.read_schema(files[0])
        columns = [c for c in (SUPERVISION_KEY, MOTION_ID_KEY) if c in schema.names]
        if not columns:
            return None
        parts = [pq.read_table(f, columns=["index", *columns]) for f in files]
        size = max(int(pc.max(p["index"]).as_py()) for p in parts if p.num_rows) + 1
        texts = np.full(size, "", dtype=object)
        motion_ids = np.full(size, NO_MOTION, dtype=np.int64)
        for part in parts:
            index = part["index"].to_numpy()
            if SUPERVISION_KEY in columns:
                texts[index] = part[SUPERVISION_KEY].fill_null("").to_numpy(zero_copy_only=False)
            if MOTION_ID_KEY in columns:
                motion_ids[index] = part[MOTION_ID_KEY].fill_null(NO_MOTION).to_numpy()
        vocabulary_file = Path(root, "meta", VOCABULARY_FILE)
        vocabulary = MotionVocabulary.from_json(vocabulary_file) if vocabulary_file.exists() else None
        return cls(texts, motion_ids, vocabulary)

    def lookup(self, index: np.ndarray) -> tuple[list[str], np.ndarray]:
        if index.max(initial=0) >= len(self.texts):
            raise IndexError(
                f"frame index {int(index.max())} is outside the supervision table ({len(self.texts)} frames)"
            )
        return list(self.texts[index]), self.motion_ids[index]


@dataclass(frozen=True)
class ActionChunkTable:
    """Every frame's next ``chunk_size`` actions within its episode, indexed by the global frame ``index``.

    CLIP-RT+ regresses these chunks. LeRobot can load them through ``delta_timestamps``, but on a
    dataset that stores its images in the parquet files, the ``datasets`` library decodes every
    column of the queried rows (the images of all 8 rows) to return the action column: 48 ms a
    LIBERO frame against 3.7 ms without the chunk. The action column alone fits in memory, so the
    policy reads it once. Steps past the episode's end repeat its last action and are flagged in
    ``is_pad``, as LeRobot pads them.
    """

    actions: Tensor
    """(frames, action_dim), row i the action of global frame index i."""
    later: Tensor
    """(frames, chunk_size) row of each chunk step, clamped to the episode's last frame."""
    is_pad: Tensor
    present: Tensor
    """Which frame indices the dataset's files hold (a download of some episodes holds a part)."""

    @classmethod
    def from_columns(
        cls, index: np.ndarray, actions: np.ndarray, episodes: np.ndarray, chunk_size: int
    ) -> ActionChunkTable:
        """From the index, action and episode_index columns of a dataset's frames, in any order."""
        size = int(index.max()) + 1
        episode = np.full(size, -1, dtype=np.int64)
        episode[index] = episodes
        table = np.zeros((size, *actions.shape[1:]), dtype=np.float32)
        table[index] = actions
        ahead = np.arange(size)[:, None] + np.arange(chunk_size)
        later = np.minimum(ahead, size - 1)
        is_pad = (ahead != later) | (episode[later] != episode[:, None])
        for step in range(1, chunk_size):  # a padded step repeats the episode's last frame
            later[:, step] = np.where(is_pad[:, step], later[:, step - 1], later[:, step])
        return cls(
            torch.from_numpy(table), torch.from_numpy(later), torch.from_numpy(is_pad), torch.from_numpy(episode >= 0)
        )

    @classmethod
    def from_dataset_root(cls, root: str | Path, chunk_size: int) -> ActionChunkTable:
        """Read ``index``, ``episode_index`` and ``action`` from ``root/data/**/*.parquet``."""
        files = parquet_files(root)
        table = pa.concat_tables(pq.read_table(f, columns=[INDEX, "episode_index", ACTION]) for f in files)
        actions = np.stack(table[ACTION].to_numpy(zero_copy_only=False))
        return cls.from_columns(table[INDEX].to_numpy(), actions, table["episode_index"].to_numpy(), chunk_size)

    def lookup(self, index: Tensor) -> tuple[Tensor, Tensor]:
        """(B, chunk_size, action_dim) chunks and their (B, chunk_size) padding flags."""
        index = index.cpu()
        missing = index[(index >= len(self.present)) | ~self.present[index.clamp(max=len(self.present) - 1)]]
        if len(missing):
            raise IndexError(f"frame index {int(missing[0])} is not in the dataset's action column")
        later = self.later[index]
        return self.actions[later], self.is_pad[index]
