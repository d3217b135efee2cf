"""``clip-rt-plot``: the figures a person looks at after a run.

* ``success``: success rate per task and method (like the paper's Fig. 4), from any mix of
  ``clip-rt-demo``'s ``results.json`` (``{method: {task: percent}}``), ``lerobot-eval``'s
  ``eval_info.json`` (the method is its folder's name) and ``clip-rt-rollout``'s
  ``rollout_results.json`` (one bar per correction budget);
* ``loss``: training loss against steps, from ``lerobot-train``'s console output saved to a
  file (``lerobot-train ... 2>&1 | tee train.log``; it writes no loss file of its own);
* ``tsne``: t-SNE of the 58 primitive text embeddings of a checkpoint (like Appendix F).

    clip-rt-plot success outputs/demo/results.json outputs/eval/point/eval_info.json out.png
    clip-rt-plot loss outputs/demo/train/clip_rt/train.log out.png
    clip-rt-plot tsne outputs/demo/train/clip_rt/run/checkpoints/last/pretrained_model out.png
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

_STEP_LOSS = re.compile(r"\bstep:(\d+)\b.*?\bloss:([0-9.]+)")


def read_results(path: Path) -> dict[str, dict[str, float]]:
    """``{method: {task: percent}}`` from a results file of the demo, ``lerobot-eval`` or ``clip-rt-rollout``."""
    try:
        results = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read results from {path}: {err}") from err
    if isinstance(results, dict) and "per_task" in results and "overall" in results:  # lerobot-eval
        per_task = {}
        for row in results["per_task"]:
            name = str(row["task_group"]) if len(results["per_task"]) == 1 else f"{row['task_group']}/{row['task_id']}"
            per_task[name] = 100.0 * float(np.mean(row["metrics"]["successes"]))
        return {path.parent.name: per_task}
    if isinstance(results, dict) and all(isinstance(r, dict) and "success_rate" in r for r in results.values()):
        return {f"max {budget} corrections": {"rollout": 100.0 * r["success_rate"]} for budget, r in results.items()}
    if isinstance(results, dict) and all(
        isinstance(per_task, dict) and all(isinstance(v, int | float) for v in per_task.values())
        for per_task in results.values()
    ):
        return results
    raise ValueError(
        f"{path}: not a results file of clip-rt-demo ({{method: {{task: percent}}}}), lerobot-eval (eval_info.json) "
        "or clip-rt-rollout (rollout_results.json)"
    )


def read_loss(log: Path) -> tuple[np.ndarray, np.ndarray]:
    """(steps, loss) from the periodic lines ``lerobot-train`` prints (saved to a file)."""
    if log.is_dir():
        if not (log / "train.log").is_file():
            raise ValueError(f"{log} is a folder without a train.log: lerobot-train prints its loss to the console "
                             "only; save it with `lerobot-train ... 2>&1 | tee train.log`")  # fmt: skip
        log = log / "train.log"
    if not log.is_file():
        raise ValueError(f"{log}: no such log file")
    pairs = [(int(m[1]), float(m[2])) for m in map(_STEP_LOSS.search, log.read_text().splitlines()) if m]
    if not pairs:
        raise ValueError(f"{log}: no 'step:N ... loss:X' lines (is it a lerobot-train log?)")
    steps, losses = zip(*pairs, strict=True)
    return np.array(steps), np.array(losses)


def plot_success(results: dict[str, dict[str, float]], tasks: list[str], output: Path) -> None:
    methods = list(results)
    width = 0.8 / len(methods)
    positions = np.arange(len(tasks) + 1)
    figure, axis = plt.subplots(figsize=(1.6 * len(positions) + 2, 3.8))
    for i, method in enumerate(methods):
        values = [results[method].get(t, np.nan) for t in tasks]
        values.append(np.nanmean(values))
        axis.bar(positions + (i - (len(methods) - 1) / 2) * width, values, width, label=method)
    axis.set_xticks(positions, [*tasks, "average"])
    axis.set_ylabel("success rate (%)")
    axis.set_ylim(0, 100)
    axis.legend(fontsize=8, ncols=min(4, len(methods)))
    axis.set_title("Success per task and method (clip_rt_tabletop)")
    figure.tight_layout()
    figure.savefig(output, dpi=120)
    plt.close(figure)


def plot_loss(logs: dict[str, Path], output: Path) -> None:
    figure, axis = plt.subplots(figsize=(6, 3.6))
    for name, log in logs.items():
        steps, losses = read_loss(log)
        axis.plot(steps, losses, label=name)
    axis.set_xlabel("training step")
    axis.set_ylabel("CIL loss")
    axis.set_yscale("log")
    axis.legend(fontsize=8)
    axis.set_title("Training loss")
    figure.tight_layout()
    figure.savefig(output, dpi=120)
    plt.close(figure)


def plot_tsne(checkpoint: Path, output: Path, seed: int = 0) -> None:
    import torch
    from sklearn.manifold import TSNE

    from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy

    policy = ClipRTPolicy.from_pretrained(checkpoint)
    with torch.no_grad():
        embeddings = policy.backbone.cached_text(policy.scored_texts, normalized=True).cpu().numpy()
    points = TSNE(n_components=2, perplexity=10, random_state=seed, init="pca").fit_transform(embeddings)
    groups = ["x", "y", "z", "roll", "pitch", "yaw", "gripper rotation"]
    figure, axis = plt.subplots(figsize=(7, 6))
    for g, group in enumerate(groups):
        rows = slice(8 * g, 8 * g + 8)
        axis.scatter(points[rows, 0], points[rows, 1], label=group, s=25)
    axis.scatter(points[56:, 0], points[56:, 1], label="close / open", s=25, marker="x")
    for i, text in enumerate(policy.vocabulary.texts):
        axis.annotate(text, points[i], fontsize=5, alpha=0.7)
    axis.legend(fontsize=7)
    axis.set_title("t-SNE of the primitive embeddings")
    figure.tight_layout()
    figure.savefig(output, dpi=130)
    plt.close(figure)
