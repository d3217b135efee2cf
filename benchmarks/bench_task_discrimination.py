"""Does each tabletop task rank policies? Per task: how often chance solves it, and how often the
scripted operator does.

- *random primitive*: a uniformly random primitive of the lookup table at every step (the demo's
  baseline), on the evaluation seeds (from 1,000,000);
- *wanderer*: moves the arm without purpose, never touching the gripper or the wrist: a random
  translation primitive (any axis, 1-20 cm), kept for 1-3 steps, then another; same seeds;
- *scripted operator*: ``clip-rt-teleop --operator=scripted --tasks='[<task>]'`` with its default
  seeds (0, 1, ...), counted as kept episodes over attempts until ``--scripted`` are kept.

A task discriminates when chance stays near zero and the operator near one.

Run: ``MUJOCO_GL=egl .venv/bin/python benchmarks/bench_task_discrimination.py [--episodes 20]
[--scripted 20] [--tasks open_trashcan close_laptop]``
"""

from __future__ import annotations

import argparse
import random
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lerobot_clip_rt.data.teleop import TeleopConfig, collect
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes, random_primitive
from lerobot_clip_rt.envs.tasks import TASKS
from lerobot_clip_rt.pipeline import EVAL_SEED
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE

TRANSLATIONS = 24
"""The lookup table's first 24 primitives move the arm along x, y or z."""


def wanderer(rng: random.Random) -> Callable[..., np.ndarray]:
    move, left = LOOKUP_TABLE[0], 0

    def act(*_) -> np.ndarray:
        nonlocal move, left
        if left == 0:
            move, left = LOOKUP_TABLE[rng.randrange(TRANSLATIONS)], rng.randint(1, 3)
        left -= 1
        return move

    return act


def chance(task: str, policy: Callable[[random.Random], Callable[..., np.ndarray]], episodes: int) -> int:
    env = TabletopEnv(task, observation_width=32, observation_height=32, render_observations=False)
    try:
        return count_successes(env, policy(random.Random(0)), episodes, EVAL_SEED)
    finally:
        env.close()


def scripted(task: str, episodes: int) -> tuple[int, int]:
    """(kept, attempted) for ``episodes`` kept episodes on clip-rt-teleop's default seeds."""
    with tempfile.TemporaryDirectory() as root:
        report = collect(TeleopConfig(tasks=[task], episodes=episodes, operator="scripted", image_size=32,
                                      output=Path(root)))  # fmt: skip
    return episodes, episodes + report[task]["failed"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per task for the chance baselines")
    parser.add_argument("--scripted", type=int, default=20, help="scripted episodes to keep per task")
    parser.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=list(TASKS))
    args = parser.parse_args()
    print("| task | random primitive | wanderer | scripted operator |\n|---|---|---|---|")
    for task in args.tasks:
        kept, attempted = scripted(task, args.scripted)
        row = [chance(task, random_primitive, args.episodes), chance(task, wanderer, args.episodes)]
        print(f"| {task} | " + " | ".join(f"{k}/{args.episodes}" for k in row) + f" | {kept}/{attempted} |",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
