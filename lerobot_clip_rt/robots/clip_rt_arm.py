"""``ClipRTArm``: a LeRobot joint-position arm behind CLIP-RT's 8D end-effector delta interface.

With it every LeRobot command that takes ``--robot.type`` drives a real arm with CLIP-RT, stock:
lerobot-record with the language teleoperator, lerobot-rollout with a trained policy (base,
DAgger). Observations are the arm's cameras and the tool pose from forward kinematics; each delta
is executed as waypoints through ``make_clip_rt_arm_pipeline`` before the next tick, as the
paper's robot completes each primitive.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from lerobot.model.kinematics import RobotKinematics
from lerobot.robots import make_robot_from_config
from lerobot.robots.robot import Robot
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.robots.config_clip_rt_arm import ClipRTArmConfig
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES, STATE_NAMES
from lerobot_clip_rt.robots.delta_ticks import DeltaTicks
from lerobot_clip_rt.robots.processor_clip_rt_arm import make_clip_rt_arm_pipeline
from lerobot_clip_rt.vocabulary import GRIPPER_KEEP, is_hold


class ClipRTArm(Robot):
    config_class = ClipRTArmConfig
    name = "clip_rt_arm"

    def __init__(self, config: ClipRTArmConfig):
        super().__init__(config)
        self.config = config
        if config.motor_names[-1] != "gripper":
            raise ValueError(f"--robot.motor_names must end with 'gripper', got {config.motor_names}")
        if not config.urdf.is_file():
            raise FileNotFoundError(f"--robot.urdf={config.urdf}: no such file")
        self.arm = make_robot_from_config(config.arm)
        self.kinematics = RobotKinematics(str(config.urdf), config.target_frame, config.motor_names[:-1])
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

    def get_observation(self) -> dict[str, Any]:
        """The arm's camera frames, and the tool pose: position (m), rotation since connecting
        (rotation vector) and the gripper (1 open, 0 closed), like the sim's state."""
        observation = self.arm.get_observation()
        pose = self._tool_pose(observation)
        rotation = Rotation.from_matrix(pose[:3, :3] @ self._home_rotation.T).as_rotvec()
        opening = 1.0 - float(observation["gripper.pos"]) / self.config.gripper_closed
        state = [*pose[:3, 3], *rotation, opening]
        self._ticks.observed()
        return {**{key: observation[key] for key in self._camera_features},
                **{name: float(v) for name, v in zip(STATE_NAMES, state, strict=True)}}  # fmt: skip

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        """Execute one delta as waypoints, each a fraction of it from the same start; returns it.

        Only one delta per control tick is executed (``DeltaTicks``); a HOLD moves nothing.
        """
        delta = self._ticks.command(action, self)
        if delta is None:
            return {}
        if is_hold(delta[None])[0]:
            return dict(zip(ACTION_NAMES, delta.tolist(), strict=True))
        turn = np.linalg.norm(delta[3:6]) + abs(delta[6])
        count = max(1, math.ceil(np.linalg.norm(delta[:3]) / self.config.waypoint_m),
                    math.ceil(math.degrees(turn) / self.config.waypoint_deg))  # fmt: skip
        self.pipeline.reset()
        for k in range(1, count + 1):
            waypoint = delta * k / count
            waypoint[7] = delta[7] if k == count else GRIPPER_KEEP
            joints = self.pipeline((dict(zip(ACTION_NAMES, waypoint, strict=True)), self.arm.get_observation()))
            self.arm.send_action(joints)
            if k < count:
                time.sleep(1 / self.config.waypoint_fps)
        return dict(zip(ACTION_NAMES, delta.tolist(), strict=True))

    def disconnect(self) -> None:
        self.arm.disconnect()

    def _tool_pose(self, observation: dict[str, Any]) -> np.ndarray:
        joints = np.array([float(observation[f"{name}.pos"]) for name in self.config.motor_names[:-1]])
        return self.kinematics.forward_kinematics(joints)
