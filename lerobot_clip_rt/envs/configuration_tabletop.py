"""LeRobot env config: ``--env.type=clip_rt_tabletop --env.task=<task>`` (``lerobot_clip_rt.envs.tasks``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_clip_rt.envs.scene import STATE_DIM
from lerobot_clip_rt.envs.tasks import TASKS
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.supervision import IMAGE_KEY

GYM_NAMESPACE = "clip_rt_tabletop"


@EnvConfig.register_subclass("clip_rt_tabletop")
@dataclass
class ClipRTTabletopEnv(EnvConfig):
    """The simulated tabletop of the paper's real-robot experiments (see ``lerobot_clip_rt.envs``)."""

    # Any of the 18 tasks in lerobot_clip_rt.envs.tasks.TASKS (the paper's nine Common and nine Novel).
    task: str | None = "point"
    fps: int = 5
    observation_width: int = 128
    observation_height: int = 128
    visualization_width: int = 256
    visualization_height: int = 256
    # None uses the task's own step budget.
    episode_length: int | None = None
    # Extra objects besides the ones the task needs; None uses the task's default (two).
    distractors: int | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "pixels/image": IMAGE_KEY,
        }
    )

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"unknown tabletop task '{self.task}' (--env.task); choose one of {', '.join(TASKS)}")
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(8,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
            "pixels/image": PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
            ),
        }

    @property
    def package_name(self) -> str:
        return "lerobot_clip_rt.envs"

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "observation_width": self.observation_width,
            "observation_height": self.observation_height,
            "visualization_width": self.visualization_width,
            "visualization_height": self.visualization_height,
            "episode_length": self.episode_length,
            "distractors": self.distractors,
        }
