"""LeRobot plugin entry point.

LeRobot imports every installed distribution whose name starts with ``lerobot_policy_`` as a
module of that exact name. Importing this module registers ``--policy.type=clip_rt`` (and,
through ``lerobot_clip_rt``, everything else this package adds) with LeRobot's registries.
"""

import lerobot_clip_rt  # noqa: F401
