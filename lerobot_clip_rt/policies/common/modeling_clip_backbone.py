"""What CLIP-RT and CLIP-RT+ share as LeRobot policies: the open_clip backbone and the context."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn
from torchvision.ops import roi_align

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
        )
        if config.freeze_token_embedding:
            self.backbone.clip.token_embedding.requires_grad_(False)
        self.train_crop = RandomResizedCrops(self.backbone.clip.visual.image_size, config.train_crop_scale)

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
            return self.backbone.encode_image(images), self.backbone.cached_instructions(_tasks(batch))
        self.backbone.invalidate_cache()
        if self.training:
            images = self.train_crop(images)
        return self.backbone.encode_image(images), self.backbone.encode_instructions(_tasks(batch))


class RandomResizedCrops(nn.Module):
    """torchvision's RandomResizedCrop drawn independently per image, for a whole batch at once.

    Each image gets its own box (area fraction in ``scale``, aspect ratio in ``ratio``, up to ten
    draws before falling back to the whole image, as torchvision samples), and one
    ``roi_align`` call resamples every box bilinearly to ``size``: the same pixels as
    torchvision's per-image bilinear crop away from the borders, in a fifth of the time
    (3 against 16 ms for the demo's batch of 32).
    """

    def __init__(self, size: int | tuple[int, int], scale: tuple[float, float], ratio=(3 / 4, 4 / 3), tries: int = 10):
        super().__init__()
        self.size = (size, size) if isinstance(size, int) else tuple(size)
        self.scale, self.log_ratio, self.tries = scale, (math.log(ratio[0]), math.log(ratio[1])), tries

    def boxes(self, batch: int, height: int, width: int) -> Tensor:
        """(batch, 4) crop boxes (x1, y1, x2, y2) in pixel coordinates."""
        shape = (batch, self.tries)
        area = height * width * torch.empty(shape).uniform_(*self.scale)
        ratio = torch.exp(torch.empty(shape).uniform_(*self.log_ratio))
        w, h = torch.sqrt(area * ratio).round(), torch.sqrt(area / ratio).round()
        fits = (w > 0) & (w <= width) & (h > 0) & (h <= height)
        first = fits.int().argmax(dim=1, keepdim=True)  # the first draw that fits
        w, h = w.gather(1, first).squeeze(1), h.gather(1, first).squeeze(1)
        none_fit = ~fits.any(dim=1)
        w[none_fit], h[none_fit] = width, height
        left = torch.floor(torch.rand(batch) * (width - w + 1))
        top = torch.floor(torch.rand(batch) * (height - h + 1))
        return torch.stack([left, top, left + w, top + h], dim=1)

    def forward(self, images: Tensor) -> Tensor:
        boxes = self.boxes(len(images), images.shape[-2], images.shape[-1]).to(images)
        rois = torch.cat([torch.arange(len(images), dtype=images.dtype, device=images.device)[:, None], boxes], dim=1)
        return roi_align(images, rois, output_size=self.size, spatial_scale=1.0, sampling_ratio=1, aligned=True)


def _tasks(batch: dict[str, Any]) -> list[str]:
    if TASK_KEY not in batch:
        raise KeyError(f"the batch has no '{TASK_KEY}': CLIP-RT needs the instruction (set the env's task_description)")
    tasks = batch[TASK_KEY]
    return [tasks] if isinstance(tasks, str) else list(tasks)
