"""The stages the commands chain: scripted teleop, ``lerobot-train`` runs, LeRobot CLIs with progress.

``clip-rt-demo``, ``clip-rt-pretrain`` and the benchmarks that train through LeRobot build on
these; each stage runs once and leaves a ``.done`` marker, so an interrupted run resumes.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from lerobot_clip_rt.data.teleop import TeleopConfig, collect

EVAL_SEED = 1_000_000
"""Evaluation episodes use seeds from EVAL_SEED + seed: scripted teleop draws its scenes from
seeds below 100,000 x (seed + 1), so no evaluated scene was ever a training scene."""


class Stages:
    """Runs a stage once: its folder gets a ``.done`` marker when it finishes."""

    def __init__(self, root: Path, redo: bool, command: str = "demo"):
        self.root, self.redo, self.command = root, redo, command

    def run(self, name: str, work: Callable[[Path], object], *, title: str) -> Path:
        folder = self.root / name
        if (folder / ".done").exists() and not self.redo:
            print(f"[{self.command}] {title}: reusing {folder}")
            return folder
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        start = time.perf_counter()
        print(f"[{self.command}] {title} ...")
        work(folder)
        (folder / ".done").write_text(f"{time.perf_counter() - start:.1f}\n")
        print(f"[{self.command}] {title}: done in {time.perf_counter() - start:.0f} s")
        return folder


def cli_path(name: str) -> str:
    return str(Path(sys.executable).parent / name)


def run_cli(command: list[str], log: Path, total: int | None, desc: str, extra_env: dict | None = None) -> None:
    """Run a LeRobot CLI, keep its full output in ``log``, show a progress bar from its step logs."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", **(extra_env or {})}
    with log.open("w") as sink, tqdm(total=total, desc=desc, unit="step") as bar:
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        for line in process.stdout:
            sink.write(line)
            # LeRobot's own tqdm bar ("| 2650/3000 [") is exact; its log lines round ("step:3K")
            done = re.findall(r"\|\s*(\d+)/\d+ \[", line)
            if done and total:
                bar.update(int(done[-1]) - bar.n)
        if process.wait() != 0:
            raise RuntimeError(f"{command[0]} failed; see {log}")


def teleop_stage(
    stages: Stages, tasks: list[str], demos_per_task: int, seed: int, image_size: int, distractors: int | None,
    number: str, workers: int, targets_per_scene: int = 1,
) -> Path:  # fmt: skip
    """The scripted operator's language teleop on ``tasks`` as stage ``teleop``; returns its folder."""
    return stages.run(
        "teleop",
        lambda d: collect(TeleopConfig(tasks=tasks, episodes=demos_per_task, operator="scripted", output=d, seed=seed,
                                       image_size=image_size, distractors=distractors, workers=workers,
                                       targets_per_scene=targets_per_scene)),
        title=f"{number} scripted language teleop, {demos_per_task} demos x {len(tasks)} tasks",
    )  # fmt: skip


def train_stage(
    stages: Stages,
    name: str,
    data: Path,
    train_config: Path,
    steps: int | None,
    seed: int,
    init_from: Path | None = None,
    overrides: dict | None = None,
    title: str = "lerobot-train",
) -> Path:
    """``lerobot-train`` on ``data`` as stage ``train/<name>``; returns its last pretrained_model folder.

    With ``init_from`` the run fine-tunes that checkpoint (``--policy.path``). LeRobot then takes
    the policy settings from the checkpoint, so the train config's policy section is passed on
    the command line (the optimiser and schedule of this run, not of the pretraining run).
    ``steps`` None takes the train config's; other steps stretch its cosine schedule to end with
    the run, as every shipped config's does, so that runs of different lengths compare fairly.
    """
    train_settings = json.loads(train_config.read_text())
    steps = steps or train_settings["steps"]
    settings = {"scheduler_decay_steps": steps} if "scheduler_decay_steps" in train_settings["policy"] else {}
    source: list[str] = []
    if init_from is not None:
        own = ("type", "clip_model", "clip_pretrained")
        settings = {k: v for k, v in train_settings["policy"].items() if k not in own} | settings
        source = [f"--policy.path={init_from}"]
    policy = [*source, *(f"--policy.{k}={_cli_value(v)}" for k, v in settings.items())]

    def work(folder: Path) -> None:
        command = [
            cli_path("lerobot-train"), f"--config_path={train_config}", *policy, f"--dataset.root={data}",
            f"--dataset.repo_id=local/{name}", f"--output_dir={folder / 'run'}", f"--steps={steps}",
            f"--seed={seed}", *(f"--{k}={v}" for k, v in (overrides or {}).items()),
        ]  # fmt: skip
        run_cli(command, folder / "train.log", steps, f"train {name}")

    return (
        stages.run(f"train/{name}", work, title=f"{title} {name}") / "run" / "checkpoints" / "last" / "pretrained_model"
    )


def _cli_value(value: object) -> str:
    return value if isinstance(value, str) else json.dumps(value)
