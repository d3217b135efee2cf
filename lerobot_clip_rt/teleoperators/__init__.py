"""Language teleoperation as a LeRobot teleoperator: ``--teleop.type=clip_rt_language``.

Importing registers the config only; LeRobot's ``make_teleoperator_from_config`` finds the class
``ClipRTLanguage`` in the sibling module ``clip_rt_language`` when it makes one.
"""

from lerobot_clip_rt.teleoperators.config_clip_rt_language import ClipRTLanguageConfig

__all__ = ["ClipRTLanguageConfig"]
