"""``clip_rt_tabletop``: a gymnasium env of the paper's tabletop, for LeRobot's train and eval loops.

Actions are 8D end-effector deltas exactly as in the lookup table (Appendix B):
``[x, y, z, roll, pitch, yaw, gripper_rotation, gripper]`` in metres and radians, with the
gripper command -1 keep, 0 close, 1 open (values are read as < -0.5 keep, < 0.5 close, else open).
Observations: ``pixels/image`` (H, W, 3) uint8 from the fixed camera (across the table, facing
the arm: at 64 px the paper's view from behind the arm hides the fingers) and ``agent_pos``:
tool position (3), tool rotation relative to the home pose as a rotation vector (3) and the
gripper state (1 open, 0 closed).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.envs.robot import HOME_ROTATION, TabletopRobot
from lerobot_clip_rt.envs.scene import STATE_DIM
from lerobot_clip_rt.envs.tasks import KIND_OF, REST_HEIGHT, TASKS, Episode
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE

ACTION_LOW = np.array([-0.2, -0.2, -0.2, -1.5708, -1.5708, -1.5708, -1.5708, -1.0], dtype=np.float32)
ACTION_HIGH = np.array([0.2, 0.2, 0.2, 1.5708, 1.5708, 1.5708, 1.5708, 1.0], dtype=np.float32)


class TabletopEnv(gym.Env):
    """One of the paper's 18 tabletop tasks on the simulated UR5-like arm; see ``lerobot_clip_rt.envs.tasks``."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        task: str = "point",
        observation_width: int = 128,
        observation_height: int = 128,
        render_mode: str = "rgb_array",
        visualization_width: int = 256,
        visualization_height: int = 256,
        episode_length: int | None = None,
        distractors: int | None = None,
        render_observations: bool = True,
    ):
        if task not in TASKS:
            raise ValueError(f"unknown tabletop task '{task}'; choose one of {', '.join(TASKS)}")
        self.task = TASKS[task]
        self.distractors = distractors
        self.render_observations = render_observations
        """False leaves the observation image black: half the step's cost, for policies that ignore
        it (the random-primitive baseline)."""
        self.render_mode = render_mode
        self.episode_length = episode_length or self.task.max_steps
        """Steps before an episode is truncated (None: the task's own budget)."""
        self._size = (observation_height, observation_width)
        self._render_size = (visualization_height, visualization_width)
        self.robot = TabletopRobot(
            max(observation_width, visualization_width), max(observation_height, visualization_height)
        )
        self.episode: Episode | None = None
        self.steps = 0
        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict({"image": spaces.Box(0, 255, (*self._size, 3), dtype=np.uint8)}),
                "agent_pos": spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float64),
            }
        )

    @property
    def task_description(self) -> str:
        """The episode's instruction; LeRobot's eval loop passes it to the policy as ``task``."""
        return self.episode.instruction if self.episode else ""

    @property
    def target_choices(self) -> int:
        """How many of the current scene's objects ``reset``'s ``target`` option can name."""
        return len(self.episode.colors) if self.task.any_object_is_target else 1

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """``options={"target": k}`` names the scene's k-th object in the instruction (point and
        pick; ``Task.name_object``): the same scene as with 0, another object to go to."""
        super().reset(seed=seed)
        self.robot.reset()
        self.episode = self.task.setup(self.robot, self.np_random, self.distractors)
        self.task.name_object(self.episode, int((options or {}).get("target", 0)))
        self.robot.settle()
        self.steps = 0
        return self._observation(), self._info(clipped=False, reached_error=0.0)

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (8,) or not np.isfinite(action).all():
            raise ValueError(f"expected a finite 8D end-effector action, got {action}")
        result = self.robot.move(action[:3], action[3:6], float(action[6]))
        executed = action.copy()
        executed[:3] = result.executed_translation
        return self._conclude_step(action[7], result.clipped, result.reached_error, executed.astype(np.float32))

    def step_joints(self, joints: np.ndarray, gripper: float) -> tuple[dict, float, bool, bool, dict]:
        """One step in joint space, for the arm driven as a joint-position robot: arm joint targets
        (radians) and the gripper command (-1 keep, 0 close, 1 open). Returns what ``step`` does."""
        joints = np.asarray(joints, dtype=np.float64).reshape(-1)
        if joints.shape != (len(self.robot.arm_qpos),) or not np.isfinite(joints).all():
            raise ValueError(f"expected {len(self.robot.arm_qpos)} finite joint targets, got {joints}")
        self.robot.move_joints(joints)
        return self._conclude_step(gripper, clipped=False, reached_error=0.0)

    def _conclude_step(
        self, gripper: float, clipped: bool, reached_error: float, executed: np.ndarray | None = None
    ) -> tuple[dict, float, bool, bool, dict]:
        """After the arm moved: the gripper command, grasp bookkeeping, the task's step hook, and
        the step's observation, reward, terminated, truncated and info."""
        if gripper >= -0.5:
            self.robot.set_gripper(bool(gripper >= 0.5), [self.episode.target, *self._others()])
        if self.robot.attached == self.episode.target:
            height = self.robot.body_pose(self.episode.target)[0][2]
            self.episode.grasped = True
            self.episode.lifted |= height > 0.08
            rest = REST_HEIGHT.get(KIND_OF[self.episode.target], height)
            self.episode.peak_lift = max(self.episode.peak_lift, height - rest)
        self.task.after_step(self.robot, self.episode)
        self.steps += 1
        info = self._info(clipped=clipped, reached_error=reached_error)
        if executed is not None:
            info["executed_action"] = executed
        truncated = self.steps >= self.episode_length
        return self._observation(), float(info["is_success"]), bool(info["is_success"]), truncated, info

    @property
    def _max_episode_steps(self) -> int:
        """``lerobot-eval`` reads the step budget under this name (as LeRobot's own envs expose it)."""
        return self.episode_length

    def render(self) -> np.ndarray:
        return self.robot.camera_image(self._render_size)

    def camera_image(self) -> np.ndarray:
        """The observation camera's current image (H, W, 3) uint8."""
        return self.robot.camera_image(self._size)

    def close(self) -> None:
        self.robot.close()

    # ------------------------------------------------------------------------------ internals

    def _others(self) -> list[str]:
        return [b for b in self.episode.colors if b != self.episode.target]

    def joints(self) -> np.ndarray:
        return self.robot.data.qpos[self.robot.arm_qpos].copy()

    def state(self) -> np.ndarray:
        """Tool position, tool rotation relative to home (rotation vector), gripper (1 open)."""
        position, rotation = self.robot.tcp_pose()
        relative = Rotation.from_matrix(rotation @ HOME_ROTATION.T).as_rotvec()
        return np.concatenate([position, relative, [float(self.robot.gripper_open)]])

    def _observation(self) -> dict[str, Any]:
        image = self.camera_image() if self.render_observations else np.zeros((*self._size, 3), dtype=np.uint8)
        return {"pixels": {"image": image}, "agent_pos": self.state()}

    def _info(self, clipped: bool, reached_error: float) -> dict[str, Any]:
        return {
            "is_success": bool(self.task.success(self.robot, self.episode)),
            "task": self.episode.instruction,
            "clipped": clipped,
            "reached_error": reached_error,
            "grasped": self.robot.attached or "",
        }


def random_primitive(rng: random.Random) -> Callable[..., np.ndarray]:
    """The chance baseline: ``act`` for ``count_successes`` that draws a lookup-table action
    uniformly at every step, whatever it sees."""
    return lambda *_: LOOKUP_TABLE[rng.randrange(len(LOOKUP_TABLE))]


def count_successes(
    env: TabletopEnv, act: Callable[[dict[str, Any], str], np.ndarray], episodes: int, first_seed: int,
    target: int = 0,
) -> int:  # fmt: skip
    """Episodes that ``act(observation, instruction) -> 8D action`` solves, on seeds ``first_seed + i``
    (``target``: which object of each scene the instruction names, ``reset``'s option).

    Each episode runs until success or the env's step budget, as ``lerobot-eval`` does.
    """
    successes = 0
    for episode in range(episodes):
        observation, _ = env.reset(seed=first_seed + episode, options={"target": target})
        for _ in range(env.episode_length):
            observation, _, terminated, _, _ = env.step(act(observation, env.task_description))
            if terminated:
                successes += 1
                break
    return successes
