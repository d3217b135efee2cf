"""CLIP-RT+ vs CLIP-RT inference: actions per second and latency per call, same backbone.

CLIP-RT returns one action per call (image encoded, primitives and instruction cached);
CLIP-RT+ returns a chunk of 8 actions per call (image encoded, instruction cached, one
decoder pass). Random weights, batch 1; ``bf16`` is the policies' ``inference_dtype=bfloat16``
(a bfloat16 image tower), ``fp32`` the default. On a CUDA machine the default is the paper's
ViT-H-14-378 configuration, printed next to the paper's figures (CLIP-RT 16 Hz on an H100 in
float32, CLIP-RT+ 163.8 actions/s on an A100); on a CPU, the embedded tiny model and ViT-B-32,
and a line saying the GPU rows were skipped.

Run: ``.venv/bin/python benchmarks/bench_clip_rt_plus.py [--models ...] [--dtypes fp32 bf16] [--steps 30]``
(``make bench`` runs it with the defaults).
"""

from __future__ import annotations

import argparse

import torch
from bench_inference import IMAGE_KEY, interleaved_median_ms
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_clip_rt import ClipRTConfig, ClipRTPlusConfig
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.policies.clip_rt_plus.modeling_clip_rt_plus import ClipRTPlusPolicy

PAPER_MODEL = "ViT-H-14-378-quickgelu"
PAPER_CLIP_RT_HZ, PAPER_CLIP_RT_PLUS_HZ = 16.0, 163.8
"""The paper's figures for its backbone: CLIP-RT's step on one H100 in float32 (Sec. III, App. F) and
CLIP-RT+'s throughput on one A100 (Table IV)."""


def policies(model: str, device: str, decoder_layers: int | None, dtype: str) -> tuple[ClipRTPolicy, ClipRTPlusPolicy]:
    common = {
        "clip_model": model, "clip_pretrained": None, "device": device,
        "inference_dtype": "bfloat16" if dtype == "bf16" else "float32",
        "input_features": {IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 128, 128))},
    }  # fmt: skip
    clip_rt = ClipRTPolicy(ClipRTConfig(**common, output_features={"action": PolicyFeature(FeatureType.ACTION, (7,))}))
    plus = ClipRTPlusPolicy(
        ClipRTPlusConfig(
            **common,
            output_features={"action": PolicyFeature(FeatureType.ACTION, (7,))},
            decoder_layers=decoder_layers,
        )
    )
    return clip_rt.to(device).eval(), plus.to(device).eval()


def bench(model: str, dtype: str, steps: int, device: str, warmup: int, decoder_layers: int | None) -> dict[str, float]:
    clip_rt, plus = policies(model, device, decoder_layers, dtype)
    size = clip_rt.backbone.clip.visual.image_size
    size = size[0] if isinstance(size, tuple) else size
    batch = {IMAGE_KEY: torch.randn(1, 3, size, size, device=device), "task": ["put the bowl on the plate"]}
    times = interleaved_median_ms(
        {"clip_rt": lambda: clip_rt.select_action(batch), "clip_rt_plus": lambda: plus.predict_action_chunk(batch)},
        steps,
        warmup,
    )
    chunk = plus.config.chunk_size
    decoder = sum(p.numel() for p in plus.decoder.parameters()) / 1e6
    return {
        "clip_rt_ms": times["clip_rt"], "chunk_ms": times["clip_rt_plus"], "clip_rt_hz": 1000 / times["clip_rt"],
        "plus_hz": 1000 * chunk / times["clip_rt_plus"], "decoder_m": decoder,
        "decoder_layers": len(plus.decoder.transformer.resblocks),
    }  # fmt: skip


def main() -> None:
    cuda = torch.cuda.is_available()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=[PAPER_MODEL] if cuda else ["clip-rt-tiny", "ViT-B-32"])
    parser.add_argument("--dtypes", nargs="+", choices=["fp32", "bf16"], default=["fp32", "bf16"])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--decoder-layers", type=int, help="decoder depth (default: the text tower's)")
    args = parser.parse_args()
    device = "cuda" if cuda else "cpu"
    name = torch.cuda.get_device_name() if cuda else f"CPU, {torch.get_num_threads()} threads"
    print(f"device: {name}")
    print(
        f"{'model':24s} {'dtype':5s} {'decoder M':>9s} {'layers':>6s} {'CLIP-RT ms':>10s} {'chunk ms':>9s} "
        f"{'CLIP-RT act/s':>13s} {'CLIP-RT+ act/s':>14s} {'ratio':>6s}  paper (CLIP-RT Hz, CLIP-RT+ act/s)"
    )  # fmt: skip
    for model in args.models:
        for dtype in args.dtypes:
            r = bench(model, dtype, args.steps, device, args.warmup, args.decoder_layers)
            paper = f"  {PAPER_CLIP_RT_HZ:.1f}, {PAPER_CLIP_RT_PLUS_HZ:.1f}" if model == PAPER_MODEL else ""
            print(f"{model:24s} {dtype:5s} {r['decoder_m']:9.1f} {r['decoder_layers']:6d} {r['clip_rt_ms']:10.2f} "
                  f"{r['chunk_ms']:9.2f} {r['clip_rt_hz']:13.1f} {r['plus_hz']:14.1f} "
                  f"{r['plus_hz'] / r['clip_rt_hz']:5.2f}x{paper}")  # fmt: skip
    if not cuda:
        print(f"skipped the GPU rows: no CUDA device ({PAPER_MODEL} against the paper's {PAPER_CLIP_RT_HZ:.0f} Hz "
              f"and {PAPER_CLIP_RT_PLUS_HZ} actions/s runs where torch.cuda.is_available())")  # fmt: skip


if __name__ == "__main__":
    main()
