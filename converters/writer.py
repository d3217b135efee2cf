"""The one LeRobotDataset writer every converter uses.

Frames go to a staging folder next to the output; only a finalised dataset is moved to the
output path, so a failed or interrupted conversion never leaves a half-written dataset there.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_clip_rt.supervision import VOCABULARY_FILE
from lerobot_clip_rt.vocabulary import MotionVocabulary


def image_feature(shape: tuple[int, int, int]) -> dict:
    """LeRobotDataset spec of an image column stored as images (no video)."""
    return {"dtype": "image", "shape": tuple(shape), "names": ["height", "width", "channels"]}


def resize_square(image: np.ndarray, size: int) -> np.ndarray:
    """An HWC frame at size x size (area filter when shrinking, bicubic when growing), contiguous."""
    if image.shape[:2] == (size, size):
        return np.ascontiguousarray(image)
    shrinking = image.shape[0] > size or image.shape[1] > size
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_CUBIC)


IMAGES_ONLY_VIDEO_BACKEND = "pyav"
"""The datasets hold images, not videos; naming a decoder keeps LeRobot from probing torchcodec,
whose failed load on a machine without FFmpeg prints a long traceback that looks like a crash."""


@dataclass
class OutputConfig:
    """Where every converter writes, and whether it publishes the result."""

    # Folder the LeRobotDataset (v3) is written to.
    output: Path = Path("outputs/dataset")
    # Dataset id (<user>/<name>) in its metadata and on the hub.
    repo_id: str = "local/dataset"
    # Replace an existing dataset at --output (otherwise refused).
    overwrite: bool = False
    # Upload the finished dataset to the Hugging Face hub as --repo_id.
    push_to_hub: bool = False
    # With --push_to_hub: create the hub repository as private.
    private: bool = False

    def publish(self) -> None:
        """Upload the finished dataset when ``--push_to_hub=true``."""
        if self.push_to_hub:
            push_to_hub(self.output, self.repo_id, private=self.private)


class DatasetWriter:
    """Context manager: ``with DatasetWriter(...) as w: w.add_episode(frames)``; finalised on exit.

    With no episode added, exiting raises, or with ``allow_empty`` writes nothing at all.
    A dataset with ``motion_id`` frames names its ``vocabulary``, saved in ``meta/``.
    """

    def __init__(
        self,
        output: Path,
        repo_id: str,
        fps: int,
        features: dict[str, dict],
        robot_type: str | None = None,
        overwrite: bool = False,
        allow_empty: bool = False,
        vocabulary: MotionVocabulary | None = None,
    ):
        self.output = Path(output)
        if self.output.exists() and not overwrite:
            raise FileExistsError(f"{self.output} already exists (pass --overwrite=true to replace it)")
        self.staging = staging_folder(self.output)
        self.repo_id = repo_id
        self.allow_empty = allow_empty
        self.vocabulary = vocabulary
        self.dataset = LeRobotDataset.create(
            repo_id, fps=fps, features=features, root=self.staging, robot_type=robot_type, use_videos=False,
            image_writer_threads=4, video_backend=IMAGES_ONLY_VIDEO_BACKEND,
        )  # fmt: skip
        self.episodes = 0
        self.frames = 0

    def add_episode(self, frames: Iterable[dict[str, Any]], where: str) -> int:
        """Add one episode's frames; ``where`` names the source in error messages. Returns its length."""
        count = 0
        try:
            for frame in frames:
                self.dataset.add_frame(frame)
                count += 1
        except Exception as err:
            self.dataset.clear_episode_buffer()
            raise ValueError(f"{where}: {err}") from err
        if count == 0:
            self.dataset.clear_episode_buffer()
            raise ValueError(f"{where}: the episode has no frames")
        self.dataset.save_episode()
        self.episodes += 1
        self.frames += count
        return count

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is not None:
            self.dataset.finalize()
            shutil.rmtree(self.staging, ignore_errors=True)
            return
        if self.episodes == 0:
            shutil.rmtree(self.staging, ignore_errors=True)
            if self.allow_empty:  # e.g. one parallel task whose shards had nothing to keep
                return
            raise ValueError("nothing to write: no episode was converted")
        self.dataset.finalize()
        publish_staged(self.staging, self.output, self.vocabulary)
        logging.info("wrote %d episodes, %d frames to %s", self.episodes, self.frames, self.output)


def read_columns(dataset: Path, names: list[str]) -> dict[str, np.ndarray]:
    """Numeric columns of a LeRobotDataset folder's frames as float32 arrays, in index order."""
    files = sorted(Path(dataset, "data").glob("*/*.parquet"))
    if not files:
        raise ValueError(f"{dataset}: no LeRobotDataset here (no data/*/*.parquet)")
    table = pq.read_table(files, columns=["index", *names])
    if table.num_rows and table["index"].to_numpy().tolist() != list(range(table.num_rows)):
        raise ValueError(f"{dataset}: frames are not stored in index order")
    return {name: np.stack(table[name].to_numpy(zero_copy_only=False)).astype(np.float32) for name in names}


def staging_folder(output: Path) -> Path:
    """Where a dataset for ``output`` is written until it is complete (emptied first)."""
    staging = output.parent / f".{output.name}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    output.parent.mkdir(parents=True, exist_ok=True)
    return staging


def publish_staged(staging: Path, output: Path, vocabulary: MotionVocabulary | None) -> None:
    """Move a complete dataset from ``staging`` to ``output``, with the vocabulary its motion ids index."""
    if vocabulary is not None:
        vocabulary.to_json(staging / "meta" / VOCABULARY_FILE)
    if output.exists():
        shutil.rmtree(output)
    shutil.move(staging, output)


def push_to_hub(root: Path, repo_id: str, private: bool = False) -> None:
    """Upload a finished dataset (images included) to the Hugging Face Hub."""
    LeRobotDataset(repo_id, root=root).push_to_hub(private=private, push_videos=True)
