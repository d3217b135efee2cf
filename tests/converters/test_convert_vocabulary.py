"""clip-rt-convert vocabulary: a joint-position LeRobotDataset -> CLIP-RT's supervision, and CLIP-RT on it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_clip_rt import ClipRTConfig
from lerobot_clip_rt.converters.vocabulary import VocabularyConvertConfig, convert
from lerobot_clip_rt.scripts.clip_rt_convert import main as convert_cli
from lerobot_clip_rt.supervision import VOCABULARY_FILE

SO101_JOINTS = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos",
                "gripper.pos"]  # fmt: skip
OFFSETS = np.array([[3.0, 0, 0, 0, 0], [-3.0, 0, 0, 0, 0], [0, 2.0, -2.0, 0, 0], [0, 0, 0, 0, 0]], dtype=np.float32)
"""The joint offsets (degrees) the recorded targets ask for: pan left, pan right, reach, stay."""


def _joint_dataset(root: Path, with_state: bool = True) -> Path:
    """An SO-101-like recording: absolute joint targets a few degrees from the measured joints."""
    names = {"names": SO101_JOINTS}
    features = {
        "observation.images.image": {"dtype": "image", "shape": (32, 32, 3), "names": ["height", "width", "channels"]},
        "action": {"dtype": "float32", "shape": (6,), **names},
    }
    if with_state:
        features["observation.state"] = {"dtype": "float32", "shape": (6,), **names}
    dataset = LeRobotDataset.create("local/so101", fps=30, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for episode in range(3):
        joints = rng.uniform(-40, 40, 6).astype(np.float32)
        for t in range(12):
            offset = OFFSETS[(episode + t) % len(OFFSETS)] + rng.normal(0, 0.05, 5).astype(np.float32)
            gripper = np.float32(10.0 if t < 6 else 60.0)
            frame = {"observation.images.image": rng.integers(0, 255, (32, 32, 3), dtype=np.uint8),
                     "action": np.append(joints[:5] + offset, gripper).astype(np.float32),
                     "task": "pick the cube"}  # fmt: skip
            if with_state:
                frame["observation.state"] = joints.copy()
            dataset.add_frame(frame)
            joints[:5] += offset
            joints[5] = gripper
        dataset.save_episode()
    dataset.finalize()
    return root


def test_a_joint_dataset_gets_a_vocabulary_of_its_own_offsets_and_clip_rt_acts_with_it(tmp_path):
    source = _joint_dataset(tmp_path / "so101")
    output = tmp_path / "labelled"
    convert_cli(["vocabulary", f"--dataset={source}", f"--output={output}", "--repo_id=local/so101", "--k=4"])

    table = json.loads((output / "meta" / VOCABULARY_FILE).read_text())
    texts, offsets = list(table), np.array(list(table.values()))
    for text, offset in zip(texts, offsets, strict=True):  # "shoulder_pan.pos +3.01, ..., gripper.pos 10.00"
        parts = [part.rsplit(" ", 1) for part in text.split(", ")]
        assert [name for name, _ in parts] == SO101_JOINTS
        assert all(value[0] in "+-" for _, value in parts[:5]) and parts[5][1][0].isdigit()
        np.testing.assert_allclose([float(value) for _, value in parts], offset, atol=0.01)
    assert all(re.search(r"gripper\.pos (10|60)\.0+$", t) for t in texts)  # absolute, unsigned
    np.testing.assert_allclose(np.unique(np.round(offsets[:, 0])), [-3, 0, 3])
    labelled, recorded = LeRobotDataset("local/so101", root=output), LeRobotDataset("local/so101", root=source)
    for i in (0, 5, 17):
        frame = labelled[i]
        assert frame["supervision"] == texts[int(frame["motion_id"])]
        torch.testing.assert_close(frame["action"], recorded[i]["action"])  # the recording is kept as it was
        wanted = frame["action"][:5] - frame["observation.state"][:5]
        np.testing.assert_allclose(offsets[int(frame["motion_id"])][:5], wanted.numpy(), atol=0.3)

    config = ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", use_relative_actions=True)
    policy = make_policy(config, ds_meta=labelled.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=labelled.meta.stats)
    batch = preprocessor(torch.utils.data.default_collate([labelled[i] for i in range(8)]))
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    frame = labelled[3]
    observation = {k: frame[k][None] for k in ("observation.images.image", "observation.state")}
    action = postprocessor(policy.select_action(preprocessor({**observation, "task": [frame["task"]]})))[0]
    chosen = action[:5] - frame["observation.state"][:5]  # the primitive's offset, added to the joints
    assert np.isclose(offsets[:, :5], chosen.numpy(), atol=1e-4).all(axis=1).any()
    assert float(action[5]) in (10.0, 60.0)


def test_refuses_a_dataset_without_state_for_relative_offsets(tmp_path):
    source = _joint_dataset(tmp_path / "so101", with_state=False)
    config = VocabularyConvertConfig(dataset=source, output=tmp_path / "out", repo_id="local/so101")
    with pytest.raises(ValueError, match=r"so101: --relative_to_state needs 'observation.state'"):
        convert(config)
    assert not (tmp_path / "out").exists()
    config.relative_to_state = False
    convert(config)
    texts = list(json.loads((tmp_path / "out" / "meta" / VOCABULARY_FILE).read_text()))
    assert not any("+" in t for t in texts)  # absolute targets, worded as values
