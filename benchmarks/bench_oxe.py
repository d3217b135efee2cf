"""OXE conversion throughput: this reader vs tensorflow-datasets, and 1 vs 2 conversion workers.

The fixture shards (real TFDS format) are replicated record for record into a larger dataset
per source, so both readers see identical bytes. Frames/s counts every feature of every step
with every image decoded (what ``tfds ... as_dataset`` does), timed after each dataset's first
episode (TensorFlow's one-off graph set-up is left out); the worker figure is the whole
``clip-rt-convert oxe`` run (read, label, resize, write, merge) with 2 jobs on 1 vs 2 workers.

Run: ``make bench-oxe`` (creates ``benchmarks/.tf-venv`` with TensorFlow for the comparison), or
``.venv/bin/python benchmarks/bench_oxe.py [--copies 40] [--tf-python PATH]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

from lerobot_clip_rt.converters.oxe import OxeConvertConfig, convert
from lerobot_clip_rt.converters.rlds import RldsDataset
from lerobot_clip_rt.converters.tfrecord import read_records, write_records

FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "oxe_rlds"


def replicate(source: Path, target: Path, copies: int, shards: int = 4) -> Path:
    """A TFDS folder holding ``copies`` x the source's records, spread over ``shards`` shards."""
    dataset = RldsDataset(source)
    payloads = [payload for shard in dataset.shards for _, payload in read_records(shard)] * copies
    target.mkdir(parents=True)
    info = json.loads((source / "dataset_info.json").read_text())
    bounds = [round(i * len(payloads) / shards) for i in range(shards + 1)]
    for i in range(shards):
        write_records(
            target / f"{dataset.name}-train.tfrecord-{i:05d}-of-{shards:05d}", payloads[bounds[i] : bounds[i + 1]]
        )
    info["splits"][0]["shardLengths"] = [str(bounds[i + 1] - bounds[i]) for i in range(shards)]
    (target / "dataset_info.json").write_text(json.dumps(info))
    (target / "features.json").write_text((source / "features.json").read_text())
    return target


def our_reader(directory: Path) -> tuple[int, int, float]:
    """(steps, steps timed, seconds): timed after the first episode, as for TensorFlow."""
    dataset = RldsDataset(directory)
    images = [k for k, spec in dataset.features.items() if spec.kind == "image"]
    start, steps, total = None, 0, 0
    for shard in dataset.shards:
        for episode in dataset.episodes(shard, list(dataset.features)):
            dataset.decode_images([(key, data) for key in images for data in episode.values[key]])
            total += episode.length
            if start is None:
                start = time.perf_counter()
            else:
                steps += episode.length
    return total, steps, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=40, help="fixture copies read by both readers")
    parser.add_argument("--convert-copies", type=int, default=120, help="fixture copies converted (0: skip)")
    parser.add_argument("--datasets", nargs="+", default=["fractal20220817_data", "viola", "berkeley_autolab_ur5"])
    parser.add_argument("--tf-python", type=Path, default=Path(__file__).parent / ".tf-venv" / "bin" / "python")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folders = [replicate(FIXTURES / n / "0.1.0", Path(tmp) / n / "0.1.0", args.copies) for n in args.datasets]
        tf = None
        if args.tf_python.exists():
            quiet = {"TF_CPP_MIN_LOG_LEVEL": "3", "CUDA_VISIBLE_DEVICES": ""}
            reply = subprocess.run(
                [str(args.tf_python), str(Path(__file__).parent / "tfds_reader.py"), *map(str, folders)],
                capture_output=True, text=True, check=True, env=quiet,
            )  # fmt: skip
            tf = json.loads(reply.stdout.strip().splitlines()[-1])
        print(f"{'dataset':24s} {'steps':>6s} {'ours frames/s':>14s} {'TF frames/s':>12s} {'ratio':>6s}")
        for i, directory in enumerate(folders):
            steps, timed, seconds = our_reader(directory)
            ours = timed / seconds
            theirs = tf[i]["timed_steps"] / tf[i]["seconds"] if tf else float("nan")
            if tf and tf[i]["steps"] != steps:
                raise RuntimeError(f"{directory}: TF read {tf[i]['steps']} steps, this reader {steps}")
            print(f"{args.datasets[i]:24s} {steps:6d} {ours:14.1f} {theirs:12.1f} {ours / theirs:6.2f}x")
        if tf is None:
            print(f"(no TensorFlow at {args.tf_python}: `make bench-oxe` creates it)")
        if not args.convert_copies:
            return
        big = [replicate(FIXTURES / n / "0.1.0", Path(tmp) / "big" / n / "0.1.0", args.convert_copies)
               for n in args.datasets]  # fmt: skip
        rates = {}
        for workers in (1, 2):
            output = Path(tmp) / f"out{workers}"
            start = time.perf_counter()
            counts = convert(OxeConvertConfig(inputs=big, output=output, fps=10, jobs=2, workers=workers))
            rates[workers] = counts["frames"] / (time.perf_counter() - start)
        print(f"convert, 2 jobs: 1 worker {rates[1]:.1f} frames/s, 2 workers {rates[2]:.1f} frames/s, "
              f"speed-up {rates[2] / rates[1]:.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
