"""CLIP-RT+ (``--policy.type=clip_rt_plus``): CLIP-RT's backbone plus a parallel action-chunk decoder.

Importing the package registers the policy type (its processor steps are CLIP-RT's).
"""

from .configuration_clip_rt_plus import ClipRTPlusConfig
from .modeling_clip_rt_plus import ClipRTPlusPolicy
from .processor_clip_rt_plus import make_clip_rt_plus_pre_post_processors

__all__ = ["ClipRTPlusConfig", "ClipRTPlusPolicy", "make_clip_rt_plus_pre_post_processors"]
