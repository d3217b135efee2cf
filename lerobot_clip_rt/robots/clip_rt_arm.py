"""``ClipRTArm``: a LeRobot joint-position arm behind CLIP-RT's 8D end-effector delta interface.

With it every LeRobot command that takes ``--robot.type`` drives a real arm with CLIP-RT, stock:
lerobot-record with the language teleoperator, lerobot-rollout with a trained policy (base,
DAgger). Observations are the arm's cameras and the tool pose from forward kinematics; each delta
is executed as waypoints through ``make_clip_rt_arm_pipeline``, one per control tick, and the arm
completes a primitive before it takes the next, as the paper's robot does.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from lerobot.model.kinematics import RobotKinematics
from lerobot.robots import make_robot_from_config
from lerobot.robots.robot import Robot
from scipy.spatial.transform import Rotation

from lerobot_clip_rt import CACHE_DIR
from lerobot_clip_rt.robots.arm_urdf import write_arm_urdf
from lerobot_clip_rt.robots.clip_rt_tabletop import ClipRTTabletop
from lerobot_clip_rt.robots.config_clip_rt_arm import ClipRTArmConfig
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES, NEW_SCENE, STATE_NAMES
from lerobot_clip_rt.robots.delta_ticks import DeltaTicks
from lerobot_clip_rt.robots.processor_clip_rt_arm import make_clip_rt_arm_pipeline
from lerobot_clip_rt.vocabulary import GRIPPER_KEEP, is_hold

SIM_ARM_URDF = CACHE_DIR / "sim_arm.urdf"
"""Where the sim arm's URDF is written when ``--robot.urdf`` is not given."""


class ClipRTArm(Robot):
    config_class = ClipRTArmConfig
    name = "clip_rt_arm"

    def __init__(self, config: ClipRTArmConfig):
        super().__init__(config)
        self.config = config
        urdf = config.urdf or write_arm_urdf(SIM_ARM_URDF)
        if not urdf.is_file():
            raise FileNotFoundError(f"--robot.urdf={urdf}: no such file")
        self.arm = make_robot_from_config(config.arm)
        self.kinematics = RobotKinematics(str(urdf), config.target_frame, config.motor_names[:-1])
        self.pipeline = make_clip_rt_arm_pipeline(
            self.kinematics,
            config.motor_names,
            config.workspace_min,
            config.workspace_max,
            config.max_ee_step_m,
            config.gripper_closed,
            config.orientation_weight,
        )
        self._home_rotation = np.eye(3)
        self._ticks = DeltaTicks()
        self._joints: dict[str, float] = {}
        """The joint positions the next waypoint starts from: observed, or the last targets sent."""
        self._waypoints: list[np.ndarray] = []
        """What remains of the primitive being executed, one waypoint per control tick."""
        self._tick_open = False

    @property
    def cameras(self) -> dict:
        return getattr(self.arm, "cameras", {})

    @property
    def _camera_features(self) -> dict:
        return {key: shape for key, shape in self.arm.observation_features.items() if isinstance(shape, tuple)}

    @property
    def observation_features(self) -> dict:
        return {**self._camera_features, **dict.fromkeys(STATE_NAMES, float)}

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self.arm.is_connected

    @property
    def is_calibrated(self) -> bool:
        return self.arm.is_calibrated

    def connect(self, calibrate: bool = True) -> None:
        self.arm.connect(calibrate)
        self._home_rotation = self._tool_pose(self.arm.get_observation())[:3, :3]

    def calibrate(self) -> None:
        self.arm.calibrate()

    def configure(self) -> None:
        self.arm.configure()

    @property
    def is_moving(self) -> bool:
        """A primitive is under way: commands sent meanwhile are not executed."""
        return bool(self._waypoints)

    def get_observation(self) -> dict[str, Any]:
        """The arm's camera frames, and the tool pose: position (m), rotation since connecting
        (rotation vector) and the gripper (1 open, 0 closed), like the sim's state."""
        observation = self.arm.get_observation()
        self._joints = {f"{name}.pos": float(observation[f"{name}.pos"]) for name in self.config.motor_names}
        self._tick_open = True
        pose = self._tool_pose(observation)
        rotation = Rotation.from_matrix(pose[:3, :3] @ self._home_rotation.T).as_rotvec()
        opening = 1.0 - float(observation["gripper.pos"]) / self.config.gripper_closed
        state = [*pose[:3, 3], *rotation, opening]
        self._ticks.observed()
        return {**{key: observation[key] for key in self._camera_features},
                **{name: float(v) for name, v in zip(STATE_NAMES, state, strict=True)}}  # fmt: skip

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        """Send the next waypoint of the primitive under way, or start ``action``'s; returns the
        delta started now ({} otherwise).

        One waypoint per control tick (a tick begins with ``get_observation``), each a fraction of
        the delta from the primitive's start, and nothing but joint targets between ticks. A
        command that arrives while a primitive is under way, a HOLD, and a repeat of the last
        command (``DeltaTicks``) are not executed. ``NEW_SCENE`` drops the primitive under way and
        passes on to the sim arm.
        """
        if action.get(NEW_SCENE):
            self._waypoints = []
            if isinstance(self.arm, ClipRTTabletop):  # a real table is reset by hand
                self.arm.send_action({NEW_SCENE: 1.0})
            return {}
        if not self._tick_open:
            return {}
        delta = self._ticks.command(action, self)
        started: dict[str, Any] = {}
        if not self._waypoints:
            if delta is None or is_hold(delta[None])[0]:
                return {}
            self._waypoints = self._plan(delta)
            self.pipeline.reset()
            started = dict(zip(ACTION_NAMES, delta.tolist(), strict=True))
        elif delta is not None:
            logging.debug("%s: a primitive is under way; the command that arrived is not executed", self)
        joints = self.pipeline((dict(zip(ACTION_NAMES, self._waypoints.pop(0), strict=True)), self._joints))
        self.arm.send_action(joints)
        self._joints.update({key: float(value) for key, value in joints.items() if key in self._joints})
        self._tick_open = False
        return started

    def _plan(self, delta: np.ndarray) -> list[np.ndarray]:
        """The waypoints of one primitive: at most ``waypoint_m`` and ``waypoint_deg`` apart, the
        gripper command on the last."""
        turn = np.linalg.norm(delta[3:6]) + abs(delta[6])
        steps = (np.linalg.norm(delta[:3]) / self.config.waypoint_m, math.degrees(turn) / self.config.waypoint_deg)
        count = max(1, *(math.ceil(round(s, 6)) for s in steps))  # 5 cm / 1 cm is 5 waypoints, not 6
        waypoints = [delta * k / count for k in range(1, count + 1)]
        for waypoint in waypoints[:-1]:
            waypoint[7] = GRIPPER_KEEP
        return waypoints

    def disconnect(self) -> None:
        self.arm.disconnect()

    def _tool_pose(self, observation: dict[str, Any]) -> np.ndarray:
        joints = np.array([float(observation[f"{name}.pos"]) for name in self.config.motor_names[:-1]])
        return self.kinematics.forward_kinematics(joints)
