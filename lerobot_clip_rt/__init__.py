"""CLIP-RT for LeRobot: importing the package registers its policies, processor steps and env."""

from lerobot_clip_rt.envs import ClipRTTabletopEnv
from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import ClipImageProcessorStep

__all__ = ["ClipImageProcessorStep", "ClipRTConfig", "ClipRTTabletopEnv"]
