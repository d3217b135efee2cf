"""Tabletop sim throughput: env steps/s with rendering, and scripted collection episodes/min.

Run: ``MUJOCO_GL=egl .venv/bin/python benchmarks/bench_env.py [--size 128] [--steps 200] [--episodes 10]``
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
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE


def steps_per_second(size: int, steps: int) -> float:
    env = TabletopEnv("point", observation_width=size, observation_height=size, episode_length=10**9)
    env.reset(seed=0)
    rng = random.Random(0)
    moves = [LOOKUP_TABLE[i] for i in (5, 2, 13, 10, 21, 18)]  # +-5 cm along x, y, z
    start = time.perf_counter()
    for _ in range(steps):
        env.step(np.asarray(rng.choice(moves)))
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def episodes_per_minute(task: str, episodes: int) -> float:
    with tempfile.TemporaryDirectory() as root:
        start = time.perf_counter()
        collect(TeleopConfig(tasks=[task], episodes=episodes, operator="scripted", output=Path(root)))
        return episodes / (time.perf_counter() - start) * 60


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    print(f"env steps/s with a {args.size}x{args.size} render per step: {steps_per_second(args.size, args.steps):.1f}")
    for task in ("point", "pick", "push"):
        print(f"scripted collection, {task}: {episodes_per_minute(task, args.episodes):.1f} episodes/min")


if __name__ == "__main__":
    main()
