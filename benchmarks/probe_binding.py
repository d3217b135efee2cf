"""An upper bound for binding the instruction to one of several objects: a small CNN told which.

CLIP-RT's context has to learn from images and text which object "the red cup" names. This
probe takes the language out of the question: a small CNN, trained from scratch on the frames of
a point dataset, sees each frame with the named object's colour and kind as constant input
planes (``--blind``: without them, so it cannot know which object is meant), classifies the
recorded primitive, and executes its lookup action. It is rolled out on the demo's unseen scenes
with two distractors, once per object in each scene (as ``diagnose_rollouts.py --every_target``).
What a model that is handed the binding solves bounds what a fusion that must learn it can reach
from the same data.

Run: ``.venv/bin/python benchmarks/probe_binding.py outputs/dist_cf/datasets/full/lerobot [--blind]``
(about 4 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from torch import nn

from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.envs.tasks.base import COLORS
from lerobot_clip_rt.pipeline import EVAL_SEED
from lerobot_clip_rt.supervision import IMAGE_KEY, MOTION_ID_KEY, TASK_KEY
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, NO_MOTION

KINDS = ("cup", "dice")
"""The kinds a point scene holds."""
INPUT_SIZE = 64
"""The image size the CNN sees (``clip-rt-tiny``'s)."""


def named_object(instruction: str) -> np.ndarray:
    """One-hot colour and kind of the object that "point at the <colour> <kind>" names."""
    *_, colour, kind = instruction.split()
    planes = np.zeros(len(COLORS) + len(KINDS), dtype=np.float32)
    planes[list(COLORS).index(colour)] = 1
    planes[len(COLORS) + KINDS.index(kind)] = 1
    return planes


class BindingCnn(nn.Module):
    """Four stride-2 convolutions and an MLP over the primitives; the named object enters as planes."""

    def __init__(self, named_planes: int):
        super().__init__()
        layers: list[nn.Module] = []
        channels = 3 + named_planes
        for width in (32, 64, 128, 128):
            layers += [nn.Conv2d(channels, width, 3, stride=2, padding=1), nn.GroupNorm(8, width), nn.ReLU()]
            channels = width
        self.conv = nn.Sequential(*layers)
        cells = (INPUT_SIZE // 16) ** 2
        primitives = len(LOOKUP_TABLE)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(128 * cells, 256), nn.ReLU(), nn.Linear(256, primitives))

    def forward(self, images: torch.Tensor, named: torch.Tensor | None) -> torch.Tensor:
        if named is not None:
            images = torch.cat([images, named[:, :, None, None].expand(-1, -1, *images.shape[2:])], dim=1)
        return self.head(self.conv(images))


def prepare(images: torch.Tensor, train: bool) -> torch.Tensor:
    """(B, 3, H, W) floats in [0, 1] -> the CNN's input: a random 90-100% crop in training, resized."""
    if train:
        size = int(np.random.randint(int(0.9 * images.shape[-1]), images.shape[-1] + 1))
        top, left = np.random.randint(0, images.shape[-1] - size + 1, 2)
        images = images[:, :, top : top + size, left : left + size]
    return F.interpolate(images, size=INPUT_SIZE, mode="bilinear", antialias=True, align_corners=False) - 0.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="a LeRobotDataset folder holding point episodes (others are skipped)")
    parser.add_argument("--blind", action="store_true", help="do not tell the CNN which object is named")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--scenes", type=int, default=40, help="unseen scenes, each rolled out once per object")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)

    dataset = LeRobotDataset("local/probe", root=args.dataset)
    # Frames are chosen from the task and motion columns, so only the chosen ones decode an image.
    point_tasks = [i for task, i in dataset.meta.tasks["task_index"].items() if task.startswith("point at")]
    chosen = np.isin(np.asarray(dataset.hf_dataset["task_index"]), point_tasks)
    chosen &= np.asarray(dataset.hf_dataset[MOTION_ID_KEY]) != NO_MOTION
    frames = [dataset[int(i)] for i in np.flatnonzero(chosen)]
    if not frames:
        raise SystemExit(f"{args.dataset} holds no point frames with a primitive")
    images = torch.stack([f[IMAGE_KEY] for f in frames])
    named = torch.from_numpy(np.stack([named_object(f[TASK_KEY]) for f in frames]))
    labels = torch.tensor([int(f[MOTION_ID_KEY]) for f in frames])
    print(f"{len(frames)} point frames from {args.dataset}")

    model = BindingCnn(0 if args.blind else named.shape[1])

    def logits(rows: torch.Tensor, train: bool) -> torch.Tensor:
        return model(prepare(images[rows], train), None if args.blind else named[rows])

    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4)
    start = time.perf_counter()
    for _ in range(args.steps):
        batch = torch.randint(len(labels), (args.batch,))
        loss = F.cross_entropy(logits(batch, train=True), labels[batch])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        chunks = torch.arange(len(labels)).split(256)
        fit = sum((logits(rows, train=False).argmax(1) == labels[rows]).sum().item() for rows in chunks) / len(labels)
    print(f"trained {args.steps} steps in {time.perf_counter() - start:.0f} s; training accuracy {fit:.2f}")

    env = TabletopEnv("point", observation_width=images.shape[-1], observation_height=images.shape[-1], distractors=2)

    @torch.no_grad()
    def act(observation: dict, instruction: str) -> np.ndarray:
        image = torch.from_numpy(observation["pixels"]["image"].copy()).permute(2, 0, 1)[None].float() / 255
        hint = None if args.blind else torch.from_numpy(named_object(instruction))[None]
        return LOOKUP_TABLE[int(model(prepare(image, False), hint).argmax())]

    env.reset(seed=EVAL_SEED)  # a scene, to count the objects each holds
    solved = [count_successes(env, act, args.scenes, EVAL_SEED, target=k) for k in range(env.target_choices)]
    others = args.scenes * (len(solved) - 1)
    print(f"unseen scenes: the drawn target {solved[0]}/{args.scenes}, another object {sum(solved[1:])}/{others}")


if __name__ == "__main__":
    main()
