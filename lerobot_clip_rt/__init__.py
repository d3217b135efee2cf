"""CLIP-RT for LeRobot: importing the package registers its policies and processor steps."""

from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import ClipImageProcessorStep

__all__ = ["ClipImageProcessorStep", "ClipRTConfig"]
