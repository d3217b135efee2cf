"""Configuration of CLIP-RT+ (``--policy.type=clip_rt_plus``), the paper's LIBERO model."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.policies.common.configuration_clip_backbone import ClipBackboneConfig


@PreTrainedConfig.register_subclass("clip_rt_plus")
@dataclass
class ClipRTPlusConfig(ClipBackboneConfig):
    """CLIP-RT's backbone and context plus an action decoder regressing a chunk of actions (L1).

    Actions are used as the dataset stores them (normalisation IDENTITY): LIBERO's are already
    in [-1, 1] (OSC deltas, gripper -1 open / +1 close), which is how the authors trained, and
    an L1 loss on them weighs every dimension alike. Set ``normalization_mapping`` to
    MEAN_STD / MIN_MAX for data in other units.
    """

    chunk_size: int = 8
    # Actions of each predicted chunk executed before the next query (paper: all 8, open loop).
    n_action_steps: int = 8
    # Decoder shape; None copies the backbone's text tower (the paper: 24 x 1024, 16 heads).
    decoder_width: int | None = None
    decoder_layers: int | None = None
    decoder_heads: int | None = None
    # Width of the MLP-ResNet head; None: the backbone's embedding width (the paper: 1024).
    head_hidden_dim: int | None = None

    scheduler_warmup_steps: int = 1000

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ConfigError(f"n_action_steps must be in [1, chunk_size={self.chunk_size}], got {self.n_action_steps}")

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))
