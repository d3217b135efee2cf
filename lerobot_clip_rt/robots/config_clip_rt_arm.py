"""Config of ``clip_rt_arm``: any LeRobot joint-position arm, driven by CLIP-RT's end-effector deltas."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import draccus
from lerobot.robots.config import RobotConfig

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


@RobotConfig.register_subclass("clip_rt_arm")
@dataclass(kw_only=True)
class ClipRTArmConfig(RobotConfig):
    """The defaults suit an SO-101 follower with LeRobot's SO-101 URDF; see the README."""

    # The arm itself: any LeRobot robot taking `<motor>.pos` joint targets (degrees), e.g.
    # --robot.arm.type=so101_follower --robot.arm.port=/dev/ttyACM0 --robot.arm.cameras=...
    arm: JointArmConfig
    # The arm's URDF (placo kinematics), in a base frame with x forward, y left and z up.
    urdf: Path
    # The URDF frame CLIP-RT's motions move (the tool centre point).
    target_frame: str = "gripper_frame_link"
    # The arm's motors as the URDF's joints and the robot's `<name>.pos` keys name them, gripper last.
    motor_names: list[str] = field(default_factory=lambda: list(SO101_MOTORS))
    # The box the target frame is kept in (m, base frame). The paper's safety rule is a workspace
    # the arm cannot leave; this default is a 30 x 50 x 30 cm box in front of an SO-101's base.
    workspace_min: list[float] = field(default_factory=lambda: [0.1, -0.25, 0.02])
    workspace_max: list[float] = field(default_factory=lambda: [0.4, 0.25, 0.32])
    # A primitive (up to 20 cm or 90 degrees) runs as waypoints of at most this size ...
    waypoint_m: float = 0.01
    waypoint_deg: float = 5.0
    # ... sent at this rate, so the arm never jumps by a whole primitive.
    waypoint_fps: float = 30.0
    # Largest target change between two waypoints (m): larger ones are rate-limited.
    max_ee_step_m: float = 0.02
    # The gripper's closed position (open is 0).
    gripper_closed: float = 100.0
    # Weight of orientation against position in the inverse kinematics: low for 5-joint arms such
    # as the SO-101, which cannot reach every orientation; 1 for 6-joint arms.
    orientation_weight: float = 0.01
