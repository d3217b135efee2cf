"""CLIP-RT policy: configuration, model and processors, following LeRobot's layout.

Importing the package registers ``--policy.type=clip_rt`` (and, through ``policies.common``, the
image processor step), so loading a saved policy or pipeline works after importing any of its modules.
"""

from .configuration_clip_rt import ClipRTConfig
from .modeling_clip_rt import ClipRTPolicy
from .processor_clip_rt import make_clip_rt_pre_post_processors

__all__ = ["ClipRTConfig", "ClipRTPolicy", "make_clip_rt_pre_post_processors"]
