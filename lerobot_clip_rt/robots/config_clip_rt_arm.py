"""Config of ``clip_rt_arm``: any LeRobot joint-position arm, driven by CLIP-RT's end-effector deltas."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import draccus
from lerobot.robots.config import RobotConfig

from lerobot_clip_rt.envs.scene import ARM_JOINTS, TCP_FRAME, WORKSPACE_HIGH, WORKSPACE_LOW
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ClipRTTabletopConfig

SO101_MOTORS = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]


class JointArmConfig(draccus.ChoiceRegistry):
    """The arms ``clip_rt_arm`` drives: LeRobot's robot configs, without ``clip_rt_arm`` itself.

    A config whose field may hold its own type makes draccus recurse without end while it builds
    the command line, so ``--robot.arm.type`` gets its own registry, filled from LeRobot's by
    ``register_joint_arms`` when the plugin loads (after LeRobot's commands import their robots).
    """


def register_joint_arms() -> None:
    for name, config_class in RobotConfig.get_known_choices().items():
        if name != "clip_rt_arm" and name not in JointArmConfig.get_known_choices():
            JointArmConfig.register_subclass(name, config_class)


@dataclass(frozen=True)
class ArmPreset:
    """What ``clip_rt_arm`` must know about an arm besides its driver."""

    target_frame: str
    motor_names: tuple[str, ...]
    workspace_min: tuple[float, float, float]
    workspace_max: tuple[float, float, float]
    orientation_weight: float


SO101 = ArmPreset("gripper_frame_link", tuple(SO101_MOTORS), (0.1, -0.25, 0.02), (0.4, 0.25, 0.32), 0.01)
"""An SO-101 follower with LeRobot's SO-101 URDF: a 30 x 50 x 30 cm box in front of its base, and a
low orientation weight, since a 5-joint arm cannot reach every orientation."""
SIM_ARM = ArmPreset(TCP_FRAME, (*ARM_JOINTS, "gripper"), tuple(WORKSPACE_LOW), tuple(WORKSPACE_HIGH), 1.0)
"""The tabletop sim's 6-joint arm (``--robot.arm.type=clip_rt_tabletop --robot.arm.control=joints``),
with the sim's own workspace; its URDF is written from the MuJoCo model."""


@RobotConfig.register_subclass("clip_rt_arm")
@dataclass(kw_only=True)
class ClipRTArmConfig(RobotConfig):
    """Settings left at None come from the arm's preset: the sim arm's with
    ``--robot.arm.type=clip_rt_tabletop``, an SO-101's with LeRobot's SO-101 URDF otherwise."""

    # The arm itself: any LeRobot robot taking `<motor>.pos` joint targets (degrees), e.g.
    # --robot.arm.type=so101_follower --robot.arm.port=/dev/ttyACM0 --robot.arm.cameras=...
    arm: JointArmConfig
    # The arm's URDF (placo kinematics), in a base frame with x forward, y left and z up; required
    # except for the sim arm, whose URDF is written from its MuJoCo model.
    urdf: Path | None = None
    # The URDF frame CLIP-RT's motions move (the tool centre point).
    target_frame: str | None = None
    # The arm's motors as the URDF's joints and the robot's `<name>.pos` keys name them, gripper last.
    motor_names: list[str] | None = None
    # The box the target frame is kept in (m, base frame): the paper's safety rule is a workspace
    # the arm cannot leave.
    workspace_min: list[float] | None = None
    workspace_max: list[float] | None = None
    # A primitive (up to 20 cm or 90 degrees) runs as waypoints of at most this size, one per
    # control tick (at lerobot-record's or lerobot-rollout's --fps), so the arm never jumps.
    waypoint_m: float = 0.01
    waypoint_deg: float = 5.0
    # Largest target change between two waypoints (m): larger ones are rate-limited.
    max_ee_step_m: float = 0.02
    # The gripper's closed position (open is 0).
    gripper_closed: float = 100.0
    # Weight of orientation against position in the inverse kinematics: low for 5-joint arms such
    # as the SO-101, 1 for 6-joint arms.
    orientation_weight: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        preset = SIM_ARM if self.is_sim_arm else SO101
        if self.urdf is None and not self.is_sim_arm:
            raise ConfigError(
                "--robot.urdf is required: the arm's URDF (only the sim arm, --robot.arm.type=clip_rt_tabletop, "
                "has one built in)"
            )
        self.target_frame = self.target_frame or preset.target_frame
        self.motor_names = list(self.motor_names or preset.motor_names)
        self.workspace_min = list(self.workspace_min or preset.workspace_min)
        self.workspace_max = list(self.workspace_max or preset.workspace_max)
        if self.orientation_weight is None:
            self.orientation_weight = preset.orientation_weight
        if self.motor_names[-1] != "gripper":
            raise ConfigError(f"--robot.motor_names must end with 'gripper', got {self.motor_names}")

    @property
    def is_sim_arm(self) -> bool:
        return isinstance(self.arm, ClipRTTabletopConfig)
