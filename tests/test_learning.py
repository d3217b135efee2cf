"""The embedded default learns: a short CIL run on scripted point demos beats random primitives."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_clip_rt.data.operator import scripted_frames
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.policies.clip_rt import ClipRTConfig, ClipRTPolicy
from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import make_clip_rt_pre_post_processors
from lerobot_clip_rt.policies.common import ClipImageProcessorStep
from lerobot_clip_rt.supervision import SupervisionTable
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE

IMAGE_KEY = "observation.images.image"
DEMOS, STEPS, EPISODES = 60, 450, 20
TRAIN_SEED, EVAL_SEED = 1000, 90_000


@pytest.mark.slow  # a 450-step training run and 40 rollouts
def test_clip_rt_tiny_beats_random_primitives_on_point_after_a_short_cil_run():
    torch.manual_seed(0)
    env = TabletopEnv("point", observation_width=96, observation_height=96, distractors=0)
    frames = scripted_frames(env, DEMOS, TRAIN_SEED)
    config = ClipRTConfig(
        clip_model="clip-rt-tiny", device="cpu", optimizer_lr=1e-3, scheduler_warmup_steps=50,
        scheduler_decay_steps=STEPS, scheduler_decay_lr=1e-4,
        input_features={IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 96, 96))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
    )  # fmt: skip
    policy = ClipRTPolicy(config)
    pipeline, _ = make_clip_rt_pre_post_processors(config)
    clip_image = next(step for step in pipeline.steps if isinstance(step, ClipImageProcessorStep))

    def preprocess(images: np.ndarray) -> torch.Tensor:
        pixels = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 255
        return clip_image.observation({IMAGE_KEY: pixels})[IMAGE_KEY]

    images, ids = preprocess(np.stack(frames.images)), np.asarray(frames.motion_ids)
    policy.supervision = SupervisionTable(np.asarray(frames.supervisions, dtype=object), ids)
    optimizer = config.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = config.get_scheduler_preset().build(optimizer, STEPS)
    generator = torch.Generator().manual_seed(0)
    policy.train()
    for _ in range(STEPS):
        index = torch.randint(0, len(ids), (32,), generator=generator)
        batch = {
            IMAGE_KEY: images[index], "task": [frames.instructions[i] for i in index],
            "action": torch.as_tensor(LOOKUP_TABLE[ids[index]]), "index": index,
        }  # fmt: skip
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        scheduler.step()
    policy.eval()

    def clip_rt(observation: dict, instruction: str) -> np.ndarray:
        batch = {IMAGE_KEY: preprocess(observation["pixels"]["image"][None]), "task": [instruction]}
        return policy.select_action(batch)[0].numpy()

    rng = random.Random(0)
    learned = count_successes(env, clip_rt, EPISODES, EVAL_SEED)
    env.render_observations = False  # random primitives ignore the image
    chance = count_successes(env, lambda *_: LOOKUP_TABLE[rng.randrange(len(LOOKUP_TABLE))], EPISODES, EVAL_SEED)
    env.close()
    assert learned >= chance + EPISODES // 4, f"CLIP-RT solved {learned}/{EPISODES}, random primitives {chance}"
