"""What CLIP-RT and CLIP-RT+ share as LeRobot policies: the open_clip backbone and the context."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor
from torchvision.transforms import v2

from lerobot_clip_rt.backbone import ClipBackbone
from lerobot_clip_rt.policies.common.configuration_clip_backbone import ClipBackboneConfig
from lerobot_clip_rt.supervision import TASK_KEY


class ClipBackbonePolicy(PreTrainedPolicy):
    """What CLIP-RT and CLIP-RT+ share: the open_clip backbone, its image and instruction
    embeddings, the training crop, loading without the original weights, and the optimiser groups."""

    config_class = ClipBackboneConfig  # a base: only its subclasses are registered policies
    name = "clip_backbone"

    def __init__(
        self, config: ClipBackboneConfig, load_backbone_weights: bool = True, logit_bias_init: float | None = None
    ):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.backbone = ClipBackbone(
            config.clip_model,
            config.clip_pretrained,
            config.instruction_prompt,
            load_weights=load_backbone_weights,
            logit_bias_init=logit_bias_init,
            inference_dtype=getattr(torch, config.inference_dtype),
            fusion=config.fusion,
        )
        if config.freeze_token_embedding:
            self.backbone.clip.token_embedding.requires_grad_(False)
        image_size = self.backbone.clip.visual.image_size
        self._train_crop = v2.RandomResizedCrop(image_size, scale=config.train_crop_scale, antialias=True)

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *, config=None, **kwargs: Any):
        """Load a saved policy; the backbone is built without fetching its original weights."""
        return super().from_pretrained(pretrained_name_or_path, config=config, load_backbone_weights=False, **kwargs)

    def get_optim_params(self) -> list[dict[str, Any]]:
        """No weight decay on norms, biases and the logit scale/bias (as the authors train).

        Both groups ask for PyTorch's fused AdamW kernel: one call per step instead of one per
        parameter (3 ms against 12 ms of a CPU step of the demo's backbone).
        """
        decay, no_decay = [], []
        for name, param in self.named_parameters():
            if not param.requires_grad:
                continue
            exempt = param.ndim < 2 or "logit_" in name or ".ln" in name or "bias" in name
            (no_decay if exempt else decay).append(param)
        return [{"params": decay, "fused": True}, {"params": no_decay, "weight_decay": 0.0, "fused": True}]

    def embed(self, batch: dict[str, Any], for_loss: bool) -> tuple[Tensor, Tensor]:
        """Raw image and instruction embeddings (B, D) each.

        For a loss the instructions are encoded with gradients (and the text cache dropped:
        the weights are about to change), and images are cropped in training mode; otherwise
        each instruction's embedding comes from the backbone's cache.
        """
        images = batch[self.config.camera_key]
        if not for_loss:
            instructions = self.backbone.cached_instructions(_tasks(batch))
            return self.backbone.infer_image(images, instructions), instructions
        self.backbone.invalidate_cache()
        if self.training:
            images = torch.stack([self._train_crop(image) for image in images])
        instructions = self.backbone.encode_instructions(_tasks(batch))
        return self.backbone.encode_image(images, instructions), instructions


def _tasks(batch: dict[str, Any]) -> list[str]:
    if TASK_KEY not in batch:
        raise KeyError(f"the batch has no '{TASK_KEY}': CLIP-RT needs the instruction (set the env's task_description)")
    tasks = batch[TASK_KEY]
    return [tasks] if isinstance(tasks, str) else list(tasks)
