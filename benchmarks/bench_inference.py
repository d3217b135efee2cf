"""Per-step inference cost of CLIP-RT: cached select_action vs its floor vs the authors' step.

Four timings per backbone size (random weights, batch 1, CPU unless CUDA is there):

* ``select_action``: this project's policy step (image encoded; primitives and instruction cached);
* ``select_action bf16``: the same with ``inference_dtype=bfloat16`` (a bfloat16 image tower);
* ``image encoder``: the bare float32 vision-tower forward alone, the floor of a float32 step;
* ``authors' step``: re-encoding the instruction and all 58 primitives every step, as the
  authors' release does, plus the image.

``--agreement CHECKPOINT DATASET`` also counts the frames of a LeRobotDataset (the first 500) on
which a trained checkpoint chooses the same primitive in bfloat16 as in float32.

Run: ``.venv/bin/python benchmarks/bench_inference.py [--models clip-rt-tiny ViT-B-32] [--steps 50]
[--agreement outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model outputs/demo/datasets/full/lerobot]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch
import torch.nn.functional as F
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

from lerobot_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy

IMAGE_KEY = "observation.images.image"


def interleaved_median_ms(
    fns: dict[str, Callable[[], object]], steps: int, warmup: int = 5, grad: bool = False
) -> dict[str, float]:
    """Median wall time of each function, called in alternation so machine drift hits all alike.

    Inference timings run without autograd; ``grad=True`` keeps it for training steps.
    """
    times: dict[str, list[float]] = {name: [] for name in fns}
    with torch.set_grad_enabled(grad):
        for step in range(warmup + steps):
            for name, fn in fns.items():
                start = time.perf_counter()
                fn()
                if torch.cuda.is_available():
                    torch.cuda.synchronize()
                if step >= warmup:
                    times[name].append(time.perf_counter() - start)
    return {name: 1000 * statistics.median(t) for name, t in times.items()}


def bench(model: str, steps: int, device: str) -> dict[str, float]:
    config = ClipRTConfig(
        clip_model=model,
        clip_pretrained=None,
        device=device,
        input_features={IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 128, 128))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))},
    )
    policy = ClipRTPolicy(config).to(device).eval()
    bf16 = ClipRTPolicy(replace(config, inference_dtype="bfloat16")).to(device).eval()
    bf16.load_state_dict(policy.state_dict())
    size = policy.backbone.clip.visual.image_size
    size = size[0] if isinstance(size, tuple) else size
    batch = {IMAGE_KEY: torch.randn(1, 3, size, size, device=device), "task": ["point at the yellow cup"]}
    backbone = policy.backbone

    def authors_step() -> torch.Tensor:  # tokenizes and runs open_clip's full-context text tower each step
        image = backbone.encode_image(batch[IMAGE_KEY])
        instruction = backbone.clip.encode_text(backbone.tokenizer([backbone.prompt(batch["task"][0])]))
        primitives = F.normalize(backbone.clip.encode_text(backbone.tokenizer(list(policy.vocabulary.texts))), dim=-1)
        scores = torch.sigmoid(backbone.context(image, instruction) @ primitives.T)
        return policy.action_table[scores.argmax(dim=1)]

    result = interleaved_median_ms(
        {
            "select_action": lambda: policy.select_action(batch),
            "select_action_bf16": lambda: bf16.select_action(batch),
            "image_encoder": lambda: backbone.clip.encode_image(batch[IMAGE_KEY]),
        },
        steps,
    )
    result.update(interleaved_median_ms({"authors_step": authors_step}, max(5, steps // 5)))
    return result


def agreement(checkpoint: Path, dataset_root: Path, frames: int) -> tuple[int, int]:
    """Frames (of the first ``frames``) on which the checkpoint's bfloat16 and float32 steps choose
    the same primitive, and how many frames were compared."""
    policies = {}
    for dtype in ("float32", "bfloat16"):
        config = PreTrainedConfig.from_pretrained(checkpoint)
        config.inference_dtype, config.device = dtype, "cpu"
        policies[dtype] = ClipRTPolicy.from_pretrained(checkpoint, config=config).eval()
    preprocessor, _ = make_pre_post_processors(policies["float32"].config, pretrained_path=str(checkpoint))
    dataset = LeRobotDataset("local/agreement", root=dataset_root)
    count = min(frames, len(dataset))
    same = 0
    for i in range(count):
        frame = dataset[i]
        batch = preprocessor({IMAGE_KEY: frame[IMAGE_KEY][None], "task": [frame["task"]]})
        chosen = [policies[d].score_primitives(batch).argmax(dim=1).item() for d in policies]
        same += chosen[0] == chosen[1]
    return same, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["clip-rt-tiny", "ViT-B-32"])
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--agreement", type=Path, nargs=2, metavar=("CHECKPOINT", "DATASET"))
    parser.add_argument("--frames", type=int, default=500)
    args = parser.parse_args()
    device = "cuda" if torch.cuda.is_available() else "cpu"
    print(f"device={device} torch_threads={torch.get_num_threads()} steps={args.steps}")
    print("| backbone | select_action (ms) | select_action bf16 (ms) | image encoder (ms) | authors' step (ms) "
          "| vs floor | bf16 vs floor | speed-up |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for model in args.models:
        r = bench(model, args.steps, device)
        floor = r["image_encoder"]
        print(
            f"| {model} | {r['select_action']:.2f} | {r['select_action_bf16']:.2f} | {floor:.2f} "
            f"| {r['authors_step']:.1f} | {r['select_action'] / floor:.3f}x | {r['select_action_bf16'] / floor:.3f}x "
            f"| {r['authors_step'] / r['select_action']:.1f}x |"
        )
    if args.agreement:
        same, count = agreement(*args.agreement, args.frames)
        print(f"same primitive in bfloat16 as in float32: {same}/{count} frames ({same / count:.1%})")


if __name__ == "__main__":
    main()
