"""The embedded default learns: a short CIL run on scripted point demos beats random primitives,
and CLIP-RT+ on that CLIP-RT's backbone, a short L1 run on the same demos, beats them too."""

from __future__ import annotations

import json
import random
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_clip_rt.configs import CONFIG_DIR
from lerobot_clip_rt.data.operator import ScriptedFrames, scripted_frames
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes, random_primitive
from lerobot_clip_rt.policies.clip_rt import ClipRTConfig, ClipRTPolicy
from lerobot_clip_rt.policies.clip_rt.processor_clip_rt import make_clip_rt_pre_post_processors
from lerobot_clip_rt.policies.clip_rt_plus import ClipRTPlusConfig, ClipRTPlusPolicy
from lerobot_clip_rt.policies.common import ClipImageProcessorStep
from lerobot_clip_rt.supervision import ActionChunkTable, SupervisionTable
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, gripper_states_before

IMAGE_KEY = "observation.images.image"
DEMOS, STEPS, PLUS_STEPS, EPISODES, CHUNK = 60, 450, 300, 20, 8
TRAIN_SEED, EVAL_SEED = 1000, 90_000

pytestmark = pytest.mark.slow  # training runs and rollouts


def fit(policy: ClipRTPolicy | ClipRTPlusPolicy, steps: int, frames: int,
        batch: Callable[[torch.Tensor], dict]) -> None:  # fmt: skip
    """``steps`` of the policy's own optimiser, schedule and loss on batches of 32 random frames."""
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = policy.config.get_scheduler_preset().build(optimizer, steps)
    generator = torch.Generator().manual_seed(0)
    policy.train()
    for _ in range(steps):
        loss, _ = policy.forward(batch(torch.randint(0, frames, (32,), generator=generator)))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        scheduler.step()
    policy.eval()


@dataclass
class Trained:
    env: TabletopEnv
    frames: ScriptedFrames
    images: torch.Tensor  # every frame, CLIP-preprocessed
    preprocess: Callable[[np.ndarray], torch.Tensor]
    clip_rt: ClipRTPolicy
    chance: int  # point episodes random primitives solve


@pytest.fixture(scope="module")
def trained() -> Iterator[Trained]:
    """CLIP-RT after a 450-step CIL run on 60 scripted point demos, and the random baseline."""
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
    fit(policy, STEPS, len(ids), lambda index: {
        IMAGE_KEY: images[index], "task": [frames.instructions[i] for i in index],
        "action": torch.as_tensor(LOOKUP_TABLE[ids[index]]), "index": index,
    })  # fmt: skip
    env.render_observations = False  # random primitives ignore the image
    chance = count_successes(env, random_primitive(random.Random(0)), EPISODES, EVAL_SEED)
    env.render_observations = True
    yield Trained(env, frames, images, preprocess, policy, chance)
    env.close()


def solved(trained: Trained, policy: ClipRTPolicy | ClipRTPlusPolicy) -> int:
    def act(observation: dict, instruction: str) -> np.ndarray:
        batch = {IMAGE_KEY: trained.preprocess(observation["pixels"]["image"][None]), "task": [instruction]}
        return policy.select_action(batch)[0].numpy()

    return count_successes(trained.env, act, EPISODES, EVAL_SEED)


def test_clip_rt_tiny_beats_random_primitives_on_point_after_a_short_cil_run(trained):
    learned = solved(trained, trained.clip_rt)
    assert learned >= trained.chance + EPISODES // 4, f"CLIP-RT solved {learned}/{EPISODES}, random {trained.chance}"


def chunks(frames: ScriptedFrames) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per frame: the next CHUNK recorded actions of its demo, which of them lie past the demo's
    end, and the gripper state before the step (1 open), as lerobot-train gives them to CLIP-RT+."""
    actions = LOOKUP_TABLE[np.asarray(frames.motion_ids)].astype(np.float32)
    demos = np.asarray(frames.demos)
    gripper = np.empty(len(demos), dtype=np.float32)
    for demo in np.unique(demos):
        rows = np.flatnonzero(demos == demo)
        gripper[rows] = gripper_states_before(actions[rows, 7])
    table = ActionChunkTable.from_columns(np.arange(len(demos)), actions, demos, CHUNK)
    chunk, pad = table.lookup(torch.arange(len(demos)))
    return chunk, pad, torch.from_numpy(gripper)


def test_clip_rt_plus_on_clip_rts_backbone_beats_random_primitives_on_point(trained, tmp_path):
    """The demo's recipe (configs/demo_tabletop_plus.json) on a CLIP-RT saved as LeRobot saves it."""
    trained.clip_rt.save_pretrained(tmp_path / "clip_rt")
    recipe = json.loads((CONFIG_DIR / "demo_tabletop_plus.json").read_text())["policy"]
    recipe = {k: v for k, v in recipe.items() if k not in ("type", "push_to_hub")}
    config = ClipRTPlusConfig(
        **{**recipe, "clip_pretrained": str(tmp_path / "clip_rt"), "scheduler_decay_steps": PLUS_STEPS},
        input_features={IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 96, 96)),
                        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(7,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
    )  # fmt: skip
    policy = ClipRTPlusPolicy(config)
    torch.testing.assert_close(policy.backbone.clip.state_dict(), trained.clip_rt.backbone.clip.state_dict())
    actions, pads, gripper = chunks(trained.frames)
    fit(policy, PLUS_STEPS, len(actions), lambda index: {
        IMAGE_KEY: trained.images[index], "task": [trained.frames.instructions[i] for i in index],
        "observation.state": torch.nn.functional.pad(gripper[index, None], (6, 0)),
        "action": actions[index], "action_is_pad": pads[index],
    })  # fmt: skip
    torch.testing.assert_close(policy.backbone.clip.state_dict(), trained.clip_rt.backbone.clip.state_dict())
    learned = solved(trained, policy)
    assert learned >= trained.chance + EPISODES // 4, f"CLIP-RT+ solved {learned}/{EPISODES}, random {trained.chance}"
