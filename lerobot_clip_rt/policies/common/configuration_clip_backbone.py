"""Configuration every policy on the open_clip backbone shares (CLIP-RT and CLIP-RT+)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from lerobot.utils.constants import ACTION

from lerobot_clip_rt.backbone import DEFAULT_INSTRUCTION_PROMPT, FUSIONS, resolve_pretrained
from lerobot_clip_rt.errors import ConfigError

INFERENCE_DTYPES = ("float32", "bfloat16")


@dataclass
class ClipBackboneConfig(PreTrainedConfig):
    """Settings every policy on the open_clip backbone shares (CLIP-RT and CLIP-RT+).

    Optimiser defaults follow the authors' fine-tuning recipe (lr 5e-6, AdamW (0.9, 0.98),
    eps 1e-6, weight decay 0.1 except on norms, biases and the logit scale, cosine decay).
    """

    # Backbone: an open_clip model name and a pretrained tag, an open_clip checkpoint file, or a
    # CLIP-RT / CLIP-RT+ pretrained_model folder whose backbone to start from. The embedded
    # `clip-rt-tiny` has no pretrained weights and is what the demo and the tests use.
    clip_model: str = "ViT-H-14-378-quickgelu"
    clip_pretrained: str | None = "dfn5b"
    instruction_prompt: str = DEFAULT_INSTRUCTION_PROMPT
    # Camera the policy looks at; None takes the first image feature.
    image_key: str | None = None
    # RandomResizedCrop scale range used while training (the authors' augmentation).
    train_crop_scale: tuple[float, float] = (0.9, 1.0)
    # Keep the text tower's token embedding fixed. Trained from scratch, clip-rt-tiny's 49,408 x 64
    # table is two thirds of its parameters and a third of each CPU step, while the vocabulary's
    # texts use a few hundred tokens; the rest of the text tower still trains.
    freeze_token_embedding: bool = False
    # Precision of the image tower outside training (select_action, lerobot-eval, rollouts):
    # "bfloat16" runs a bfloat16 copy of it, about 3x faster on a CPU with AVX512-BF16 or on a
    # GPU, choosing the float32 primitive on >= 99% of frames (benchmarks/README.md). Training
    # always runs in float32.
    inference_dtype: str = "float32"
    # How the context combines image and instruction. "sum" is the paper's c = f(image) + g(instruction):
    # the instruction shifts every image's scores alike, so it cannot pick one object among
    # several. "film" also lets the instruction scale and shift the vision tower's channels
    # (starting from the paper's model), so the image embedding depends on what the
    # instruction names: for scenes with distractors (docs/design.md).
    fusion: str = "sum"

    # The backbone sees CLIP-normalised images (the processor applies open_clip's mean/std),
    # and the actions are used in their own units: nothing else is normalised.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    optimizer_lr: float = 5e-6
    optimizer_betas: tuple[float, float] = (0.9, 0.98)
    optimizer_eps: float = 1e-6
    optimizer_weight_decay: float = 0.1
    optimizer_grad_clip_norm: float = 10.0
    scheduler_warmup_steps: int = 100
    scheduler_decay_steps: int = 10_000
    scheduler_decay_lr: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.clip_pretrained = resolve_pretrained(self.clip_model, self.clip_pretrained)
        if self.inference_dtype not in INFERENCE_DTYPES:
            raise ConfigError(
                f"inference_dtype must be one of {', '.join(INFERENCE_DTYPES)}, got '{self.inference_dtype}'"
            )
        if self.fusion not in FUSIONS:
            raise ConfigError(f"fusion must be one of {', '.join(FUSIONS)}, got '{self.fusion}'")
        low, high = self.train_crop_scale
        if not 0 < low <= high <= 1:
            raise ConfigError(f"train_crop_scale must satisfy 0 < low <= high <= 1, got {self.train_crop_scale}")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        """None for CLIP-RT+ too: it reads its chunks from the dataset itself (``ActionChunkTable``)."""
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    @property
    def camera_key(self) -> str | None:
        """The image feature the policy encodes: ``image_key``, else the first image feature.

        None while neither is known (a fresh config, before ``make_policy`` sets its features):
        processors built from it then encode the first camera each observation holds.
        """
        if self.image_key is not None:
            return self.image_key
        return next(iter(self.image_features), None)

    def validate_features(self) -> None:
        if not self.image_features:
            raise ValueError(f"{self.type} needs an image input feature (observation.images.*)")
        if self.image_key is not None and self.image_key not in self.image_features:
            raise ValueError(f"image_key '{self.image_key}' is not an image feature: {list(self.image_features)}")
        if ACTION not in self.output_features:
            raise ValueError(f"{self.type} needs an '{ACTION}' output feature")
        action_feature = self.output_features[ACTION]
        if action_feature.type is not FeatureType.ACTION or len(action_feature.shape) != 1:
            raise ValueError(f"'action' must be a 1D action feature, got {action_feature}")

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
            peak_lr=self.optimizer_lr,
            decay_lr=self.scheduler_decay_lr,
        )
