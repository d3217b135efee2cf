"""``clip-rt-teleop``: collect language-teleoperation demos in the tabletop sim.

A person (``--operator=human``) sees the camera image (a window when a display exists,
otherwise an image file refreshed every step), types supervision such as "move left a lot",
and the robot executes it; ``done`` ends the episode. ``--operator=scripted`` runs the
simulated non-expert instead, unattended, keeping only episodes that succeed.

    clip-rt-teleop --tasks='[point,pick]' --episodes=10 --operator=scripted --output=outputs/teleop

Rerunning continues where it stopped: complete episodes are kept and counted. Each task's
folder (``raw/task_<i>``, the authors' layout) names its task in ``task.json``.
"""

from __future__ import annotations

import multiprocessing
import os
import random
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from lerobot_clip_rt.data.episodes import (
    EpisodeWriter,
    claim_task_folder,
    count_complete,
    next_free_episode,
)
from lerobot_clip_rt.data.operator import ScriptedOperator
from lerobot_clip_rt.data.session import EpisodeOutcome, Translator, run_episode
from lerobot_clip_rt.data.translate import TRANSLATORS, make_translator
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.envs.tasks import TASK_SETS, TASKS, expand_task_sets
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.llm import LLMConfig


@dataclass
class TeleopConfig:
    # Tabletop tasks to collect (see lerobot_clip_rt.envs.tasks), or a task set: common.
    tasks: list[str] = field(default_factory=lambda: ["point"])
    # Episodes to have per task (the paper collects 10).
    episodes: int = 10
    # Collection root: episodes go to raw/task_<i>/episode_<j>.
    output: Path = Path("outputs/teleop")
    operator: str = "human"  # human | scripted
    translator: str = "offline"  # offline | llm
    llm: LLMConfig = field(default_factory=LLMConfig)
    # Scene seeds of task i start at seed * 100000 + i * 10000.
    seed: int = 0
    # Camera image size (square) that is recorded.
    image_size: int = 128
    # Extra objects besides the ones the task needs; None uses the task's default.
    distractors: int | None = None
    # Point and pick: record each scene this many times, the instruction naming another of its
    # objects each time, so that only the instruction tells the demos apart (the others: once).
    targets_per_scene: int = 1
    # Scripted collection gives up on a task after this many failed episodes in a row.
    max_failures: int = 20
    # Scripted collection: tasks collected at once, one process each (the sim is single-threaded).
    workers: int = 1

    def __post_init__(self) -> None:
        self.tasks = expand_task_sets(self.tasks)
        unknown = [t for t in self.tasks if t not in TASKS]
        if unknown:
            raise ConfigError(
                f"unknown tasks {unknown}; choose from {', '.join(TASKS)} or a set ({', '.join(TASK_SETS)})"
            )
        if self.operator not in ("human", "scripted"):
            raise ConfigError("--operator must be 'human' or 'scripted'")
        if self.translator not in TRANSLATORS:
            raise ConfigError("--translator must be 'offline' or 'llm'")
        if self.workers < 1 or (self.workers > 1 and self.operator != "scripted"):
            raise ConfigError("--workers must be >= 1, and above 1 only with --operator=scripted")
        if self.targets_per_scene < 1:
            raise ConfigError("--targets_per_scene must be >= 1")


class OperatorQuit(Exception):
    """The person ended the session (Ctrl-D or Ctrl-C) in the middle of an episode."""


class HumanConsole:
    """Shows the camera to a person and reads what they say."""

    def __init__(self, view_path: Path):
        self.view_path = view_path
        self._figure = None
        if os.environ.get("DISPLAY"):
            import matplotlib.pyplot as plt

            plt.ion()
            self._figure, self._axis = plt.subplots()

    def say(self, image: np.ndarray) -> str:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            self._axis.clear()
            self._axis.imshow(image)
            self._axis.set_axis_off()
            plt.pause(0.001)
        else:
            Image.fromarray(image).resize((384, 384)).save(self.view_path)
            print(f"(camera view: {self.view_path})")
        try:
            return input("supervision> ")
        except EOFError:  # Ctrl-D: the person is done with this session
            raise OperatorQuit from None

    @staticmethod
    def tell(message: str) -> None:
        print(message)


def collect(config: TeleopConfig) -> dict[str, dict[str, int]]:
    """Collect until every task has ``config.episodes`` complete episodes; returns counts per task.

    Scene seeds depend only on the task and on the episodes already kept, so parallel
    collection (``config.workers``) records the same episodes as a serial one.
    """
    tasks = list(enumerate(config.tasks))
    if config.workers == 1:
        return {task: _collect_task(config, index, task) for index, task in tasks}
    with ProcessPoolExecutor(config.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {task: pool.submit(_collect_task, config, index, task) for index, task in tasks}
        return {task: future.result() for task, future in futures.items()}


def _collect_task(config: TeleopConfig, task_index: int, task: str) -> dict[str, int]:
    translator = make_translator(config.translator, config.llm)
    size = config.image_size
    env = TabletopEnv(task, observation_width=size, observation_height=size, distractors=config.distractors)
    folder = claim_task_folder(config.output, task_index, task)
    done = count_complete(folder)
    stats = {"kept": done, "existed": done, "failed": 0}
    first_seed = config.seed * 100_000 + task_index * 10_000
    targets = 1
    if config.targets_per_scene > 1:  # one reset shows how many objects the task's scenes hold
        env.reset(seed=first_seed)
        targets = min(config.targets_per_scene, env.target_choices)
    attempt = done  # attempts run through (scene, target) pairs: scene first_seed + attempt // targets
    progress = tqdm(total=config.episodes, initial=done, desc=f"teleop {task}", unit="episode", position=task_index)
    failures_in_a_row = 0
    try:
        while stats["kept"] < config.episodes:
            directory = next_free_episode(folder)
            seed, target = first_seed + attempt // targets, attempt % targets
            env.reset(seed=seed, options={"target": target})
            meta = {"task": task, "seed": seed, "target": target, "distractors": config.distractors,
                    "instruction": env.task_description}  # fmt: skip
            writer = EpisodeWriter(directory, meta)
            try:
                outcome = _run(config, env, translator, writer, seed * targets + target)
            except (OperatorQuit, KeyboardInterrupt):
                shutil.rmtree(directory)  # the unfinished episode; finished ones are kept
                raise OperatorQuit from None
            attempt += 1
            if config.operator == "scripted" and not outcome.success:
                shutil.rmtree(directory)
                stats["failed"] += 1
                failures_in_a_row += 1
                if failures_in_a_row >= config.max_failures:
                    raise RuntimeError(f"the scripted operator failed {failures_in_a_row} '{task}' episodes in a row")
                continue
            failures_in_a_row = 0
            writer.finish(success=outcome.success, steps=outcome.steps, refused=outcome.refused)
            stats["kept"] += 1
            progress.update(1)
    finally:
        progress.close()
        env.close()
    return stats


def _run(
    config: TeleopConfig, env: TabletopEnv, translator: Translator, writer: EpisodeWriter, operator_seed: int
) -> EpisodeOutcome:
    if config.operator == "scripted":
        operator = ScriptedOperator(random.Random(operator_seed))
        operator.reset(env)
        return run_episode(env, lambda _: operator.next_supervision(env), translator, writer, operator.feedback,
                           env.episode_length)  # fmt: skip
    console = HumanConsole(config.output / "current_view.png")
    print(f"\ninstruction: {env.task_description}   (type 'done' to end the episode, 'help' for the motions)")
    return run_episode(env, console.say, translator, writer, console.tell, max_utterances=10_000)
