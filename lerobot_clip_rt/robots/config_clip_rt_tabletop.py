"""Config of the sim robot, and the key names its observations and actions share with the teleoperator."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots.config import RobotConfig

from lerobot_clip_rt.envs.scene import ARM_JOINTS
from lerobot_clip_rt.envs.tasks import TASKS
from lerobot_clip_rt.errors import ConfigError

CONTROLS = ("ee_delta", "joints")
CAMERA = "image"
"""The camera's key: LeRobot records it as ``observation.images.image``, the project's image key."""
STATE_NAMES = ("x.pos", "y.pos", "z.pos", "rx.pos", "ry.pos", "rz.pos", "gripper.pos")
"""Tool position (m), rotation from home as a rotation vector (rad), gripper (1 open, 0 closed):
the env's ``agent_pos``. The ``.pos`` suffix is what lerobot-rollout passes to a policy as state."""
JOINT_NAMES = (*(f"{joint}.pos" for joint in ARM_JOINTS), "gripper.pos")
"""Observation and action keys with ``--robot.control=joints``: arm joints in degrees, then the
gripper from 0 (open) to GRIPPER_CLOSED, as LeRobot's SO-100/101 followers name and scale theirs."""
GRIPPER_CLOSED = 100.0
ACTION_NAMES = ("x.vel", "y.vel", "z.vel", "roll.vel", "pitch.vel", "yaw.vel", "gripper_rotation.vel", "gripper.vel")
"""The 8D end-effector delta of one step, in the lookup table's order and units (m, rad; gripper -1
keep, 0 close, 1 open). A delta per step is a velocity in LeRobot's terms, and lerobot-rollout only
routes action keys ending in ``.pos`` or ``.vel`` to the robot."""
NEW_SCENE = "new_scene"
"""Action key a teleoperator sets (to 1) to end the scene and start a new one: LeRobot's loops tell
a robot nothing about episodes, so this is how a person at lerobot-record resets the sim's table.
It is not an action feature, so it is never recorded."""


@RobotConfig.register_subclass("clip_rt_tabletop")
@dataclass(kw_only=True)
class ClipRTTabletopConfig(RobotConfig):
    """The simulated UR5-like arm on its tabletop; a new scene starts whenever one ends."""

    # Tabletop task whose scenes are drawn (lerobot_clip_rt.envs.tasks).
    task: str = "point"
    # Only scenes with this instruction (e.g. "point at the red cup"): pass the same text as
    # lerobot-record's --dataset.single_task or lerobot-rollout's --task. None: any scene.
    instruction: str | None = None
    # Camera image size (square) in the observation.
    image_size: int = 96
    # Extra objects besides those the task needs; None uses the task's default (two).
    distractors: int | None = None
    # Scene k is drawn from seed + k (with --instruction, from the k-th matching seed on).
    seed: int = 0
    # Steps before a scene counts as failed and the next one starts; None: the task's budget.
    episode_length: int | None = None
    # ee_delta: CLIP-RT's 8D end-effector delta per step. joints: absolute joint targets, as a
    # real arm takes them (for `--robot.type=clip_rt_arm --robot.arm.type=clip_rt_tabletop`); a
    # joint command is a waypoint, not a task step, so only success ends a scene.
    control: str = "ee_delta"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.control not in CONTROLS:
            raise ConfigError(f"--robot.control must be one of {', '.join(CONTROLS)}, not '{self.control}'")
        if self.task not in TASKS:
            raise ConfigError(f"unknown tabletop task '{self.task}' (--robot.task); choose one of {', '.join(TASKS)}")
