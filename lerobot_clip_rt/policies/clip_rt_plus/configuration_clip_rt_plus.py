"""Configuration of CLIP-RT+ (``--policy.type=clip_rt_plus``), the paper's LIBERO model."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig
from lerobot.utils.constants import OBS_STATE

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
    # ACT's temporal ensembling (LeRobot's ACTTemporalEnsembler, weights exp(-coeff * i), the
    # oldest prediction first; ACT uses 0.01): predict a chunk every step and execute the
    # weighted mean of every prediction made for this step. None: the queue of n_action_steps.
    # Not in the paper; needs n_action_steps=1.
    temporal_ensemble_coeff: float | None = None
    # Decoder shape; None copies the backbone's text tower (the paper: 24 x 1024, 16 heads).
    # decoder_layers=0: no transformer, the head reads the two embeddings through one linear map.
    decoder_width: int | None = None
    decoder_layers: int | None = None
    decoder_heads: int | None = None
    # Width of the MLP-ResNet head; None: the backbone's embedding width (the paper: 1024).
    head_hidden_dim: int | None = None

    # Train the decoder only, on the backbone's features as they come (for a backbone already
    # trained with CIL: --policy.clip_pretrained=<a CLIP-RT pretrained_model folder>). The paper
    # fine-tunes everything.
    freeze_backbone: bool = False
    # Regress the gripper's absolute state (1 open, 0 closed) in place of a gripper command in
    # the action's last entry (the tabletop's -1 keep, 0 close, 1 open), starting from the state
    # before the step in observation.state's last entry. Under L1 a rare close or open event
    # regresses to "keep"; the state is dense, and a predicted state is itself a command (0
    # close, 1 open), so the env takes the prediction as it is. LIBERO's actions hold the
    # state already (-1 open, +1 close): leave this off there.
    regress_gripper_state: bool = False

    scheduler_warmup_steps: int = 1000

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ConfigError(f"n_action_steps must be in [1, chunk_size={self.chunk_size}], got {self.n_action_steps}")
        if self.temporal_ensemble_coeff is not None and self.n_action_steps != 1:
            raise ConfigError(
                "temporal_ensemble_coeff predicts a chunk at every step: set n_action_steps=1, "
                f"got {self.n_action_steps}"
            )

    def validate_features(self) -> None:
        super().validate_features()
        if self.regress_gripper_state and OBS_STATE not in self.input_features:
            raise ValueError(f"regress_gripper_state reads the gripper state from '{OBS_STATE}', which the data lacks")
