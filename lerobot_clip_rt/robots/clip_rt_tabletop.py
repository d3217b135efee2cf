"""``ClipRTTabletop``: the tabletop env behind LeRobot's ``Robot`` interface.

The same ``TabletopEnv`` that ``lerobot-eval`` steps is driven here by LeRobot's robot loops
(lerobot-record, lerobot-teleoperate, lerobot-rollout), so every real-robot command line runs,
and is tested, on this machine. The robot plays the person who resets the scene: when a scene is
solved or its step budget is used up, the outcome is logged and the next observation comes from
a new scene.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from lerobot.robots.robot import Robot

from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.robots.config_clip_rt_tabletop import (
    ACTION_NAMES,
    CAMERA,
    GRIPPER_CLOSED,
    JOINT_NAMES,
    NEW_SCENE,
    STATE_NAMES,
    ClipRTTabletopConfig,
)
from lerobot_clip_rt.robots.delta_ticks import DeltaTicks
from lerobot_clip_rt.vocabulary import GRIPPER_KEEP, is_hold

logger = logging.getLogger(__name__)

MAX_SCENE_DRAWS = 2000
"""Seeds tried for a scene with the requested instruction before giving up."""


def joint_state(env: TabletopEnv) -> np.ndarray:
    """The arm as a joint-position robot reports it: joints in degrees, then the gripper (0 open,
    GRIPPER_CLOSED closed), in ``JOINT_NAMES`` order."""
    return np.append(np.degrees(env.joints()), 0.0 if env.robot.gripper_open else GRIPPER_CLOSED)


def step_joint_targets(env: TabletopEnv, targets: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
    """One env step towards absolute targets in ``joint_state``'s units; the gripper closes from
    half of GRIPPER_CLOSED on. Returns what ``TabletopEnv.step_joints`` does."""
    close = targets[-1] >= GRIPPER_CLOSED / 2
    command = GRIPPER_KEEP if close == (not env.robot.gripper_open) else float(not close)
    return env.step_joints(np.radians(targets[:-1]), command)


class ClipRTTabletop(Robot):
    config_class = ClipRTTabletopConfig
    name = "clip_rt_tabletop"

    def __init__(self, config: ClipRTTabletopConfig):
        super().__init__(config)
        self.config = config
        self.env: TabletopEnv | None = None
        self.results: list[tuple[str, bool, int]] = []
        """(instruction, solved, steps) of every finished scene."""
        self._next_seed = config.seed
        self._scene_over = False
        self._ticks = DeltaTicks()

    @property
    def observation_features(self) -> dict:
        size = self.config.image_size
        return {CAMERA: (size, size, 3), **dict.fromkeys(self._state_names, float)}

    @property
    def cameras(self) -> dict[str, tuple[int, int, int]]:
        """The one rendered camera and its frame shape (LeRobot's scripts size their image writers by it)."""
        return {CAMERA: self.observation_features[CAMERA]}

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(JOINT_NAMES if self._joints else ACTION_NAMES, float)

    @property
    def _joints(self) -> bool:
        return self.config.control == "joints"

    @property
    def _state_names(self) -> tuple[str, ...]:
        return JOINT_NAMES if self._joints else STATE_NAMES

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        if self.env is not None:
            raise RuntimeError(f"{self} is already connected")
        size = self.config.image_size
        self.env = TabletopEnv(
            self.config.task,
            observation_width=size,
            observation_height=size,
            episode_length=self.config.episode_length,
            distractors=self.config.distractors,
            render_observations=False,  # get_observation renders; a step's own image would go unused
        )
        self._new_scene()
        self.env.camera_image()  # the renderer starts here (0.2 s), as a camera connects, not in the first tick

    def calibrate(self) -> None:
        """Nothing to calibrate in simulation."""

    def configure(self) -> None:
        """Nothing to configure in simulation."""

    @property
    def instruction(self) -> str:
        """The current scene's instruction."""
        return self._env().task_description

    def get_observation(self) -> dict[str, Any]:
        env = self._env()
        if self._scene_over:
            self._new_scene()
        state = joint_state(env) if self._joints else env.state()
        self._ticks.observed()
        names = self._state_names
        return {CAMERA: env.camera_image(), **{name: float(v) for name, v in zip(names, state, strict=True)}}

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        """Execute one 8D end-effector delta; returns the executed one (after workspace clipping).

        Only one delta per control tick is executed (``DeltaTicks``); a pose with the state's keys
        (lerobot-rollout returning to the start) is ignored as well, since the next scene starts at
        home. ``HOLD`` (what the language teleoperator sends while nobody speaks) takes no sim step,
        so waiting for a person never uses up a scene's step budget. ``NEW_SCENE`` set ends the
        scene unsolved; the next observation comes from a new one.
        """
        env = self._env()
        if action.get(NEW_SCENE):
            self._end_scene(solved=False)
            return {}
        if self._joints:
            return self._send_joints(action)
        command = self._ticks.command(action, self)
        if command is None:
            return {}
        if is_hold(command[None])[0]:
            return dict(zip(ACTION_NAMES, command.tolist(), strict=True))
        _, _, terminated, truncated, info = env.step(command)
        self._report(command, info)
        if terminated or truncated:
            self._end_scene(solved=bool(terminated))
        return dict(zip(ACTION_NAMES, info["executed_action"].tolist(), strict=True))

    def _report(self, command: np.ndarray, info: dict[str, Any]) -> None:
        """Where the tool is now, for a person steering by text; a warning when the workspace
        shortened the motion (four "move left a lot" ask for 80 cm)."""
        env = self._env()
        if info["clipped"]:
            asked, moved = (100 * np.linalg.norm(v[:3]) for v in (command, info["executed_action"]))
            logger.warning("%s: the workspace stopped the motion: %.0f cm asked, %.0f cm moved", self.name, asked,
                           moved)  # fmt: skip
        x, y, z = 100 * env.state()[:3]
        logger.info("%s: tool at x %.0f, y %.0f, z %.0f cm, gripper %s (step %d)", self.name, x, y, z,
                    "open" if env.robot.gripper_open else "closed", env.steps)  # fmt: skip

    def _send_joints(self, action: dict[str, Any]) -> dict[str, Any]:
        """Absolute joint targets (degrees) and gripper position, as a real follower arm takes them."""
        missing = [name for name in JOINT_NAMES if name not in action]
        if missing:
            raise KeyError(f"{self}: the action lacks {missing}; it needs {list(JOINT_NAMES)}")
        _, _, terminated, _, _ = step_joint_targets(self._env(), np.array([action[name] for name in JOINT_NAMES]))
        if terminated:
            self._end_scene(solved=True)
        return {name: float(action[name]) for name in JOINT_NAMES}

    def _end_scene(self, solved: bool) -> None:
        env = self._env()
        self.results.append((env.task_description, solved, env.steps))
        logger.info("%s: scene %d %s after %d steps: %s (%d of %d solved)", self.name, len(self.results),
                    "solved" if solved else "not solved", env.steps, env.task_description,
                    sum(solved for _, solved, _ in self.results), len(self.results))  # fmt: skip
        self._scene_over = True

    def disconnect(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None

    def _env(self) -> TabletopEnv:
        if self.env is None:
            raise RuntimeError(f"{self} is not connected")
        return self.env

    def _new_scene(self) -> None:
        env, wanted = self._env(), self.config.instruction
        for _ in range(MAX_SCENE_DRAWS):
            env.reset(seed=self._next_seed)
            self._next_seed += 1
            if wanted is None or env.task_description.lower() == wanted.strip().lower():
                self._scene_over = False
                logger.info("%s: new scene (seed %d): %s", self.name, self._next_seed - 1, env.task_description)
                return
        raise ValueError(
            f"--robot.instruction='{wanted}': no '{self.config.task}' scene among {MAX_SCENE_DRAWS} seeds from "
            f"{self._next_seed - MAX_SCENE_DRAWS} has it; the last one drawn was '{env.task_description}'"
        )
