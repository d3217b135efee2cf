"""LeRobot's robot stack on the sim: the robot, the language teleoperator, lerobot-record/-train/-rollout."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from lerobot.robots import make_robot_from_config
from lerobot.teleoperators import make_teleoperator_from_config

from lerobot_clip_rt.data.translate import OfflineTranslator
from lerobot_clip_rt.robots import ClipRTTabletopConfig
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES, CAMERA, STATE_NAMES
from lerobot_clip_rt.teleoperators import ClipRTLanguageConfig
from lerobot_clip_rt.vocabulary import HOLD

BIN = Path(sys.executable).parent
INSTRUCTION = "point at the red cup"


def _action(values) -> dict[str, float]:
    return {name: float(v) for name, v in zip(ACTION_NAMES, values, strict=True)}


@pytest.fixture
def robot(tmp_path):
    config = ClipRTTabletopConfig(task="point", image_size=32, calibration_dir=tmp_path / "calibration")
    robot = make_robot_from_config(config)
    robot.connect()
    yield robot
    robot.disconnect()


def test_the_sim_robot_observes_and_executes_one_delta_per_tick(robot):
    observation = robot.get_observation()
    assert set(observation) == set(robot.observation_features) == {CAMERA, *STATE_NAMES}
    assert observation[CAMERA].shape == (32, 32, 3) and observation[CAMERA].dtype == np.uint8
    left = _action(OfflineTranslator().translate("move left 5 cm").action)
    executed = robot.send_action(left)
    assert executed["y.vel"] == pytest.approx(0.05)
    after = robot.get_observation()
    assert after["y.pos"] - observation["y.pos"] == pytest.approx(0.05, abs=2e-3)
    assert robot.send_action(left) == {}, "the same action object again is LeRobot's hold"
    assert robot.send_action(dict(left)) != {}, "a new command after that observation is a step"
    assert robot.send_action(dict(left)) == {}, "a second command in one tick is not executed"
    steps = robot.env.steps
    robot.get_observation()
    assert robot.send_action(_action(HOLD)) == _action(HOLD) and robot.env.steps == steps, "HOLD takes no step"
    assert robot.get_observation()["y.pos"] == pytest.approx(after["y.pos"] + 0.05, abs=2e-3)
    robot.get_observation()
    with pytest.raises(KeyError, match="lacks"):
        robot.send_action({"x.vel": 0.1})


def test_the_sim_robot_starts_a_new_scene_when_one_ends(tmp_path):
    config = ClipRTTabletopConfig(task="point", image_size=32, episode_length=2, instruction=INSTRUCTION,
                                  calibration_dir=tmp_path)  # fmt: skip
    robot = make_robot_from_config(config)
    robot.connect()
    try:
        assert robot.instruction == INSTRUCTION
        first = robot.get_observation()
        for _ in range(2):
            robot.send_action(_action([0, 0.05, 0, 0, 0, 0, 0, -1]))
            robot.get_observation()
        assert robot.results == [(INSTRUCTION, False, 2)]
        assert robot.env.steps == 0 and robot.instruction == INSTRUCTION
        assert robot.get_observation()["y.pos"] == pytest.approx(first["y.pos"]), "a new scene starts at home"
    finally:
        robot.disconnect()


def test_typed_lines_become_actions_and_silence_holds(tmp_path):
    commands = tmp_path / "say"
    teleop = make_teleoperator_from_config(ClipRTLanguageConfig(input=str(commands), calibration_dir=tmp_path))
    teleop.connect()
    try:
        assert teleop.get_action() == _action(HOLD)
        with open(commands, "w") as pipe:  # another terminal's `cat > say`
            pipe.write("move left a lot\nfly to the moon\n\nclose the gripper\n")
        deadline = time.monotonic() + 10
        while teleop._lines.qsize() < 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert teleop.get_action() == pytest.approx(_action([0, 0.2, 0, 0, 0, 0, 0, -1]))
        assert teleop.get_action() == _action([0, 0, 0, 0, 0, 0, 0, 0]), "the refused line is skipped"
        assert teleop.get_action() == _action(HOLD)
    finally:
        teleop.disconnect()
    assert not teleop.is_connected


# ------------------------------------------------------------------------ LeRobot's own commands


def _lerobot(command: str, *args: str, stdin: str | int | None = None, cwd: Path) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.Popen([str(BIN / command), *args], cwd=cwd, env=env,
                            stdin=subprocess.PIPE if isinstance(stdin, str) else stdin, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip


def _finish(process: subprocess.Popen, stdin: str | None = None) -> str:
    output, _ = process.communicate(stdin, timeout=600)
    assert process.returncode == 0, output[-4000:]
    return output


def _frames(root: Path):
    return pq.read_table(sorted(root.glob("data/**/*.parquet"))).to_pandas()


SIM_ROBOT = (
    "--play_sounds=false",
    "--robot.type=clip_rt_tabletop",
    "--robot.image_size=32",
    f"--robot.instruction={INSTRUCTION}",
)
SAID = ["move left a lot", "lower the arm a bit", "close the gripper", "tilt arm up 15 degrees", "move back 7 cm"]


@pytest.mark.slow
def test_record_train_rollout_and_a_dagger_correction_through_lerobots_commands(tmp_path):
    record = _lerobot("lerobot-record", *SIM_ROBOT, "--teleop.type=clip_rt_language",
                      "--dataset.repo_id=local/typed", f"--dataset.root={tmp_path / 'typed'}",
                      "--dataset.num_episodes=2", f"--dataset.single_task={INSTRUCTION}", "--dataset.fps=5",
                      "--dataset.episode_time_s=3", "--dataset.reset_time_s=0", "--dataset.video=false",
                      "--dataset.push_to_hub=false", stdin="", cwd=tmp_path)  # fmt: skip
    _finish(record, "\n".join(SAID) + "\n")
    frames = _frames(tmp_path / "typed")
    assert frames["episode_index"].nunique() == 2 and set(frames["task_index"]) == {0}
    actions = np.stack(frames["action"].to_numpy())
    moving = actions[~np.all(actions == HOLD, axis=1)]
    translator = OfflineTranslator()
    np.testing.assert_allclose(moving, [translator.translate(text).action for text in SAID], atol=1e-6)

    _finish(_lerobot("lerobot-train", "--policy.type=clip_rt", "--policy.clip_model=clip-rt-tiny",
                     "--policy.device=cpu", "--policy.push_to_hub=false", "--dataset.repo_id=local/typed",
                     f"--dataset.root={tmp_path / 'typed'}", "--dataset.video_backend=pyav", "--steps=3",
                     "--batch_size=4", "--num_workers=0", "--save_freq=3", f"--output_dir={tmp_path / 'train'}",
                     "--wandb.enable=false", cwd=tmp_path))  # fmt: skip
    policy = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"

    rollout = _finish(_lerobot("lerobot-rollout", "--strategy.type=base", f"--policy.path={policy}", *SIM_ROBOT,
                               f"--task={INSTRUCTION}", "--duration=3", "--fps=5", cwd=tmp_path))  # fmt: skip
    assert "Rollout finished" in rollout and "new scene" in rollout

    # DAgger: LeRobot's keys (space pauses, tab starts and ends a correction) on its terminal, the
    # correction typed into a named pipe from a second one.
    keys, terminal = pty.openpty()
    say = tmp_path / "say"
    dagger = _lerobot("lerobot-rollout", "--strategy.type=dagger", "--strategy.num_episodes=1",
                      f"--policy.path={policy}", *SIM_ROBOT, "--teleop.type=clip_rt_language",
                      f"--teleop.input={say}", "--dataset.repo_id=local/rollout_corrected",
                      f"--dataset.root={tmp_path / 'corrected'}", f"--dataset.single_task={INSTRUCTION}",
                      "--dataset.video=false", "--dataset.push_to_hub=false", "--fps=5", "--duration=300",
                      stdin=terminal, cwd=tmp_path)  # fmt: skip
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(dagger.stdout), daemon=True).start()

    def wait_for(text: str) -> None:
        deadline = time.monotonic() + 300
        while not any(text in line for line in lines):
            assert time.monotonic() < deadline and dagger.poll() is None, "".join(lines)[-4000:]
            time.sleep(0.1)

    wait_for("corrections-only recording started")
    os.write(keys, b" ")
    wait_for("autonomous -> paused")
    os.write(keys, b"\t")
    wait_for("paused -> correcting")
    with open(say, "w") as pipe:
        pipe.write("move left a lot\n")
    wait_for("'move left a lot'")
    os.write(keys, b"\t")
    assert dagger.wait(timeout=300) == 0, "".join(lines)[-4000:]
    corrected = _frames(tmp_path / "corrected")
    assert corrected["intervention"].all()
    assert any(np.allclose(a, [0, 0.2, 0, 0, 0, 0, 0, -1]) for a in corrected["action"])
