"""Configuration of CLIP-RT (``--policy.type=clip_rt``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig

from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.policies.common.configuration_clip_backbone import ClipBackboneConfig


@PreTrainedConfig.register_subclass("clip_rt")
@dataclass
class ClipRTConfig(ClipBackboneConfig):
    """CLIP-RT: an open_clip model scoring language motion primitives against image + instruction.

    Training defaults follow the authors' fine-tuning recipe (batch 16, 100 warmup steps).
    """

    # Starting value of the learnable logit bias; None keeps the model's own (none for the
    # paper's CLIP, so its loss is equation (3); -10 for clip-rt-tiny, as SigLIP starts).
    logit_bias_init: float | None = None
    # JSON object {primitive text: action vector}; None uses the paper's 58 primitives.
    # Actions are language, so a new list can be swapped in at inference without retraining.
    primitives_path: str | None = None
    # How primitives are written: "language" (CLIP-RT) or "tokens", one rare BPE token per
    # primitive with the language supervision ignored (the paper's CLIP-RT-Action ablation).
    action_representation: str = "language"
    # Also contrast every frame with all primitives scored at inference (keys 0..P-1), not only
    # with the batch's supervisions. False is equation (3) as printed; see
    # docs/what_makes_cil_learn.md for why the default adds them.
    contrast_primitives: bool = True
    # Contrast each step with this many primitives (the batch's own and a uniform draw of the
    # others) instead of all; None contrasts all. For vocabularies of hundreds of texts (k-means
    # on LIBERO: 1,310), whose text-tower pass would cost most of every step; the loss stays an
    # unbiased estimate of contrasting all (lerobot_clip_rt.loss).
    primitive_sample_size: int | None = None
    # Also score every frame's supervision text against all primitives (text rows, same keys),
    # so the text tower learns which phrasings name which primitive; needs contrast_primitives.
    align_supervision: bool = True
    # Primitives are offsets from observation.state (joint targets), as `clip-rt-convert
    # vocabulary` derives them by default: LeRobot's relative-action steps subtract the state from
    # the recorded actions and add it back to the chosen primitive. Dimensions named in
    # relative_exclude_joints stay absolute.
    use_relative_actions: bool = False
    relative_exclude_joints: list[str] = field(default_factory=lambda: ["gripper"])
    # The dataset's action names (set by LeRobot's make_policy), which relative_exclude_joints match.
    action_feature_names: list[str] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.action_representation not in ("language", "tokens"):
            raise ConfigError(
                f"action_representation must be 'language' or 'tokens', got '{self.action_representation}'"
            )
        if self.primitive_sample_size is not None and (not self.contrast_primitives or self.primitive_sample_size < 1):
            raise ConfigError(
                f"primitive_sample_size={self.primitive_sample_size} needs contrast_primitives=true and a size >= 1"
            )
