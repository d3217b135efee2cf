"""Does CIL learn? CLIP-RT against a cross-entropy classifier on the same vision tower and data.

For each task and number of scripted demos, two models are trained from the same random
initialisation of the embedded backbone (``--model``, default ``clip-rt-tiny``) with the same
optimiser preset, schedule, batch, steps and training crop:

* ``clip_rt``: the policy's own ``forward`` (CIL with paraphrased supervision and the
  instruction prompt), scored at rollout against the 58 primitive texts;
* ``classifier``: the same vision tower with a linear 58-way head, cross-entropy on the
  primitive id: the upper bound of what the frames can teach this tower in this budget.

Demos come from the scripted operator (misjudgements included) in scenes without
distractors; each frame is the camera image before a step and the primitive that step
executed. Both models are rolled out (argmax primitive -> lookup action) on ``--episodes``
scenes whose seeds no demo used; the table reports successes as k/n.

Run: ``.venv/bin/python benchmarks/bench_learning.py [--tasks point pick] [--demos 10 30 100]``
(about 4 minutes per task and demo count on 2 CPU cores at the default 800 steps, 25 minutes in all).
"""

from __future__ import annotations

import argparse
import copy
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.configs.types import FeatureType, PolicyFeature
from torch import nn
from tqdm import tqdm

from lerobot_clip_rt.data.operator import ScriptedFrames, scripted_frames
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.policies.clip_rt import ClipRTConfig, ClipRTPolicy, make_clip_rt_pre_post_processors
from lerobot_clip_rt.policies.common import ClipImageProcessorStep
from lerobot_clip_rt.supervision import SupervisionTable
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, NUM_PRIMITIVES

IMAGE_KEY = "observation.images.image"
TRAIN_SEED, EVAL_SEED = 1000, 90_000


def make_policy(model: str, size: int, steps: int, seed: int) -> ClipRTPolicy:
    torch.manual_seed(seed)
    config = ClipRTConfig(
        clip_model=model, clip_pretrained=None, device="cpu", push_to_hub=False,
        input_features={IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, size, size))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
        optimizer_lr=1e-3, scheduler_warmup_steps=50, scheduler_decay_steps=steps, scheduler_decay_lr=1e-4,
        freeze_token_embedding=True,  # as configs/demo_tabletop.json
    )  # fmt: skip
    return ClipRTPolicy(config)


class Classifier(nn.Module):
    """The policy's vision tower with a linear head over the primitives."""

    def __init__(self, policy: ClipRTPolicy):
        super().__init__()
        self.visual = copy.deepcopy(policy.backbone.clip.visual)
        self.head = nn.Linear(policy.backbone.embed_dim, NUM_PRIMITIVES)
        self.crop = policy._train_crop

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.training:
            images = torch.stack([self.crop(image) for image in images])
        return self.head(self.visual(images.contiguous(memory_format=torch.channels_last)))


def train(method: str, frames: ScriptedFrames, images: torch.Tensor, args: argparse.Namespace) -> nn.Module:
    policy = make_policy(args.model, args.size, args.steps, args.seed)
    ids = np.asarray(frames.motion_ids)
    model: nn.Module = policy if method == "clip_rt" else Classifier(policy)
    if method == "clip_rt":
        policy.supervision = SupervisionTable(np.asarray(frames.supervisions, dtype=object), ids)
        params = policy.get_optim_params()
    else:
        params = list(model.parameters())
    optimizer = policy.config.get_optimizer_preset().build(params)
    scheduler = policy.config.get_scheduler_preset().build(optimizer, args.steps)
    generator = torch.Generator().manual_seed(args.seed)
    model.train()
    for _ in tqdm(range(args.steps), desc=f"train {method}", unit="step", leave=False):
        index = torch.randint(0, len(ids), (args.batch_size,), generator=generator)
        if method == "clip_rt":
            batch = {
                IMAGE_KEY: images[index], "task": [frames.instructions[i] for i in index],
                "action": torch.as_tensor(LOOKUP_TABLE[ids[index]]), "index": index,
            }  # fmt: skip
            loss, _ = policy.forward(batch)
        else:
            loss = F.cross_entropy(model(images[index]), torch.as_tensor(ids[index]))
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), policy.config.optimizer_grad_clip_norm)
        optimizer.step()
        scheduler.step()
    return model.eval()


def success_count(model: nn.Module, preprocess, task: str, args: argparse.Namespace) -> int:
    def act(observation: dict, instruction: str) -> np.ndarray:
        image = preprocess(observation["pixels"]["image"][None])
        with torch.no_grad():
            if isinstance(model, ClipRTPolicy):
                scores = model.score_primitives({IMAGE_KEY: image, "task": [instruction]})
            else:
                scores = model(image)
        return LOOKUP_TABLE[int(scores.argmax())]

    env = TabletopEnv(task, observation_width=args.size, observation_height=args.size, distractors=0)
    successes = count_successes(env, act, args.episodes, EVAL_SEED)
    env.close()
    return successes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=["point", "pick"])
    parser.add_argument("--demos", nargs="+", type=int, default=[10, 30, 100])
    parser.add_argument("--methods", nargs="+", default=["clip_rt", "classifier"])
    parser.add_argument("--model", default="clip-rt-tiny")
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)

    # The policy's own eval preprocessing (resize, CLIP mean/std), applied to uint8 HWC frames.
    pipeline, _ = make_clip_rt_pre_post_processors(make_policy(args.model, args.size, args.steps, args.seed).config)
    clip_image = next(step for step in pipeline.steps if isinstance(step, ClipImageProcessorStep))

    def preprocess(frames: np.ndarray) -> torch.Tensor:
        images = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float() / 255
        return clip_image.observation({IMAGE_KEY: images})[IMAGE_KEY]

    print(f"| task | demos (frames) | {' | '.join(args.methods)} | train s ({', '.join(args.methods)}) |")
    print("|---|---|" + "---|" * (len(args.methods) + 1))
    for task in args.tasks:
        env = TabletopEnv(task, observation_width=args.size, observation_height=args.size, distractors=0)
        collected = scripted_frames(env, max(args.demos), TRAIN_SEED)
        env.close()
        for demos in sorted(args.demos):
            frames = collected.first(demos)
            images = preprocess(np.stack(frames.images))
            cells, times = [], []
            for method in args.methods:
                start = time.perf_counter()
                model = train(method, frames, images, args)
                times.append(f"{time.perf_counter() - start:.0f}")
                cells.append(f"{success_count(model, preprocess, task, args)}/{args.episodes}")
            print(
                f"| {task} | {demos} ({len(frames.motion_ids)}) | {' | '.join(cells)} | {', '.join(times)} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
