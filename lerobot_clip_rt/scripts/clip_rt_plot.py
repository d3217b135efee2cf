"""``clip-rt-plot``: the paper's figures from results and checkpoints (``lerobot_clip_rt.plots``).

Examples::

    clip-rt-plot success outputs/demo/results.json outputs/demo/plots/success.png
    clip-rt-plot loss outputs/demo/train/clip_rt outputs/demo/plots/loss.png
    clip-rt-plot tsne outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model tsne.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_clip_rt.plots import plot_loss, plot_success, plot_tsne, read_results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="clip-rt-plot", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="kind", required=True)
    success = sub.add_parser("success", help="success rate per task and method")
    success.add_argument("results", type=Path, nargs="+", help="results.json, eval_info.json or rollout_results.json")
    success.add_argument("output", type=Path, help="the PNG to write")
    loss = sub.add_parser("loss", help="training loss against steps")
    loss.add_argument("logs", type=Path, nargs="+", help="saved lerobot-train output, or folders holding train.log")
    loss.add_argument("output", type=Path, help="the PNG to write")
    tsne = sub.add_parser("tsne", help="t-SNE of a checkpoint's primitive embeddings")
    tsne.add_argument("checkpoint", type=Path, help="a clip_rt pretrained_model folder")
    tsne.add_argument("output", type=Path, help="the PNG to write")
    args = parser.parse_args(argv)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    try:
        if args.kind == "success":
            results = {method: row for path in args.results for method, row in read_results(path).items()}
            tasks = list(dict.fromkeys(t for per_task in results.values() for t in per_task))
            plot_success(results, tasks, args.output)
        elif args.kind == "loss":
            plot_loss({(log if log.is_dir() else log.parent).name: log for log in args.logs}, args.output)
        else:
            plot_tsne(args.checkpoint, args.output)
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
