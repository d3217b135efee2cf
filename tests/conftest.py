"""Shared fixtures: a tiny real LeRobotDataset with CLIP-RT supervision columns, scripted demos, a
local chat endpoint, and the check that a recorded supervision says its action."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

from lerobot_clip_rt.supervision import IMAGE_KEY, SUPERVISION_FEATURES
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, PRIMITIVE_TEXTS

pytest_plugins = ["plugins.llm_endpoint"]
TASKS = ("point at the red cup", "push the blue dice")


def _supervision_says_the_action(supervisions: list[str], actions: list[np.ndarray]) -> None:
    """Each recorded supervision, read back by the offline translator, is its recorded action.

    Positions to the 1 mm the texts are written with, angles to half a degree; the gripper
    command exactly.
    """
    from lerobot_clip_rt.data.translate import OfflineTranslator

    translator = OfflineTranslator()
    assert len(supervisions) == len(actions) > 0
    for text, action in zip(supervisions, actions, strict=True):
        said = translator.translate(text).action
        action = np.asarray(action)
        assert np.allclose(said[:3], action[:3], atol=6e-4) and np.allclose(said[3:7], action[3:7], atol=9e-3), (
            f"{text!r} says {said}, the step did {action}"
        )
        assert said[7] == action[7], f"{text!r}: gripper {said[7]}, the step did {action[7]}"


def write_tiny_dataset(root: Path, episodes: int = 2, frames: int = 10, seed: int = 0) -> Path:
    """Episodes whose image colour tells the motion: a red frame means "left", a blue one "right".

    Every other frame carries a human-style supervision text; the rest leave it empty so the
    policy has to draw paraphrases.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        IMAGE_KEY: {"dtype": "image", "shape": (32, 32, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (8,), "names": None},
        "action": {"dtype": "float32", "shape": (8,), "names": None},
        **SUPERVISION_FEATURES,
    }
    dataset = LeRobotDataset.create("local/clip_rt_tiny", fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(seed)
    left, right = (
        PRIMITIVE_TEXTS.index("move arm to the left by 5cm"),
        PRIMITIVE_TEXTS.index("move arm to the right by 5cm"),
    )
    for episode in range(episodes):
        for t in range(frames):
            pid = left if (t + episode) % 2 == 0 else right
            image = rng.integers(0, 40, (32, 32, 3), dtype=np.uint8)
            image[..., 0 if pid == left else 2] += 200
            dataset.add_frame(
                {
                    IMAGE_KEY: image,
                    "observation.state": np.zeros(8, dtype=np.float32),
                    "action": LOOKUP_TABLE[pid].copy(),
                    "supervision": "move left a bit" if (pid == left and t % 4 == 0) else "",
                    "motion_id": np.array([pid], dtype=np.int64),
                    "task": TASKS[episode % len(TASKS)],
                }
            )
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_dataset(tmp_path_factory.mktemp("data") / "tiny")


@pytest.fixture(scope="session")
def collected(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Scripted language-teleop demos (2 point, 1 pick) and their STA augmentations."""
    from lerobot_clip_rt.data.augmentation import AugmentConfig, augment_demos
    from lerobot_clip_rt.data.teleop import TeleopConfig, collect

    root = tmp_path_factory.mktemp("collected")
    collect(TeleopConfig(tasks=["point", "pick"], episodes=2, operator="scripted", output=root / "teleop"))
    augment_demos(AugmentConfig(input=root / "teleop", output=root / "sta", per_demo=2))
    return root


@pytest.fixture
def assert_supervision_says_the_action():
    """``check(supervisions, actions)``: each supervision, read back by the offline translator, is its action."""
    return _supervision_says_the_action
