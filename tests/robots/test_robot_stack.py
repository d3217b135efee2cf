"""LeRobot's robot stack on the sim: the robot, the language teleoperator, lerobot-record/-train/-rollout."""

from __future__ import annotations

import logging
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
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.robots import ClipRTArmConfig, ClipRTTabletopConfig
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES, CAMERA, NEW_SCENE, STATE_NAMES
from lerobot_clip_rt.supervision import SupervisionTable
from lerobot_clip_rt.teleoperators import ClipRTLanguageConfig
from lerobot_clip_rt.vocabulary import HOLD, MotionVocabulary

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


def test_the_sim_robot_says_where_the_tool_is_and_when_the_workspace_stops_it(robot, caplog):
    caplog.set_level(logging.INFO, logger="lerobot_clip_rt")
    left = OfflineTranslator().translate("move left a lot").action
    for _ in range(4):  # 80 cm asked; the workspace is 80 cm wide, centred near the tool
        robot.get_observation()
        robot.send_action(_action(left))
    said = [record.getMessage() for record in caplog.records]
    assert sum("tool at x" in line for line in said) == 4
    stopped = [line for line in said if "the workspace stopped the motion: 20 cm asked" in line]
    assert stopped and all(record.levelno == logging.WARNING for record in caplog.records if "stopped" in record.msg)


def test_a_command_that_never_disconnects_the_sim_robot_exits_without_egl_noise(tmp_path):
    """lerobot-rollout skips disconnect when its final push fails; EGL must still be freed in order."""
    script = (
        "from lerobot.robots import make_robot_from_config\n"
        "from lerobot_clip_rt.robots import ClipRTTabletopConfig\n"
        "robot = make_robot_from_config(ClipRTTabletopConfig(image_size=32))\n"
        "robot.connect()\nrobot.get_observation()\nraise SystemExit(3)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 3, result.stderr[-3000:]
    assert "Exception ignored" not in result.stderr and "EGLError" not in result.stderr, result.stderr[-3000:]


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


def test_typing_new_scene_resets_the_sim_table_between_episodes(tmp_path, robot):
    """lerobot-record's episodes tell the robot nothing: the person asks for the next scene."""
    commands = tmp_path / "say"
    commands.write_text("close the gripper\nnew scene\n")
    teleop = make_teleoperator_from_config(ClipRTLanguageConfig(input=str(commands), calibration_dir=tmp_path))
    teleop.connect()
    try:
        deadline = time.monotonic() + 10
        while teleop._lines.qsize() < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        home = robot.get_observation()
        robot.send_action(teleop.get_action())
        assert robot.get_observation()["gripper.pos"] == 0.0
        reset = teleop.get_action()
        assert reset[NEW_SCENE] == 1.0 and {k: reset[k] for k in ACTION_NAMES} == _action(HOLD)
        assert robot.send_action(reset) == {}
        assert [result[1:] for result in robot.results] == [(False, 1)]
        after = robot.get_observation()
        assert after["gripper.pos"] == 1.0 and after["x.pos"] == pytest.approx(home["x.pos"]) and robot.env.steps == 0
    finally:
        teleop.disconnect()


def test_typed_lines_become_actions_and_silence_holds(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="lerobot_clip_rt")
    commands = tmp_path / "say"
    config = ClipRTLanguageConfig(input=str(commands), calibration_dir=tmp_path, quiet_warning_s=0.3)
    teleop = make_teleoperator_from_config(config)
    teleop.connect()
    try:
        assert teleop.get_action() == _action(HOLD)
        assert "nothing typed" not in caplog.text
        time.sleep(0.4)
        teleop.get_action(), teleop.get_action()
        assert caplog.text.count("nothing typed into") == 1, "one warning per quiet stretch"
        with open(commands, "w") as pipe:  # another terminal's `cat > say`
            pipe.write("move left a lot\nfly to the moon\n\nclose the gripper\n")
        deadline = time.monotonic() + 10
        while teleop._lines.qsize() < 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert teleop.get_action() == pytest.approx(_action([0, 0.2, 0, 0, 0, 0, 0, -1]))
        assert teleop.get_action() == _action([0, 0, 0, 0, 0, 0, 0, 0]), "the refused line is skipped"
        assert teleop.get_action() == _action(HOLD)
        assert "empty line, nothing to do" in caplog.text
    finally:
        teleop.disconnect()
    assert not teleop.is_connected


def test_typing_into_the_terminal_that_lerobot_redraws_is_warned_against(tmp_path, monkeypatch, caplog):
    controller, terminal = pty.openpty()
    with os.fdopen(terminal, "r") as tty, os.fdopen(controller, "w"), open(os.devnull) as no_terminal:
        for stdin, warned in ((tty, True), (no_terminal, False)):
            monkeypatch.setattr(sys, "stdin", stdin)
            caplog.clear()
            teleop = make_teleoperator_from_config(ClipRTLanguageConfig(input="-", calibration_dir=tmp_path))
            teleop.connect()
            teleop.disconnect()
            assert ("redraw this terminal" in caplog.text) == warned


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
def test_lerobot_teleoperate_moves_the_sim_robot_as_typed(tmp_path):
    teleoperate = _lerobot("lerobot-teleoperate", "--robot.type=clip_rt_tabletop", "--robot.image_size=32",
                           "--teleop.type=clip_rt_language", "--fps=5", "--teleop_time_s=3",
                           stdin="", cwd=tmp_path)  # fmt: skip
    output = _finish(teleoperate, "move left a lot\nfly to the moon\nclose the gripper\n")
    assert "'move left a lot' -> move arm to the left by 20cm" in output
    assert "not executed: 'fly to the moon'" in output and "'close the gripper' -> close the gripper" in output


@pytest.fixture(scope="module")
def typed_policy(tmp_path_factory) -> Path:
    """Two episodes typed into lerobot-record on the sim robot, and a CLIP-RT trained on them."""
    work = tmp_path_factory.mktemp("typed")
    record = _lerobot("lerobot-record", *SIM_ROBOT, "--teleop.type=clip_rt_language",
                      f"--teleop.transcript={work / 'said.jsonl'}", "--dataset.repo_id=local/typed",
                      f"--dataset.root={work / 'typed'}",
                      "--dataset.num_episodes=2", f"--dataset.single_task={INSTRUCTION}", "--dataset.fps=5",
                      "--dataset.episode_time_s=3", "--dataset.reset_time_s=0", "--dataset.video=false",
                      "--dataset.push_to_hub=false", stdin="", cwd=work)  # fmt: skip
    _finish(record, "\n".join(SAID) + "\n")
    _finish(_lerobot("lerobot-train", "--policy.type=clip_rt", "--policy.clip_model=clip-rt-tiny",
                     "--policy.device=cpu", "--policy.push_to_hub=false", "--dataset.repo_id=local/typed",
                     f"--dataset.root={work / 'typed'}", "--dataset.video_backend=pyav", "--steps=3",
                     "--batch_size=4", "--num_workers=0", "--save_freq=3", f"--output_dir={work / 'train'}",
                     "--wandb.enable=false", cwd=work))  # fmt: skip
    return work / "train" / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_record_stores_the_typed_actions(typed_policy):
    frames = _frames(typed_policy.parents[3] / "typed")
    assert frames["episode_index"].nunique() == 2 and set(frames["task_index"]) == {0}
    actions = np.stack(frames["action"].to_numpy())
    moving = actions[~np.all(actions == HOLD, axis=1)]
    translator = OfflineTranslator()
    np.testing.assert_allclose(moving, [translator.translate(text).action for text in SAID], atol=1e-6)

    # The documented post-step: the typed words become the dataset's supervision column.
    work = typed_policy.parents[3]
    transcript = _lerobot("clip-rt-convert", "transcript", f"--dataset={work / 'typed'}",
                          f"--transcript={work / 'said.jsonl'}", f"--output={work / 'worded'}", cwd=work)  # fmt: skip
    convert = _finish(transcript)
    assert "spoken=5" in convert
    table = SupervisionTable.from_dataset_root(work / "worded")
    spoken = table.texts[table.texts != ""]
    assert list(spoken) == SAID and table.vocabulary is not None
    assert list(table.motion_ids[table.texts != ""][:3]) == list(MotionVocabulary.default().match_actions(moving[:3]))


@pytest.mark.slow
def test_lerobot_rollout_runs_clip_rt_and_records_a_dagger_correction(typed_policy, tmp_path):
    base = _lerobot("lerobot-rollout", "--strategy.type=base", f"--policy.path={typed_policy}", *SIM_ROBOT,
                    f"--task={INSTRUCTION}", "--duration=3", "--fps=5", cwd=tmp_path)  # fmt: skip
    rollout = _finish(base)
    assert "Rollout finished" in rollout and "new scene" in rollout

    # DAgger: LeRobot's keys (space pauses, tab starts and ends a correction) on its terminal, the
    # correction typed into a named pipe from a second one.
    keys, terminal = pty.openpty()
    say = tmp_path / "say"
    dagger = _lerobot("lerobot-rollout", "--strategy.type=dagger", "--strategy.num_episodes=1",
                      "--strategy.smooth_handover=false",
                      f"--policy.path={typed_policy}", *SIM_ROBOT, "--teleop.type=clip_rt_language",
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
    wait_for("'move left a lot' ->")
    os.write(keys, b"\t")
    assert dagger.wait(timeout=300) == 0, "".join(lines)[-4000:]
    corrected = _frames(tmp_path / "corrected")
    assert corrected["intervention"].all()
    assert any(np.allclose(a, [0, 0.2, 0, 0, 0, 0, 0, -1]) for a in corrected["action"]), (
        corrected["action"].tolist(),
        "".join(line for line in lines if "slower" not in line)[-3000:],
    )


# ------------------------------------------------------------------------ real arms (clip_rt_arm)


def test_the_urdf_of_the_sim_arm_has_its_forward_kinematics(tmp_path):
    import mujoco
    from lerobot.model.kinematics import RobotKinematics

    from lerobot_clip_rt.envs.robot import TabletopRobot
    from lerobot_clip_rt.envs.scene import ARM_JOINTS
    from lerobot_clip_rt.robots.arm_urdf import TCP_FRAME, write_arm_urdf

    kinematics = RobotKinematics(str(write_arm_urdf(tmp_path / "arm.urdf")), TCP_FRAME, list(ARM_JOINTS))
    sim = TabletopRobot(32, 32)
    try:
        for joints in np.random.default_rng(0).uniform(-2.5, 2.5, (5, len(ARM_JOINTS))):
            sim.data.qpos[sim.arm_qpos] = joints
            mujoco.mj_forward(sim.model, sim.data)
            position, rotation = sim.tcp_pose()
            pose = kinematics.forward_kinematics(np.degrees(joints))
            np.testing.assert_allclose(pose[:3, 3], position, atol=1e-8)
            np.testing.assert_allclose(pose[:3, :3], rotation, atol=1e-8)
    finally:
        sim.close()


def _sim_as_joint_arm(tmp_path: Path) -> ClipRTArmConfig:
    """The sim arm as a joint-position robot behind clip_rt_arm (its preset): the real-arm path, testable here."""
    arm = ClipRTTabletopConfig(control="joints", image_size=32, calibration_dir=tmp_path)
    return ClipRTArmConfig(arm=arm, calibration_dir=tmp_path)


def test_clip_rt_arm_presets_the_sim_arm_and_asks_a_real_arm_for_its_urdf(tmp_path):
    from lerobot.robots.so_follower import SO101FollowerConfig

    from lerobot_clip_rt.envs.robot import WORKSPACE_HIGH

    sim = _sim_as_joint_arm(tmp_path)
    assert sim.urdf is None and sim.target_frame == "tcp" and sim.workspace_max == list(WORKSPACE_HIGH)
    real = ClipRTArmConfig(arm=SO101FollowerConfig(port="/dev/null"), urdf=tmp_path / "so101.urdf")
    assert real.target_frame == "gripper_frame_link" and real.motor_names[0] == "shoulder_pan"
    with pytest.raises(ConfigError, match=r"--robot.urdf is required: the arm's URDF"):
        ClipRTArmConfig(arm=SO101FollowerConfig(port="/dev/null"))


def _tick(arm, action: dict | None = None) -> dict:
    """One control tick, as LeRobot's loops run it: observe, then act."""
    observation = arm.get_observation()
    arm.send_action(action or {})
    return observation


ARM_PRIMITIVES = (
    "move left 5 cm",
    "lower the arm 10 cm",
    "tilt arm up 45 degrees",
    "rotate the gripper 45 degrees clockwise",
    "roll arm 15 degrees clockwise",
    "close the gripper",
)


def test_a_joint_arm_executes_primitives_as_the_sim_does(tmp_path):
    """LeRobot's EE steps and placo on the arm's URDF land where the sim's own delta control does."""
    from scipy.spatial.transform import Rotation

    from lerobot_clip_rt.envs.tabletop import TabletopEnv

    arm = make_robot_from_config(_sim_as_joint_arm(tmp_path))
    reference = TabletopEnv("point", 32, 32)
    arm.connect()
    try:
        reference.reset(seed=0)
        assert set(arm.observation_features) == {CAMERA, *STATE_NAMES}
        translator = OfflineTranslator()
        for text in ARM_PRIMITIVES:
            action = translator.translate(text).action
            observation = _tick(arm, _action(action))
            while arm.is_moving:
                _tick(arm)
            reference.step(action)
            position, rotation = arm.arm.env.robot.tcp_pose()
            expected_position, expected_rotation = reference.robot.tcp_pose()
            assert np.abs(position - expected_position).max() < 4e-3, text
            assert Rotation.from_matrix(rotation @ expected_rotation.T).magnitude() < np.radians(1), text
        assert not arm.arm.env.robot.gripper_open
        assert arm.get_observation()["gripper.pos"] == 0.0
        np.testing.assert_allclose([observation[n] for n in STATE_NAMES[:3]], expected_position, atol=4e-3)
    finally:
        arm.disconnect()
        reference.close()


def test_a_joint_arm_runs_one_waypoint_per_tick_and_completes_each_primitive(tmp_path):
    """lerobot-record's loop at 30 fps must not wait for a whole primitive inside send_action."""
    translate = OfflineTranslator().translate
    left, lower = _action(translate("move left 5 cm").action), _action(translate("lower the arm 10 cm").action)
    arm = make_robot_from_config(_sim_as_joint_arm(tmp_path))
    arm.connect()
    try:
        start = arm.get_observation()
        assert arm.send_action(left) == left and arm.is_moving
        assert arm.send_action(lower) == {}  # a second command in the same tick
        first = arm.get_observation()
        assert 0.005 < first["y.pos"] - start["y.pos"] < 0.015  # one 1 cm waypoint, not 5 cm
        ticks = 1
        while arm.is_moving:
            arm.send_action(lower)  # arrives while the primitive runs: not executed
            ticks += 1
            arm.get_observation()
        end = arm.get_observation()
        assert ticks == 5
        assert abs(end["y.pos"] - start["y.pos"] - 0.05) < 4e-3
        assert abs(end["z.pos"] - start["z.pos"]) < 4e-3
        arm.send_action(left)
        arm.send_action({**_action(HOLD), NEW_SCENE: 1.0})
        assert not arm.is_moving, "a new scene drops the primitive under way"
        assert arm.get_observation()["y.pos"] == pytest.approx(start["y.pos"], abs=1e-3), "and starts at home"
    finally:
        arm.disconnect()


@pytest.mark.slow
def test_lerobot_rollout_drives_a_joint_arm_through_clip_rt_arm(typed_policy, tmp_path):
    rollout = _finish(_lerobot(
        "lerobot-rollout", "--strategy.type=base", f"--policy.path={typed_policy}", "--play_sounds=false",
        "--robot.type=clip_rt_arm", "--robot.arm.type=clip_rt_tabletop", "--robot.arm.control=joints",
        "--robot.arm.image_size=32", f"--robot.arm.instruction={INSTRUCTION}", f"--task={INSTRUCTION}",
        "--duration=3", "--fps=30", cwd=tmp_path,
    ))  # fmt: skip
    assert "Rollout finished" in rollout and "new scene" in rollout
