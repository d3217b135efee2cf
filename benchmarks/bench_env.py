"""Tabletop sim throughput per task: env steps/s with rendering, scripted collection episodes/min,
and how often the scripted operator solves the task (its failed attempts are discarded).

Run: ``MUJOCO_GL=egl .venv/bin/python benchmarks/bench_env.py [--size 128] [--steps 200] [--episodes 10]
[--tasks stamp hide]``
"""

from __future__ import annotations

import argparse
import random
import tempfile
import time
from pathlib import Path

import numpy as np

from lerobot_clip_rt.data.teleop import TeleopConfig, collect
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.envs.tasks import TASKS
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE


def steps_per_second(task: str, size: int, steps: int) -> float:
    env = TabletopEnv(task, observation_width=size, observation_height=size, episode_length=10**9)
    env.reset(seed=0)
    rng = random.Random(0)
    moves = [LOOKUP_TABLE[i] for i in (5, 2, 13, 10, 21, 18)]  # +-5 cm along x, y, z
    start = time.perf_counter()
    for _ in range(steps):
        env.step(np.asarray(rng.choice(moves)))
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def scripted_collection(task: str, episodes: int) -> tuple[float, int]:
    """(kept episodes per minute, failed attempts) for ``episodes`` kept episodes."""
    with tempfile.TemporaryDirectory() as root:
        start = time.perf_counter()
        report = collect(TeleopConfig(tasks=[task], episodes=episodes, operator="scripted", output=Path(root)))
        return episodes / (time.perf_counter() - start) * 60, report[task]["failed"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=list(TASKS))
    args = parser.parse_args()
    print(f"| task | env steps/s ({args.size}x{args.size} render per step) | scripted episodes/min | "
          f"scripted operator solved |\n|---|---|---|---|")  # fmt: skip
    for task in args.tasks:
        rate, failed = scripted_collection(task, args.episodes)
        solved = f"{args.episodes}/{args.episodes + failed}"
        print(f"| {task} | {steps_per_second(task, args.size, args.steps):.1f} | {rate:.1f} | {solved} |")


if __name__ == "__main__":
    main()
