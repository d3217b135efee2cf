"""Pre- and post-processing for CLIP-RT+: CLIP-RT's pipelines (open_clip image preprocessing)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import make_clip_rt_pre_post_processors
from lerobot_clip_rt.policies.clip_rt_plus.configuration_clip_rt_plus import ClipRTPlusConfig


def make_clip_rt_plus_pre_post_processors(
    config: ClipRTPlusConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_clip_rt_pre_post_processors(config, dataset_stats)
