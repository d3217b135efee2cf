"""Where CLIP-RT+ stops learning in the tabletop sim: one variable at a time, in-process.

Trains CLIP-RT+ on a ``clip-rt-demo`` dataset (frames and 8-step action chunks held in memory,
so a step costs only the model), then prints how much its first predicted action varies across
training frames (zero: the output ignores its input) and its success on unseen scenes, rolled
out through the sim's own loop (``count_successes``) for each ``--eval_n`` actions per chunk.

Variables: ``--init`` loads the backbone from a CLIP-RT checkpoint (features trained with CIL,
as the paper's CLIP-RT+ starts from CLIP-RT); ``--freeze`` trains the decoder only;
``--decoder=mlp_head`` replaces the transformer by the paper's MLP-ResNet head reading the two
embeddings through one linear map per chunk step (the control); ``--loss=mse`` for L1.

Run: ``.venv/bin/python benchmarks/probe_clip_rt_plus.py outputs/demo/datasets/full/lerobot
[--init outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model --freeze] [--decoder mlp_head]``
(about 1-2 minutes per 1,000 steps on 2 cores, plus the rollouts).
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from safetensors.torch import load_file
from torch import Tensor, nn
from tqdm import tqdm

from lerobot_clip_rt import ClipRTPlusConfig
from lerobot_clip_rt.demo import EVAL_SEED
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.policies.clip_rt_plus.modeling_clip_rt_plus import ClipRTPlusPolicy
from lerobot_clip_rt.policies.common.processor_clip_backbone import clip_image_step
from lerobot_clip_rt.supervision import IMAGE_KEY, TASK_KEY


class LinearHeadDecoder(nn.Module):
    """The control: the paper's MLP-ResNet head on ``Linear([image, instruction])``, one input per step."""

    def __init__(self, head: nn.Module, embed_dim: int, chunk_size: int, head_input: int):
        super().__init__()
        self.chunk_size, self.head_input, self.head = chunk_size, head_input, head
        self.input = nn.Linear(2 * embed_dim, chunk_size * head_input)

    def forward(self, image: Tensor, instruction: Tensor) -> Tensor:
        features = self.input(torch.cat([image, instruction], dim=-1) * image.shape[-1] ** 0.5)
        return self.head(features.reshape(len(image), self.chunk_size, self.head_input))


def load_frames(root: Path, chunk_size: int) -> dict:
    """uint8 images, instructions, action chunks and their padding masks of every frame."""
    meta = LeRobotDataset("local/probe", root=root).meta
    dataset = LeRobotDataset("local/probe", root=root,
                             delta_timestamps={"action": [i / meta.fps for i in range(chunk_size)]})  # fmt: skip
    images, tasks, actions, pads = [], [], [], []
    for i in tqdm(range(len(dataset)), desc="frames"):
        item = dataset[i]
        images.append((item[IMAGE_KEY] * 255).round().to(torch.uint8))
        tasks.append(item[TASK_KEY])
        actions.append(item["action"])
        pads.append(item["action_is_pad"])
    return {"images": torch.stack(images), "tasks": tasks, "actions": torch.stack(actions), "pads": torch.stack(pads)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="a clip-rt-demo LeRobotDataset folder (datasets/full/lerobot)")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--batch_size", type=int, default=32)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--chunk_size", type=int, default=8)
    parser.add_argument("--decoder", choices=["transformer", "mlp_head"], default="transformer")
    parser.add_argument("--loss", choices=["l1", "mse"], default="l1")
    parser.add_argument("--init", type=Path, help="a CLIP-RT pretrained_model folder whose backbone to start from")
    parser.add_argument("--freeze", action="store_true", help="train the decoder only")
    parser.add_argument("--tasks", default="point,pick")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--eval_n", default="1", help="actions executed per predicted chunk, comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)  # no video here: PyAV fallback noise
    torch.manual_seed(args.seed)

    frames = load_frames(args.dataset, args.chunk_size)
    size = frames["images"].shape[-1]
    config = ClipRTPlusConfig(
        clip_model="clip-rt-tiny", clip_pretrained=None, device="cpu", freeze_token_embedding=True,
        chunk_size=args.chunk_size, n_action_steps=1,
        input_features={IMAGE_KEY: PolicyFeature(FeatureType.VISUAL, (3, size, size))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (frames["actions"].shape[-1],))},
    )  # fmt: skip
    policy = ClipRTPlusPolicy(config)
    if args.init:
        weights = load_file(args.init / "model.safetensors")
        policy.backbone.load_state_dict({k.removeprefix("backbone."): v for k, v in weights.items()
                                         if k.startswith("backbone.")})  # fmt: skip
    if args.freeze:
        policy.backbone.requires_grad_(False)
    if args.decoder == "mlp_head":
        head_input = policy.decoder.head[1].in_features
        policy.decoder = LinearHeadDecoder(policy.decoder.head, policy.backbone.embed_dim, args.chunk_size, head_input)
    image_step = clip_image_step(config)

    def preprocess(images: Tensor) -> Tensor:
        return image_step.observation({IMAGE_KEY: images.float() / 255})[IMAGE_KEY]

    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=args.lr, betas=(0.9, 0.98), eps=1e-6,
                                  weight_decay=0.1)  # fmt: skip
    warmup = 50
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: min(1.0, (s + 1) / warmup) * (0.1 + 0.45 * (1 + np.cos(np.pi * s / args.steps)))
    )
    count = len(frames["tasks"])
    start = time.perf_counter()
    policy.train()
    for _ in tqdm(range(args.steps), desc="train"):
        rows = torch.randint(0, count, (args.batch_size,))
        batch = {IMAGE_KEY: preprocess(frames["images"][rows]), TASK_KEY: [frames["tasks"][i] for i in rows]}
        predicted = policy._chunk(batch, for_loss=True)
        valid = ~frames["pads"][rows][..., None].expand_as(predicted)
        error = (predicted - frames["actions"][rows])[valid]
        loss = error.abs().mean() if args.loss == "l1" else error.pow(2).mean()
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(policy.parameters(), config.optimizer_grad_clip_norm)
        optimizer.step()
        schedule.step()
    train_s = time.perf_counter() - start
    policy.eval()

    with torch.no_grad():
        rows = torch.randperm(count)[:64]
        batch = {IMAGE_KEY: preprocess(frames["images"][rows]), TASK_KEY: [frames["tasks"][i] for i in rows]}
        first = policy.predict_action_chunk(batch)[:, 0]
        spread = first.std(dim=0).mean().item()
        l1 = F.l1_loss(first, frames["actions"][rows, 0]).item()
    print(f"{vars(args)}")
    print(f"train {train_s:.0f} s, final loss {loss.item():.4f}; first action on 64 training frames: "
          f"spread (std across frames, mean over dims) {spread:.4f}, L1 to the recorded action {l1:.4f}")  # fmt: skip

    for n in (int(v) for v in args.eval_n.split(",")):
        policy.config.n_action_steps = n
        for task in args.tasks.split(","):
            env = TabletopEnv(task, observation_width=size, observation_height=size, distractors=0)

            def act(observation: dict, instruction: str) -> np.ndarray:
                image = torch.from_numpy(observation["pixels"]["image"]).permute(2, 0, 1)[None]
                return policy.select_action({IMAGE_KEY: preprocess(image), TASK_KEY: [instruction]})[0].numpy()

            solved = 0
            for episode in range(args.episodes):
                policy.reset()
                solved += count_successes(env, act, 1, EVAL_SEED + episode)
            env.close()
            print(f"n_action_steps={n} {task}: {solved}/{args.episodes}")


if __name__ == "__main__":
    main()
