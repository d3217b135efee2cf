"""The tabletop sim: IK accuracy, workspace limits, gymnasium compliance and the LeRobot env hooks."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.envs import ClipRTTabletopEnv
from lerobot_clip_rt.envs.robot import HOME_ROTATION, WORKSPACE_HIGH
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.envs.tasks import TASKS
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, PRIMITIVE_TEXTS


@pytest.fixture
def env():
    environment = TabletopEnv("point")
    environment.reset(seed=0)
    yield environment
    environment.close()


def _primitive(text: str) -> np.ndarray:
    return LOOKUP_TABLE[PRIMITIVE_TEXTS.index(text)].copy()


@pytest.mark.parametrize(
    "text",
    ["move arm forward by 10cm", "move arm to the left by 20cm", "lower arm by 5cm", "raise arm up by 1cm",
     "move arm back by 5cm", "move arm to the right by 10cm"],
)  # fmt: skip
def test_ik_reaches_commanded_translation(env, text):
    action = _primitive(text)
    before = env.robot.tcp_pose()[0]
    _, _, _, _, info = env.step(action)
    after, rotation = env.robot.tcp_pose()
    np.testing.assert_allclose(after - before, action[:3], atol=2e-3)
    assert np.linalg.norm(Rotation.from_matrix(rotation @ HOME_ROTATION.T).as_rotvec()) < 0.01
    assert not info["clipped"] and info["reached_error"] < 2e-3


@pytest.mark.parametrize(
    ("text", "world_rotvec"),
    [
        ("roll arm 15 degrees clockwise", [0.2618, 0, 0]),
        ("tilt arm up 15 degrees", [0, -0.2618, 0]),
        ("yaw arm 45 degrees clockwise", [0, 0, -0.7854]),  # clockwise seen from above
        ("rotate gripper 45 degrees clockwise", [0, 0, -0.7854]),  # the same motion at home
    ],
)
def test_ik_reaches_commanded_rotation(env, text, world_rotvec):
    before = env.robot.tcp_pose()[0]
    env.step(_primitive(text))
    after, rotation = env.robot.tcp_pose()
    np.testing.assert_allclose(Rotation.from_matrix(rotation @ HOME_ROTATION.T).as_rotvec(), world_rotvec, atol=0.01)
    np.testing.assert_allclose(after, before, atol=2e-3)


def test_workspace_box_clips_and_reports(env):
    for _ in range(3):
        _, _, _, _, info = env.step(_primitive("raise arm up by 20cm"))
    assert info["clipped"]
    assert env.robot.tcp_pose()[0][2] == pytest.approx(WORKSPACE_HIGH[2], abs=2e-3)
    assert info["executed_action"][2] < 0.2


def test_bad_actions_are_rejected(env):
    with pytest.raises(ValueError, match="8D"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(8, np.nan))


def test_passes_gymnasium_env_checker():
    check_env(TabletopEnv("pick"), skip_render_check=False)


def test_observation_and_lerobot_hooks(env):
    observation, info = env.reset(seed=3)
    assert observation["pixels"]["image"].shape == (128, 128, 3)
    assert observation["pixels"]["image"].dtype == np.uint8
    assert observation["agent_pos"].shape == (7,)
    assert env.task_description.startswith("point at the ")
    assert info["is_success"] is False and env.episode_length == TASKS["point"].max_steps
    assert env.render().shape == (256, 256, 3)


def _lit_housing_pixels(observation: dict) -> int:
    """Pixels of the closed gripper's cyan light, lit or in shade: green and blue about equal, little
    red (no object is cyan: blue ones have far less green than blue, green ones far less blue)."""
    red, green, blue = observation["pixels"]["image"].astype(int).transpose(2, 0, 1)
    cyan = (green > 40) & (blue > 40) & (3 * red < green) & (green > 0.7 * blue) & (blue > 0.7 * green)
    return int(cyan.sum())


def test_the_gripper_housing_is_lit_only_while_the_fingers_are_closed():
    environment = TabletopEnv("pick", observation_width=64, observation_height=64, distractors=0)
    observation, _ = environment.reset(seed=0)
    assert _lit_housing_pixels(observation) == 0
    closed, *_ = environment.step(_primitive("close the gripper"))
    assert _lit_housing_pixels(closed) >= 30
    opened, *_ = environment.step(_primitive("open the gripper"))
    assert _lit_housing_pixels(opened) == 0
    environment.step(_primitive("close the gripper"))
    observation, _ = environment.reset(seed=1)
    assert _lit_housing_pixels(observation) == 0
    environment.close()


def test_an_env_without_observation_images_runs_the_same_episode():
    """The random baseline skips rendering: same physics, same success, a black image."""
    seeing = TabletopEnv("knock_over", observation_width=32, observation_height=32, distractors=0)
    blind = TabletopEnv("knock_over", observation_width=32, observation_height=32, distractors=0,
                        render_observations=False)  # fmt: skip
    rng = np.random.default_rng(3)
    seeing.reset(seed=7)
    observation, _ = blind.reset(seed=7)
    for action in LOOKUP_TABLE[rng.integers(len(LOOKUP_TABLE), size=6)]:
        expected, _, success, _, _ = seeing.step(action)
        observation, _, blind_success, _, _ = blind.step(action)
        assert blind_success == success
        np.testing.assert_allclose(observation["agent_pos"], expected["agent_pos"])
    assert observation["pixels"]["image"].shape == (32, 32, 3) and not observation["pixels"]["image"].any()
    assert expected["pixels"]["image"].any()
    seeing.close()
    blind.close()


def test_scenes_are_randomised_by_seed():
    env = TabletopEnv("push")
    instructions = set()
    for seed in range(6):
        env.reset(seed=seed)
        instructions.add(env.task_description)
    assert len(instructions) >= 4
    env.reset(seed=2)
    first = env.task_description, env.robot.body_pose(env.episode.target)[0]
    env.reset(seed=2)
    assert env.task_description == first[0]
    np.testing.assert_allclose(env.robot.body_pose(env.episode.target)[0], first[1])


def test_distractors_option_keeps_only_the_objects_the_task_needs():
    on_table = {}
    for task, distractors in (("point", 0), ("push", 0), ("point", None)):
        env = TabletopEnv(task, distractors=distractors)
        env.reset(seed=5)
        on_table[task, distractors] = [b for b in env.episode.colors if env.robot.body_pose(b)[0][2] > -0.1]
        env.close()
    assert len(on_table["point", 0]) == 1
    assert len(on_table["push", 0]) == 2
    assert len(on_table["point", None]) == 3


def test_episode_length_from_the_lerobot_env_config_reaches_the_env():
    config = ClipRTTabletopEnv(task="point", episode_length=23, observation_width=32, observation_height=32)
    vector_env = config.create_envs(n_envs=1)[config.type][0]
    assert vector_env.call("_max_episode_steps")[0] == 23  # what lerobot-eval reads
    vector_env.reset(seed=0)
    away = _primitive("move arm back by 1cm")[None]
    for step in range(1, 24):
        _, _, terminated, truncated, _ = vector_env.step(away)
        assert not terminated[0] and truncated[0] == (step == 23), step
    vector_env.close()


def test_importing_the_plugin_registers_names_only(tmp_path):
    """LeRobot imports the plugin for every command: no MuJoCo, no MUJOCO_GL, no files written."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    env.update(LIBERO_CONFIG_PATH=str(tmp_path / "libero"), XDG_CACHE_HOME=str(tmp_path / "cache"))
    code = (
        "import os, sys, gymnasium, lerobot_policy_clip_rt\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "from lerobot.robots import RobotConfig\n"
        "from lerobot.teleoperators import TeleoperatorConfig\n"
        "print('mujoco' in sys.modules, os.environ.get('MUJOCO_GL'), 'clip_rt_tabletop/pick' in gymnasium.registry,"
        " 'clip_rt_tabletop' in EnvConfig.get_known_choices(), 'clip_rt_tabletop' in RobotConfig.get_known_choices(),"
        " 'clip_rt_language' in TeleoperatorConfig.get_known_choices())"
    )
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.split() == ["False", "None", "True", "True", "True", "True"]
    assert not any(tmp_path.iterdir())
