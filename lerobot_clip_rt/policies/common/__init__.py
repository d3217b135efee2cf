"""What the policies on the open_clip backbone share: their config base, policy base and image step.

Importing it registers the image processor step (``clip_rt_image_processor``) with LeRobot.
"""

from .configuration_clip_backbone import ClipBackboneConfig
from .modeling_clip_backbone import ClipBackbonePolicy
from .processor_clip_backbone import ClipImageProcessorStep, clip_image_step

__all__ = ["ClipBackboneConfig", "ClipBackbonePolicy", "ClipImageProcessorStep", "clip_image_step"]
