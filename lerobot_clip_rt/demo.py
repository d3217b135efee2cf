"""``clip-rt-demo``: the whole CLIP-RT loop on CPU with the embedded tiny backbone.

1. the scripted operator collects language-teleop demos in ``clip_rt_tabletop``;
2. STA augments them;
3. the converter writes LeRobotDatasets (with and without STA);
4. ``lerobot-train --policy.type=clip_rt`` trains from ``configs/demo_tabletop.json``;
5. ``lerobot-eval`` evaluates every task in the sim; a random-primitive baseline runs on the
   same env seeds and step budgets;
6. a results table, and plots: success per task and method, the training loss, and a t-SNE
   of the 58 primitive embeddings (``clip-rt-plot``).

Every stage leaves a ``.done`` marker; a rerun reuses finished stages unless ``--redo=true``.
Ablations run through flags on the same data and budget: ``--methods='[clip_rt,passive,action,zero,clip_rt_plus,film]'``
(CLIP-RT-Passive: no STA data; CLIP-RT-Action: primitives as action tokens; CLIP-RT-Zero: no
in-domain fine-tuning; CLIP-RT+: the demo's trained CLIP-RT plus the action-chunk decoder,
regressing the recorded actions with L1, from ``configs/demo_tabletop_plus.json``; film: CLIP-RT
whose instruction also conditions the vision tower, ``--policy.fusion=film``, for scenes with
distractors),
``--few_shot='[1,5,10]'`` (demos per task) and ``--single_task=true`` (one policy per task).
``--pretrained=<checkpoint>`` (from ``clip-rt-pretrain``) makes every CLIP-RT training run
fine-tune that checkpoint, and Zero evaluate it as is; without it Zero is the tiny backbone's
random initialisation.
"""

from __future__ import annotations

import json
import os
import random
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_clip_rt.configs import CONFIG_DIR
from lerobot_clip_rt.converters.teleop import TeleopConvertConfig, convert
from lerobot_clip_rt.data.augmentation import AugmentConfig, augment_demos
from lerobot_clip_rt.data.episodes import episode_directories, episode_index, episode_path, task_folder
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes, random_primitive
from lerobot_clip_rt.envs.tasks import expand_task_sets
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.pipeline import EVAL_SEED, Stages, cli_path, run_cli, teleop_stage, train_stage

METHODS = ("clip_rt", "passive", "action", "zero", "clip_rt_plus", "film")
EVAL_VIDEO_SIZE = 128
"""Frame size of the videos lerobot-eval records of its first ten episodes: a 128 px frame renders
in about half the time of the env's default 256 px."""


@dataclass
class DemoConfig:
    # Every stage's output: teleop, sta, dataset, train, eval, plots, results.json.
    output: Path = Path("outputs/demo")
    # Tabletop tasks to collect, train on and evaluate, or a task set (common: all the sim's Common tasks).
    tasks: list[str] = field(default_factory=lambda: ["point", "pick", "knock_over"])
    # Extra objects besides those a task needs. CLIP-RT's fusion is additive (docs/design.md),
    # so the demo's default scenes hold only the task's own objects; None: the env's default.
    distractors: int | None = 0
    # Point and pick: each scene's demos name this many of its objects in turn (clip-rt-teleop's
    # --targets_per_scene), so that with distractors only the instruction tells them apart.
    targets_per_scene: int = 1
    # Scripted language-teleop demos per task.
    demos_per_task: int = 60
    # STA trajectories per demo (the paper: 3).
    sta_per_demo: int = 1
    # Methods trained and evaluated on the same data and budget (see the module docstring).
    methods: list[str] = field(default_factory=lambda: ["clip_rt"])
    # Extra CLIP-RT runs with only this many demos per task (and their STA), e.g. [1, 5].
    few_shot: list[int] = field(default_factory=list)
    # Also train one CLIP-RT policy per task and evaluate it on its own task. Each gets an equal
    # share of the steps, so that together they cost what one multi-task policy does.
    single_task: bool = False
    # lerobot-train JSON config (policy, optimiser, steps, batch).
    train_config: Path = CONFIG_DIR / "demo_tabletop.json"
    # The same for the clip_rt_plus method (the same steps and batch as train_config's by default).
    plus_train_config: Path = CONFIG_DIR / "demo_tabletop_plus.json"
    # Training steps; None uses the train config's.
    steps: int | None = None
    # lerobot-eval episodes per task and method, on unseen scene seeds.
    eval_episodes: int = 20
    # Camera image size (square) recorded and evaluated.
    image_size: int = 96
    # A policy checkpoint (a pretrained_model folder, e.g. from clip-rt-pretrain) that every
    # training run fine-tunes and that the zero method evaluates; None trains from scratch.
    pretrained: Path | None = None
    # Seeds collection, STA, training and evaluation.
    seed: int = 0
    # Rerun every stage instead of reusing the finished ones.
    redo: bool = False
    # Processes for the single-threaded stages (scripted teleop, STA, evaluation); training uses every core.
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)

    def __post_init__(self) -> None:
        self.tasks = expand_task_sets(self.tasks)
        if self.workers < 1:
            raise ConfigError("--workers must be >= 1")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ConfigError(f"unknown methods {unknown}; choose from {', '.join(METHODS)}")


def _subset(source: Path, target: Path, demos_per_task: int) -> None:
    """Link the first ``demos_per_task`` episodes of every task of a collection into ``target``."""
    for episode in episode_directories(source):
        if episode_index(episode) < demos_per_task:
            destination = episode_path(target, episode.parent.name, episode_index(episode))
            destination.parent.mkdir(parents=True, exist_ok=True)
            destination.symlink_to(episode.resolve())


def run_demo(config: DemoConfig) -> dict:
    stages = Stages(config.output, config.redo)
    size = config.image_size
    teleop = teleop_stage(stages, config.tasks, config.demos_per_task, config.seed, size, config.distractors, "1/6",
                          config.workers, config.targets_per_scene)  # fmt: skip
    sta = stages.run(
        "sta",
        lambda d: augment_demos(AugmentConfig(input=teleop, output=d, per_demo=config.sta_per_demo, seed=config.seed,
                                              image_size=size, workers=config.workers)),
        title=f"2/6 stochastic trajectory augmentation, {config.sta_per_demo} per demo",
    )  # fmt: skip

    def dataset(name: str, inputs: list[Path], tasks: list[str] | None = None) -> Path:
        def work(folder: Path) -> None:
            selected = inputs
            if tasks is not None:  # keep only the episodes of these tasks
                selected = []
                for root in inputs:
                    view = folder / "inputs" / root.name
                    for index in (config.tasks.index(t) for t in tasks):
                        src = task_folder(root, index)
                        if src.exists():
                            task_folder(view, index).parent.mkdir(parents=True, exist_ok=True)
                            task_folder(view, index).symlink_to(src.resolve())
                    selected.append(view)
            convert(TeleopConvertConfig(inputs=selected, output=folder / "lerobot", repo_id=f"local/{name}",
                                        image_size=size, overwrite=True))  # fmt: skip

        return stages.run(f"datasets/{name}", work, title=f"3/6 LeRobotDataset '{name}'") / "lerobot"

    full = dataset("full", [teleop, sta])
    runs: dict[str, tuple[Path | None, dict]] = {}
    for method in config.methods:
        if method == "zero":
            runs[method] = (None, {})
        elif method == "passive":
            runs[method] = (dataset("passive", [teleop]), {})
        else:
            overrides = {"action": {"policy.action_representation": "tokens"}, "film": {"policy.fusion": "film"}}
            runs[method] = (full, overrides.get(method, {}))
    for shots in config.few_shot:

        def subset_work(folder: Path, shots: int = shots) -> None:
            _subset(teleop, folder / "teleop", shots)
            _subset(sta, folder / "sta", shots * config.sta_per_demo)

        view = stages.run(f"fewshot_{shots}", subset_work, title=f"few-shot view, {shots} demos per task")
        runs[f"clip_rt_{shots}shot"] = (dataset(f"fewshot_{shots}", [view / "teleop", view / "sta"]), {})

    def train(name: str, data: Path, overrides: dict | None = None, steps: int | None = config.steps) -> Path:
        if name == "clip_rt_plus":  # as in the paper, CLIP-RT+ is a trained CLIP-RT plus the decoder
            clip_rt = train("clip_rt", full)
            return train_stage(stages, name, data, config.plus_train_config, steps, config.seed,
                               overrides={"policy.clip_pretrained": clip_rt}, title="4/6 lerobot-train")  # fmt: skip
        return train_stage(stages, name, data, config.train_config, steps, config.seed, config.pretrained,
                           overrides, title="4/6 lerobot-train")  # fmt: skip

    checkpoints: dict[str, Path | None] = {}
    for name, (data, overrides) in runs.items():
        checkpoints[name] = config.pretrained if data is None else train(name, data, overrides)
    if config.single_task:
        steps = config.steps or json.loads(config.train_config.read_text())["steps"]
        share = max(1, steps // len(config.tasks))  # equal compute: the policies share one policy's steps
        for task in config.tasks:
            data = dataset(f"single_{task}", [teleop, sta], [task])
            checkpoints[f"single_{task}"] = train(f"single_{task}", data, steps=share)

    # Every evaluation is a single-threaded rollout: run config.workers of them at once. The
    # random baseline runs in this process's threads, so it goes last: two of its jobs at once
    # would share one interpreter, while each lerobot-eval is a process of its own.
    jobs: dict[tuple[str, str], Callable[[], float]] = {}
    for name, checkpoint in checkpoints.items():
        method, tasks = (("clip_rt_single", [name.removeprefix("single_")]) if name.startswith("single_")
                         else (name, config.tasks))  # fmt: skip
        for task in tasks:
            jobs[method, task] = lambda n=name, c=checkpoint, t=task: _evaluate(stages, n, c, t, config)
    for task in config.tasks:
        jobs["random", task] = lambda task=task: _random_baseline(stages, task, config)
    with ThreadPoolExecutor(config.workers) as pool:
        futures = {key: pool.submit(job) for key, job in jobs.items()}
        results: dict[str, dict[str, float]] = {"random": {}}  # the table's first row
        for (method, task), future in futures.items():
            results.setdefault(method, {})[task] = future.result()

    report = config.output / "results.json"
    report.write_text(json.dumps(results, indent=1))
    _print_table(results, config.tasks)
    _plots(config, results, checkpoints)
    return results


def _evaluate(stages: Stages, name: str, checkpoint: Path | None, task: str, config: DemoConfig) -> float:
    def work(folder: Path) -> None:
        policy = [f"--policy.path={checkpoint}"] if checkpoint else [
            "--policy.type=clip_rt", "--policy.clip_model=clip-rt-tiny", "--policy.push_to_hub=false",
        ]  # fmt: skip
        command = [
            cli_path("lerobot-eval"), *policy, "--policy.device=cpu", "--env.type=clip_rt_tabletop",
            f"--env.task={task}",
            f"--env.observation_width={config.image_size}", f"--env.observation_height={config.image_size}",
            f"--env.visualization_width={EVAL_VIDEO_SIZE}", f"--env.visualization_height={EVAL_VIDEO_SIZE}",
            *([f"--env.distractors={config.distractors}"] if config.distractors is not None else []),
            f"--eval.n_episodes={config.eval_episodes}", "--eval.batch_size=1", f"--seed={EVAL_SEED + config.seed}",
            f"--output_dir={folder / 'run'}",
        ]  # fmt: skip
        # One thread per rollout when several run at once (2 cores oversubscribed slow each other tenfold).
        threads = {"OMP_NUM_THREADS": "1"} if config.workers > 1 else {}
        run_cli(command, folder / "eval.log", None, f"eval {name} on {task}", threads)
        info = json.loads((folder / "run" / "eval_info.json").read_text())
        (folder / "success.txt").write_text(f"{info['overall']['pc_success']}\n")

    folder = stages.run(f"eval/{name}/{task}", work, title=f"5/6 lerobot-eval {name} on {task}")
    return float((folder / "success.txt").read_text())


def _random_baseline(stages: Stages, task: str, config: DemoConfig) -> float:
    """Uniformly random primitives on the seeds and budgets lerobot-eval uses."""

    def work(folder: Path) -> None:
        size = config.image_size
        env = TabletopEnv(task, observation_width=size, observation_height=size, distractors=config.distractors,
                          render_observations=False)  # fmt: skip
        successes = count_successes(
            env, random_primitive(random.Random(config.seed)), config.eval_episodes, EVAL_SEED + config.seed
        )
        env.close()
        (folder / "success.txt").write_text(f"{100.0 * successes / config.eval_episodes}\n")

    folder = stages.run(f"eval/random/{task}", work, title=f"5/6 random on {task}")
    return float((folder / "success.txt").read_text())


def _print_table(results: dict[str, dict[str, float]], tasks: list[str]) -> None:
    print("\n| method | " + " | ".join(tasks) + " | average |")
    print("|---" * (len(tasks) + 2) + "|")
    for method, per_task in results.items():
        values = [per_task.get(t) for t in tasks]
        shown = [f"{v:.0f}%" if v is not None else "-" for v in values]
        known = [v for v in values if v is not None]
        print(f"| {method} | " + " | ".join(shown) + f" | {np.mean(known):.0f}% |")


def _plots(config: DemoConfig, results: dict, checkpoints: dict[str, Path | None]) -> None:
    from lerobot_clip_rt.plots import plot_loss, plot_success, plot_tsne

    plots = config.output / "plots"
    plots.mkdir(exist_ok=True)
    plot_success(results, config.tasks, plots / "success_per_task.png")
    logs = {n: log for n in checkpoints if (log := config.output / "train" / n / "train.log").is_file()}
    if logs:
        plot_loss(logs, plots / "training_loss.png")
    if checkpoints.get("clip_rt"):
        plot_tsne(checkpoints["clip_rt"], plots / "primitive_tsne.png")
    print(f"[demo] 6/6 plots in {plots}")
