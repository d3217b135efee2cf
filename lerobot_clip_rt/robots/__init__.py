"""CLIP-RT's robots for LeRobot's robot commands (lerobot-record, -teleoperate, -rollout):

* ``--robot.type=clip_rt_tabletop``: the tabletop sim;
* ``--robot.type=clip_rt_arm``: any LeRobot joint-position arm (an SO-101, or the sim in joint
  mode) driven by CLIP-RT's end-effector deltas through LeRobot's kinematics steps.

Importing registers the configs only; LeRobot's ``make_robot_from_config`` finds each robot class
(``ClipRTTabletop``, ``ClipRTArm``) in the sibling module of its config when it makes one.
"""

from lerobot_clip_rt.robots.config_clip_rt_arm import ClipRTArmConfig, register_joint_arms
from lerobot_clip_rt.robots.config_clip_rt_tabletop import ClipRTTabletopConfig

register_joint_arms()

__all__ = ["ClipRTArmConfig", "ClipRTTabletopConfig"]
