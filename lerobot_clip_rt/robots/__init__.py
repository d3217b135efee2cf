"""The tabletop sim as a LeRobot robot: ``--robot.type=clip_rt_tabletop`` in lerobot-record,
lerobot-teleoperate and lerobot-rollout.

Importing registers the config only; LeRobot's ``make_robot_from_config`` finds the robot class
``ClipRTTabletop`` in the sibling module ``clip_rt_tabletop`` (which loads MuJoCo) when it makes one.
"""

from lerobot_clip_rt.robots.config_clip_rt_tabletop import ClipRTTabletopConfig

__all__ = ["ClipRTTabletopConfig"]
