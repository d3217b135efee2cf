"""Per-step inference cost of CLIP-RT: cached select_action vs its floor vs the authors' step.

Three timings per backbone size (random weights, batch 1, CPU unless CUDA is there):

* ``select_action``: this project's policy step (image encoded; primitives and instruction cached);
* ``image encoder``: the bare vision-tower forward alone, the floor any step must pay;
* ``authors' step``: re-encoding the instruction and all 58 primitives every step, as the
  authors' release does, plus the image.

Run: ``.venv/bin/python benchmarks/bench_inference.py [--models clip-rt-tiny ViT-B-32] [--steps 50]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F
from lerobot.configs.types import FeatureType, PolicyFeature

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
            "image_encoder": lambda: backbone.clip.encode_image(batch[IMAGE_KEY]),
        },
        steps,
    )
    result.update(interleaved_median_ms({"authors_step": authors_step}, max(5, steps // 5)))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["clip-rt-tiny", "ViT-B-32"])
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    device = "cuda" if torch.cuda.is_available() else "cpu"
    print(f"device={device} torch_threads={torch.get_num_threads()} steps={args.steps}")
    print("| backbone | select_action (ms) | image encoder (ms) | authors' step (ms) | vs floor | speed-up |")
    print("|---|---|---|---|---|---|")
    for model in args.models:
        r = bench(model, args.steps, device)
        print(
            f"| {model} | {r['select_action']:.2f} | {r['image_encoder']:.2f} | {r['authors_step']:.1f} "
            f"| {r['select_action'] / r['image_encoder']:.3f}x | {r['authors_step'] / r['select_action']:.1f}x |"
        )


if __name__ == "__main__":
    main()
