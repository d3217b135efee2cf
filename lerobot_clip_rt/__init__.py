"""CLIP-RT for LeRobot.

LeRobot registers this package's policies, processor steps and env by importing the plugin
module ``lerobot_policy_clip_rt``. The names below load on first use, so the tools that need
only part of the package (the converters, the translators) start without importing the
policies, open_clip and MuJoCo.
"""

import os
from importlib import import_module
from pathlib import Path

CACHE_DIR = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "lerobot_clip_rt"
"""What the plugin writes once and reuses: LIBERO's exported init states, the sim arm's URDF."""

_EXPORTS = {
    "ClipImageProcessorStep": "lerobot_clip_rt.policies.common",
    "ClipRTConfig": "lerobot_clip_rt.policies.clip_rt",
    "ClipRTPlusConfig": "lerobot_clip_rt.policies.clip_rt_plus",
    "ClipRTTabletopEnv": "lerobot_clip_rt.envs",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> type:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'lerobot_clip_rt' has no attribute {name!r}")
