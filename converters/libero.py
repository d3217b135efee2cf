"""LIBERO demonstration hdf5 files -> LeRobotDataset v3 in the schema of LeRobot's LIBERO datasets.

Per frame: ``observation.images.image`` (agentview) and ``observation.images.image2`` (wrist),
the 8D ``observation.state`` (EEF position, axis-angle, two gripper finger positions), the
7D ``action`` (OSC delta pose in [-1, 1], gripper -1 open / +1 close) and task = the
benchmark's task language.

Orientation: LIBERO renders with OpenGL's convention (upside down) and LeRobot's LIBERO env
processor rotates every camera frame by 180 degrees before the policy sees it. Frames are
therefore stored rotated the same way, so training and evaluation images agree.

No-ops are dropped as OpenVLA's ``no_noops`` datasets do: a step whose first six action
values have norm < 1e-4 and whose gripper command equals the previous kept step's.

``--discretize_k=K`` writes the discretised variant of the paper's Appendix E-D instead: each
action axis is replaced by its nearest of K per-axis k-means centres, and every distinct
discretised action gets a language label and an id, so plain ``clip_rt`` trains on LIBERO
with the vocabulary saved as ``meta/clip_rt_vocabulary.json``.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import groupby
from pathlib import Path

import h5py
import numpy as np
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE
from tqdm import tqdm

from lerobot_clip_rt.supervision import IMAGE_KEY, MOTION_ID_KEY, SUPERVISION_FEATURES, SUPERVISION_KEY, TASK_KEY
from lerobot_clip_rt.vocabulary import MotionVocabulary

from .discretize import discretize, distinct_texts, fit_discretizer
from .writer import DatasetWriter, OutputConfig, image_feature, resize_square

CAMERAS = {IMAGE_KEY: "agentview_rgb", f"{OBS_IMAGES}.image2": "eye_in_hand_rgb"}
DISCRETIZE_CHOICES = (8, 16, 32, 64, 128)
NOOP_THRESHOLD = 1e-4
# robosuite's OSC_POSE controller maps [-1, 1] to at most 5 cm and 0.5 rad per step
OSC_MAX_TRANSLATION_M, OSC_MAX_ROTATION_RAD = 0.05, 0.5
_SCENE_PREFIX = re.compile(r"^[A-Z0-9_]*SCENE\d+_")


@dataclass
class LiberoConvertConfig(OutputConfig):
    # LIBERO *_demo.hdf5 files, or folders holding them (one task per file).
    inputs: list[Path] = field(default_factory=list)
    # Folder the LeRobotDataset (v3) is written to.
    output: Path = Path("outputs/libero")
    # Dataset id (<user>/<name>) in its metadata and on the hub.
    repo_id: str = "local/libero"
    fps: int = 20  # LIBERO's control rate
    # Resize both cameras to this square size (the no_noops releases use 256); None keeps 128.
    image_size: int | None = None
    # Drop the no-op steps (OpenVLA's filter, as the authors trained).
    drop_noops: bool = True
    # Write the discretised variant (Appendix E-D) with K per-axis k-means centres.
    discretize_k: int | None = None
    # Seeds the k-means of --discretize_k.
    seed: int = 0
    # Robot name stored in the dataset's metadata.
    robot_type: str = "panda"


def task_language(path: Path) -> str:
    """The benchmark's task language from the file name (LIBERO names files after it)."""
    name = path.name.removesuffix(".hdf5").removesuffix("_demo")
    return _SCENE_PREFIX.sub("", name).replace("_", " ")


def noop_mask(actions: np.ndarray) -> np.ndarray:
    """True for the steps OpenVLA's no-op filter drops."""
    keep, previous = np.ones(len(actions), dtype=bool), None
    for t, action in enumerate(actions):
        still = np.linalg.norm(action[:6]) < NOOP_THRESHOLD
        if still and (previous is None or action[6] == previous[6]):
            keep[t] = False
        else:
            previous = action
    return ~keep


def image_convention(handle: h5py.File, path: Path) -> str:
    """How the file's frames were recorded: "opengl" (upside down, LIBERO's default) or "opencv"."""
    convention = handle["data"].attrs.get("macros_image_convention", "opengl")
    if isinstance(convention, bytes):
        convention = convention.decode()
    if convention not in ("opengl", "opencv"):
        raise ValueError(f"{path}: data: unknown macros_image_convention {convention!r} (expected opengl or opencv)")
    return convention


def orient(frames: np.ndarray, convention: str) -> np.ndarray:
    """Frames as LeRobot's LIBERO env processor hands them to a policy (rotated 180 degrees)."""
    if convention == "opengl":
        return frames[:, ::-1, ::-1]
    return frames[:, :, ::-1]  # opencv: already flipped vertically when recorded


@dataclass
class Demo:
    """One demonstration's steps after no-op filtering; its frames are read only when written."""

    path: Path
    name: str
    task: str
    keep: np.ndarray
    state: np.ndarray
    actions: np.ndarray
    frame_size: int

    @property
    def where(self) -> str:
        return f"{self.path}: data/{self.name}"


def _read(handle: h5py.File, path: Path, name: str, drop_noops: bool) -> Demo:
    """Validate a demo and read its actions and states (the frames' shapes only)."""
    where = f"{path}: data/{name}"
    group = handle["data"][name]
    required = ["actions", "obs/ee_states", "obs/gripper_states", *(f"obs/{source}" for source in CAMERAS.values())]
    missing = [key for key in required if key not in group]
    if missing:
        raise ValueError(f"{where}: missing dataset(s) {missing}")
    actions = np.asarray(group["actions"], dtype=np.float64)
    obs = group["obs"]
    state = np.concatenate([obs["ee_states"][:], obs["gripper_states"][:]], axis=1)
    if actions.ndim != 2 or actions.shape[1] != 7:
        raise ValueError(f"{where}/actions: expected shape (T, 7), got {actions.shape}")
    if not np.isfinite(actions).all():
        raise ValueError(f"{where}/actions: NaN or inf at step {int(np.argwhere(~np.isfinite(actions))[0][0])}")
    lengths = {len(actions), len(state), *(len(obs[source]) for source in CAMERAS.values())}
    if len(lengths) != 1:
        raise ValueError(f"{where}: actions, states and images have different lengths {sorted(lengths)}")
    keep = ~noop_mask(actions) if drop_noops else np.ones(len(actions), dtype=bool)
    if not keep.any():
        raise ValueError(f"{where}: no step left (empty, or only no-ops)")
    frame_size = obs[CAMERAS[IMAGE_KEY]].shape[1]
    return Demo(path, name, task_language(path), keep, state[keep], actions[keep], frame_size)


def with_frames(demos: list[Demo]) -> Iterator[tuple[Demo, dict[str, np.ndarray]]]:
    """Each demo with its oriented, no-op-filtered camera frames; each file opened once."""
    for path, file_demos in groupby(demos, key=lambda demo: demo.path):
        with h5py.File(path, "r") as handle:
            convention = image_convention(handle, path)
            for demo in file_demos:
                obs = handle["data"][demo.name]["obs"]
                yield demo, {key: orient(obs[source][:], convention)[demo.keep] for key, source in CAMERAS.items()}


def input_files(inputs: list[Path]) -> list[Path]:
    files = []
    for path in map(Path, inputs):
        found = sorted(path.glob("*_demo.hdf5")) if path.is_dir() else [path]
        if not found or not all(p.is_file() for p in found):
            raise FileNotFoundError(f"{path}: no LIBERO *_demo.hdf5 file")
        files += found
    return files


def demo_names(handle: h5py.File, path: Path) -> list[str]:
    if "data" not in handle:
        raise ValueError(f"{path}: no 'data' group (not a LIBERO demonstration file)")
    names = [n for n in handle["data"] if n.startswith("demo_")]
    return sorted(names, key=lambda n: int(n.removeprefix("demo_")))


_AXIS_WORDS = (
    ("move back", "move forward"), ("move right", "move left"), ("lower", "raise"),
    ("roll counterclockwise", "roll clockwise"), ("tilt up", "tilt down"), ("rotate left", "rotate right"),
)  # fmt: skip


def describe(action: np.ndarray, decimals: int = 1) -> str:
    """Language for one discretised LIBERO action, in physical units ("move forward 1.2 cm, ...")."""
    parts = []
    for axis, value in enumerate(action[:6]):
        if axis < 3:
            amount, unit = abs(value) * OSC_MAX_TRANSLATION_M * 100, "cm"
        else:
            amount, unit = np.degrees(abs(value) * OSC_MAX_ROTATION_RAD), "degrees"
        if round(amount, decimals) > 0:
            parts.append(f"{_AXIS_WORDS[axis][int(value > 0)]} {amount:.{decimals}f} {unit}")
    parts.append("close the gripper" if action[6] > 0 else "keep the gripper open")
    return ", ".join(parts)


def features(image_size: int) -> dict[str, dict]:
    return {
        **{key: image_feature((image_size, image_size, 3)) for key in CAMERAS},
        OBS_STATE: {
            "dtype": "float32",
            "shape": (8,),
            "names": ["x", "y", "z", "ax", "ay", "az", "g1", "g2"],
        },
        ACTION: {"dtype": "float32", "shape": (7,), "names": ["x", "y", "z", "roll", "pitch", "yaw", "gripper"]},
    }


def convert(config: LiberoConvertConfig) -> dict:
    """Convert every demo of every input file; returns counts (and the L1 error when discretising)."""
    if config.discretize_k is not None and config.discretize_k not in DISCRETIZE_CHOICES:
        raise ValueError(f"--discretize_k must be one of {DISCRETIZE_CHOICES}")
    files = input_files(config.inputs)
    demos: list[Demo] = []
    original_steps = 0
    for path in tqdm(files, desc="read LIBERO", unit="file"):
        with h5py.File(path, "r") as handle:
            names = demo_names(handle, path)
            image_convention(handle, path)  # an unknown convention fails before anything is written
            for name in names:
                original_steps += len(handle["data"][name]["actions"])
                demos.append(_read(handle, path, name, config.drop_noops))
    size = config.image_size or demos[0].frame_size
    spec = features(size)
    kept = sum(len(d.actions) for d in demos)
    counts: dict = {"files": len(files), "episodes": len(demos), "noops_dropped": original_steps - kept}
    vocabulary = None
    if config.discretize_k is not None:
        every = np.concatenate([d.actions for d in demos])
        centres = fit_discretizer(every, config.discretize_k, config.seed)
        for demo in demos:
            demo.actions = discretize(demo.actions, centres)
        discretized = np.concatenate([d.actions for d in demos])
        counts["l1_to_original"] = float(np.abs(discretized - every).mean())
        distinct = np.unique(discretized, axis=0)
        texts = distinct_texts(distinct, describe)
        vocabulary = MotionVocabulary(tuple(texts), distinct.astype(np.float32))
        spec.update(SUPERVISION_FEATURES)
        counts["vocabulary"] = len(texts)
    with DatasetWriter(config.output, config.repo_id, config.fps, spec, config.robot_type,
                       overwrite=config.overwrite, vocabulary=vocabulary) as writer:  # fmt: skip
        for demo, images in tqdm(with_frames(demos), total=len(demos), desc="write LIBERO", unit="episode"):
            ids = None if vocabulary is None else vocabulary.match_actions(demo.actions)
            frames = []
            for t in range(len(demo.actions)):
                frame = {key: resize_square(images[key][t], size) for key in CAMERAS}
                frame[OBS_STATE] = demo.state[t].astype(np.float32)
                frame[ACTION] = demo.actions[t].astype(np.float32)
                frame[TASK_KEY] = demo.task
                if ids is not None:
                    frame[SUPERVISION_KEY] = vocabulary.texts[ids[t]]
                    frame[MOTION_ID_KEY] = np.array([ids[t]], dtype=np.int64)
                frames.append(frame)
            writer.add_episode(frames, where=demo.where)
        counts["frames"] = writer.frames
    if "l1_to_original" in counts:
        logging.info("k=%d: mean L1 to the original actions %.4f", config.discretize_k, counts["l1_to_original"])
    config.publish()
    return counts
