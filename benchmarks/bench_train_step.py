"""Where a CPU training step of CLIP-RT goes: the demo's backbone, its batch, its optimiser.

Timings (median of interleaved repeats, random weights, the policy's own ``forward``,
``get_optim_params`` and optimiser preset):

* ``crop``: the training crop of the whole batch (one torchvision crop per image);
* ``image tower``: the vision tower's forward and backward pass;
* ``text tower``: forward and backward for the batch's supervisions and the 58 primitives;
* ``optimiser``: one AdamW step over every trained parameter;
* ``step``: the whole ``forward``, backward and optimiser step, as ``lerobot-train`` runs it;
* ``data`` (with ``--dataset``): one batch from a LeRobotDataset through a DataLoader, as
  ``lerobot-train`` reads it with ``num_workers=0``.

Run: ``.venv/bin/python benchmarks/bench_train_step.py [--batch-sizes 32 64]
[--dataset outputs/demo/datasets/full/lerobot]``
"""

from __future__ import annotations

import argparse
import random
import time
from pathlib import Path

import numpy as np
import torch
from bench_inference import IMAGE_KEY, interleaved_median_ms
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.supervision import SupervisionTable
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, NUM_PRIMITIVES, sample_paraphrase

INSTRUCTIONS = ["point at the red cup", "pick up the blue cup", "knock over the green cup"]


def step_timings(model: str, batch_size: int, repeats: int) -> dict[str, float]:
    config = ClipRTConfig(
        clip_model=model,
        clip_pretrained=None,
        device="cpu",
        freeze_token_embedding=True,  # as configs/demo_tabletop.json
        input_features={IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 96, 96))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
    )
    policy = ClipRTPolicy(config).train()
    optimizer = config.get_optimizer_preset().build(policy.get_optim_params())
    rng = random.Random(0)
    ids = np.arange(batch_size) % NUM_PRIMITIVES
    texts = np.asarray([sample_paraphrase(int(i), rng) for i in ids], dtype=object)
    policy.supervision = SupervisionTable(texts, ids)
    size = policy.backbone.clip.visual.image_size
    size = size[0] if isinstance(size, tuple) else size
    batch = {
        IMAGE_KEY: torch.rand(batch_size, 3, size, size),
        "task": [rng.choice(INSTRUCTIONS) for _ in range(batch_size)],
        "action": torch.as_tensor(LOOKUP_TABLE[ids]),
        "index": torch.arange(batch_size),
    }
    backbone = policy.backbone

    def step() -> None:
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    def image_tower() -> None:
        backbone.encode_image(batch[IMAGE_KEY]).sum().backward()

    def text_tower() -> None:
        backbone.encode_text(list(texts) + list(policy.scored_texts)).sum().backward()

    return interleaved_median_ms(
        {
            "crop": lambda: torch.stack([policy._train_crop(image) for image in batch[IMAGE_KEY]]),
            "image tower": image_tower,
            "text tower": text_tower,
            "optimiser": optimizer.step,
            "step": step,
        },
        repeats,
        grad=True,
    )


def data_ms(root: Path, batch_size: int, batches: int) -> float:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
    loader = iter(torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=True, num_workers=0))
    next(loader)
    start = time.perf_counter()
    for _ in range(batches):
        next(loader)
    return 1000 * (time.perf_counter() - start) / batches


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default="clip-rt-tiny")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[32, 64])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--dataset", type=Path, help="a LeRobotDataset folder to time data loading on")
    args = parser.parse_args()
    print(f"{args.model}, {torch.get_num_threads()} threads, median of {args.repeats} interleaved repeats\n")
    columns = ["batch", "crop (ms)", "image tower (ms)", "text tower (ms)", "optimiser (ms)", "step (ms)", "data (ms)"]
    print("| " + " | ".join([*columns, "samples/s"]) + " |")
    print("|---|---|---|---|---|---|---|---|")
    for batch_size in args.batch_sizes:
        t = step_timings(args.model, batch_size, args.repeats)
        data = data_ms(args.dataset, batch_size, args.repeats) if args.dataset else 0.0
        cells = [t["crop"], t["image tower"], t["text tower"], t["optimiser"], t["step"]]
        print(
            f"| {batch_size} | "
            + " | ".join(f"{c:.1f}" for c in cells)
            + f" | {f'{data:.1f}' if args.dataset else '-'} | {1000 * batch_size / (t['step'] + data):.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
