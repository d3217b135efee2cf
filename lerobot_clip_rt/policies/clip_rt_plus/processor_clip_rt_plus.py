"""Pre- and post-processing for CLIP-RT+.

The same image path as CLIP-RT (open_clip's preprocessing). Unlike CLIP-RT, whose actions are
lookup-table entries, CLIP-RT+ regresses continuous actions, so its normaliser and unnormaliser
act on them whenever ``normalization_mapping`` gives ACTION a mode other than IDENTITY (data not
already in [-1, 1], as LIBERO's is).
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from lerobot_clip_rt.policies.clip_rt_plus.configuration_clip_rt_plus import ClipRTPlusConfig
from lerobot_clip_rt.policies.common.processor_clip_backbone import clip_image_step


def make_clip_rt_plus_pre_post_processors(
    config: ClipRTPlusConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Rename -> batch -> device -> CLIP image preprocessing -> normaliser (actions); the predicted
    chunk -> unnormaliser -> cpu."""
    steps = make_default_policy_processor_steps(config, dataset_stats)
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, clip_image_step(config),
                     steps.normalize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )  # fmt: skip
