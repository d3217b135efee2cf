"""``clip-rt-pretrain``: the sim analogue of CLIP-RT's pretraining on Open X-Embodiment.

The paper pretrains on broad robot data before anything in-domain: CLIP-RT-Zero is that model
used as is, and CLIP-RT fine-tunes it on a few language-teleop demos. Here the broad data is the
scripted operator's language teleop on every tabletop task except the held-out ones, in scenes
with the env's distractors, with paraphrased supervision; it is converted and trained with
``lerobot-train`` exactly as OXE data would be. The result is a LeRobot checkpoint (a
``pretrained_model`` folder) that ``--policy.path`` takes:

* ``clip-rt-demo --pretrained=<checkpoint>`` fine-tunes it in every training run, and its
  ``zero`` method evaluates it without fine-tuning (CLIP-RT-Zero);
* ``clip-rt-demo --pretrained=<checkpoint> --tasks='[knock_over]' --few_shot='[1,5,10]'`` is the
  few-shot experiment on a task the pretraining never saw.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_clip_rt.configs import CONFIG_DIR
from lerobot_clip_rt.converters.teleop import TeleopConvertConfig, convert
from lerobot_clip_rt.envs.tasks import TASK_SETS, TASKS, expand_task_sets
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.pipeline import Stages, teleop_stage, train_stage


@dataclass
class PretrainConfig:
    # Every stage's output: teleop, dataset, train; the checkpoint is
    # train/pretrain/run/checkpoints/last/pretrained_model.
    output: Path = Path("outputs/pretrain_sim")
    # Tabletop tasks or task sets (``novel``) left out of pretraining; the few-shot and set
    # experiments fine-tune on them. ``novel`` is the paper's split: OXE holds the Common tasks.
    held_out: list[str] = field(default_factory=lambda: ["knock_over"])
    # Scripted language-teleop demos per pretraining task.
    demos_per_task: int = 60
    # Extra objects besides those a task needs; None: the env's default (broad data has clutter).
    distractors: int | None = None
    # lerobot-train JSON config (policy, optimiser, steps, batch).
    train_config: Path = CONFIG_DIR / "pretrain_tabletop.json"
    # Training steps; None uses the train config's.
    steps: int | None = None
    # Camera image size (square) recorded.
    image_size: int = 96
    # Seeds collection and training; scenes are drawn from seeds seed * 100,000 on, so the
    # default (1) shares no scene with clip-rt-demo's (seed 0) or with any evaluation.
    seed: int = 1
    # Rerun every stage instead of reusing the finished ones.
    redo: bool = False
    # Processes for scripted teleop (one task each); training uses every core.
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)

    def __post_init__(self) -> None:
        self.held_out = expand_task_sets(self.held_out)
        unknown = [task for task in self.held_out if task not in TASKS]
        if unknown:
            sets = ", ".join(TASK_SETS)
            raise ConfigError(f"unknown held-out tasks {unknown}; the tasks are {', '.join(TASKS)}; the sets {sets}")

    @property
    def tasks(self) -> list[str]:
        return [task for task in TASKS if task not in self.held_out]


def pretrain(config: PretrainConfig) -> Path:
    """Collect, convert and train; returns the checkpoint folder."""
    stages = Stages(config.output, config.redo, command="pretrain")
    start = time.perf_counter()
    teleop = teleop_stage(
        stages,
        config.tasks,
        config.demos_per_task,
        config.seed,
        config.image_size,
        config.distractors,
        "1/3",
        config.workers,
    )
    dataset = stages.run(
        "dataset",
        lambda d: convert(TeleopConvertConfig(inputs=[teleop], output=d / "lerobot", image_size=config.image_size,
                                              repo_id="local/clip_rt_sim_pretrain", overwrite=True)),
        title="2/3 LeRobotDataset",
    )  # fmt: skip
    checkpoint = train_stage(
        stages,
        "pretrain",
        dataset / "lerobot",
        config.train_config,
        config.steps,
        config.seed,
        title="3/3 lerobot-train",
    )
    print(f"[pretrain] {', '.join(config.tasks)} -> {checkpoint} ({time.perf_counter() - start:.0f} s)")
    return checkpoint
