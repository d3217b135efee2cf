"""CLIP-RT for LeRobot: importing the package registers its policies with LeRobot."""

from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig

__all__ = ["ClipRTConfig"]
