"""Pre- and post-processing for CLIP-RT.

LeRobot's default steps (rename, batch, device, normaliser; unnormaliser, cpu) keep their
registry names so ``lerobot-train`` and ``lerobot-eval`` overrides find them; the camera image
goes through open_clip's preprocessing (``ClipImageProcessorStep``). Actions need no
normalisation: the policy emits lookup-table actions in the dataset's own units.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    AbsoluteActionsProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RelativeActionsProcessorStep,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.common.processor_clip_backbone import clip_image_step


def make_clip_rt_pre_post_processors(
    config: ClipRTConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Rename -> batch -> relative actions -> device -> CLIP image preprocessing -> normaliser;
    unnormaliser -> absolute actions -> cpu. The relative-action pair is LeRobot's (as pi0 and
    pi05 use it) and passes everything through unless ``use_relative_actions``."""
    steps = make_default_policy_processor_steps(config, dataset_stats)
    relative = RelativeActionsProcessorStep(enabled=config.use_relative_actions,
                                            exclude_joints=list(config.relative_exclude_joints),
                                            action_names=config.action_feature_names)  # fmt: skip
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, relative, steps.to_device,
                     clip_image_step(config), steps.normalize],
        output_steps=[steps.unnormalize, AbsoluteActionsProcessorStep(enabled=config.use_relative_actions,
                                                                      relative_step=relative), steps.to_cpu],
    )  # fmt: skip
