"""Where CLIP-RT+ stops learning in the tabletop sim: one variable at a time, in-process.

Trains CLIP-RT+ on a ``clip-rt-demo`` dataset (frames and 8-step action chunks held in memory,
so a step costs only the model), then prints how much its first predicted action varies across
training frames (zero: the output ignores its input) and its success on unseen scenes, rolled
out through the sim's own loop (``count_successes``) for each ``--eval_n`` actions per chunk.

Variables: ``--init`` starts the backbone from a CLIP-RT checkpoint (features trained with CIL,
as the paper's CLIP-RT+ starts from CLIP-RT; ``--policy.clip_pretrained``); ``--freeze`` trains
the decoder only (``freeze_backbone``); ``--decoder_layers=0`` replaces the transformer by one
linear map from the two embeddings into the paper's MLP-ResNet head; ``--gripper_state``
regresses the gripper's state instead of its command (``regress_gripper_state``); ``--loss=mse``
for L1.

Run: ``.venv/bin/python benchmarks/probe_clip_rt_plus.py outputs/demo/datasets/full/lerobot
[--init outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model --freeze] [--decoder_layers 0]
[--gripper_state]`` (about 1-2 minutes per 1,000 steps on 2 cores, plus the rollouts).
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
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn
from tqdm import tqdm

from lerobot_clip_rt import ClipRTPlusConfig
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.pipeline import EVAL_SEED
from lerobot_clip_rt.policies.clip_rt_plus.modeling_clip_rt_plus import ClipRTPlusPolicy
from lerobot_clip_rt.policies.common.processor_clip_backbone import clip_image_step
from lerobot_clip_rt.supervision import IMAGE_KEY, TASK_KEY, ActionChunkTable


def load_frames(root: Path, chunk_size: int) -> dict:
    """uint8 images, instructions, states, action chunks and their padding masks of every frame."""
    dataset = LeRobotDataset("local/probe", root=root)
    actions, pads = ActionChunkTable.from_dataset_root(root, chunk_size).lookup(torch.arange(len(dataset)))
    images, tasks, states = [], [], []
    for i in tqdm(range(len(dataset)), desc="frames"):
        item = dataset[i]
        images.append((item[IMAGE_KEY] * 255).round().to(torch.uint8))
        tasks.append(item[TASK_KEY])
        states.append(item[OBS_STATE])
    return {"images": torch.stack(images), "tasks": tasks, "states": torch.stack(states),
            "actions": actions, "pads": pads}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="a clip-rt-demo LeRobotDataset folder (datasets/full/lerobot)")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--batch_size", type=int, default=32)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--chunk_size", type=int, default=8)
    parser.add_argument("--decoder_layers", type=int, help="default: the text tower's depth; 0: no transformer")
    parser.add_argument("--gripper_state", action="store_true", help="regress the gripper's state, not its command")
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
        clip_model="clip-rt-tiny", clip_pretrained=str(args.init) if args.init else None, device="cpu",
        freeze_token_embedding=True, freeze_backbone=args.freeze, decoder_layers=args.decoder_layers,
        regress_gripper_state=args.gripper_state, chunk_size=args.chunk_size, n_action_steps=1,
        input_features={IMAGE_KEY: PolicyFeature(FeatureType.VISUAL, (3, size, size)),
                        OBS_STATE: PolicyFeature(FeatureType.STATE, tuple(frames["states"].shape[1:]))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (frames["actions"].shape[-1],))},
    )  # fmt: skip
    policy = ClipRTPlusPolicy(config)
    targets = policy.regression_target({ACTION: frames["actions"], OBS_STATE: frames["states"]})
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
        error = (predicted - targets[rows])[valid]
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
        l1 = F.l1_loss(first, targets[rows, 0]).item()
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
