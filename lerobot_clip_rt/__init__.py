"""CLIP-RT for LeRobot: importing the package registers its policies, processor steps and env."""

from lerobot_clip_rt.envs import ClipRTTabletopEnv
from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import ClipImageProcessorStep
from lerobot_clip_rt.policies.clip_rt_plus.configuration_clip_rt_plus import ClipRTPlusConfig

__all__ = ["ClipImageProcessorStep", "ClipRTConfig", "ClipRTPlusConfig", "ClipRTTabletopEnv"]
