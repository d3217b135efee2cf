"""End to end through LeRobot's own CLI: plugin discovery, training, checkpoint, inference."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.supervision import IMAGE_KEY
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE

pytestmark = pytest.mark.slow  # lerobot-train and lerobot-eval as subprocesses

BIN = Path(sys.executable).parent


def lerobot_train(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run the installed `lerobot-train`, which must find this plugin by itself."""
    result = subprocess.run(
        [
            str(BIN / "lerobot-train"),
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--num_workers=0",
            "--wandb.enable=false",
            *args,
        ],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


@pytest.fixture(scope="module")
def checkpoint(tiny_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("train") / "run"
    lerobot_train(
        "--policy.type=clip_rt",
        "--policy.clip_model=clip-rt-tiny",
        "--policy.optimizer_lr=1e-3",
        "--dataset.repo_id=local/clip_rt_tiny",
        f"--dataset.root={tiny_dataset}",
        "--steps=6",
        "--batch_size=8",
        "--save_freq=6",
        "--log_freq=2",
        f"--output_dir={out}",
        cwd=out.parent,
    )
    return out / "checkpoints" / "last" / "pretrained_model"


def test_checkpoint_reloads_and_select_action_returns_lookup_vectors(checkpoint, tiny_dataset):
    policy = ClipRTPolicy.from_pretrained(checkpoint)
    assert policy.config.clip_model == "clip-rt-tiny" and not policy.training
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    dataset = LeRobotDataset("local/clip_rt_tiny", root=tiny_dataset)

    calls = []
    encode_text = policy.backbone.encode_text
    policy.backbone.encode_text = lambda texts: calls.append(len(texts)) or encode_text(texts)

    policy.reset()
    episode = [i for i in range(len(dataset)) if int(dataset[i]["episode_index"]) == 0]
    assert len(episode) == 10
    for i in episode:
        frame = dataset[i]
        observation = {IMAGE_KEY: frame[IMAGE_KEY][None], "task": [frame["task"]]}
        action = postprocessor(policy.select_action(preprocessor(observation)))
        assert action.shape == (1, 8)
        assert np.isclose(LOOKUP_TABLE, action[0].numpy(), atol=1e-6).all(axis=1).any()
    # Ten steps of one episode: the 58 primitives once, the instruction once, nothing per step.
    assert sorted(calls) == [1, 58]


def test_fine_tuning_from_a_checkpoint_reads_supervision(checkpoint, tiny_dataset, tmp_path):
    result = lerobot_train(
        f"--policy.path={checkpoint}",
        "--dataset.repo_id=local/clip_rt_tiny",
        f"--dataset.root={tiny_dataset}",
        "--steps=2",
        "--batch_size=4",
        "--log_freq=1",
        f"--output_dir={tmp_path / 'ft'}",
        cwd=tmp_path,
    )
    assert "retrieval_accuracy" in result.stdout + result.stderr
    assert "initialized randomly" not in result.stdout + result.stderr  # the checkpoint's weights follow
    dataset = LeRobotDataset("local/clip_rt_tiny", root=tiny_dataset)
    policy = ClipRTPolicy.from_pretrained(checkpoint, dataset_meta=dataset.meta)
    texts, _ = policy.supervision_targets({"action": torch.zeros(1, 8), "index": torch.tensor([0])})
    assert texts == [dataset[0]["supervision"]] == ["move left a bit"]


def test_lerobot_eval_runs_the_policy_in_the_tabletop_sim(checkpoint, tmp_path):
    out = tmp_path / "eval"
    result = subprocess.run(
        [str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=clip_rt_tabletop",
         "--env.task=point", "--eval.n_episodes=2", "--eval.batch_size=1", "--policy.device=cpu",
         f"--output_dir={out}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    (task,) = info["per_task"]
    successes = task["metrics"]["successes"]
    assert len(successes) == 2 and info["overall"]["pc_success"] == 100.0 * sum(successes) / 2
    assert len(list(out.glob("videos/*/*.mp4"))) == 2
    plot = subprocess.run([str(BIN / "clip-rt-plot"), "success", str(out / "eval_info.json"),
                           str(out / "new" / "s.png")], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert plot.returncode == 0 and (out / "new" / "s.png").stat().st_size > 1000, plot.stderr[-2000:]
    loss = subprocess.run([str(BIN / "clip-rt-plot"), "loss", str(out), str(out / "l.png")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert loss.returncode == 2 and "Traceback" not in loss.stderr
    assert "tee train.log" in loss.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("command", "cause"),
    [
        (
            [
                "lerobot-train",
                "--policy.type=clip_rt",
                "--policy.clip_model=clip-rt-tinyy",
                "--dataset.repo_id=local/x",
            ],
            "unknown open_clip model 'clip-rt-tinyy' (--policy.clip_model); did you mean clip-rt-tiny?",
        ),
        (
            ["lerobot-eval", "--env.type=clip_rt_tabletop", "--env.task=fly", "--policy.path=unused"],
            "unknown tabletop task 'fly' (--env.task); choose one of point, pick",
        ),
        (["clip-rt-teleop", "--tasks=[fly]"], "error: unknown tasks ['fly']; choose from point, pick"),
        (["clip-rt-rollout", "--policy_path=unused", "--corrector=robot"], "error: --corrector must be none"),
    ],
)
def test_a_bad_setting_ends_with_its_cause(command, cause, tmp_path):
    """The plugin's own check is the last line on screen, not draccus's generic "Couldn't instantiate"."""
    result = subprocess.run([str(BIN / command[0]), *command[1:]], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)  # fmt: skip
    assert result.returncode != 0
    assert cause in result.stderr.strip().splitlines()[-1], result.stderr[-2000:]
