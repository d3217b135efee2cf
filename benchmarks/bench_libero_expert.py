"""How often the scripted LIBERO expert succeeds, per task, over the suite's init states.

The same expert and episodes as ``clip-rt-libero-demos`` (same seeds, same step budget), in a
LIBERO env without cameras: rendering is what makes a LIBERO step slow on a CPU (about 140 ms
with two 128 px cameras against 14 ms without), and success does not depend on it. For each
failed episode it prints where it stopped: the expert's phase (0 above the object, 1 down to
grasp, 2 close, 3 lift, 4 above the container, 5 release, 6 retreat, 7 done) and the object's
position.

Run: ``.venv/bin/python benchmarks/bench_libero_expert.py --suite libero_object --episodes 20``
(about 30 s per task on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from lerobot_clip_rt.data.libero_expert import SUITES, demonstrate, make_task_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", choices=SUITES, default="libero_object")
    parser.add_argument("--task_ids", type=int, nargs="*", help="default: every task of the suite")
    parser.add_argument("--episodes", type=int, default=20, help="init states per task, from the first")
    parser.add_argument("--max_steps", type=int, default=280)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from libero.libero import benchmark

    rows = []
    for task_id in args.task_ids or range(benchmark.get_benchmark_dict()[args.suite]().n_tasks):
        task_env = make_task_env(args.suite, task_id, image_size=None, seed=args.seed)
        task, env, init_states = task_env.task, task_env.env, task_env.init_states
        start, solved, failures = time.perf_counter(), 0, []
        target = env.obj_of_interest[0]
        for episode in range(args.episodes):
            rng = np.random.default_rng([args.seed, task_id, episode])
            outcome = demonstrate(env, init_states[episode], rng, args.max_steps)
            solved += outcome.solved
            if not outcome.solved:
                position = np.round(env.env.sim.data.get_body_xpos(env.env.objects_dict[target].root_body), 3)
                failures.append(f"init state {episode}: phase {outcome.phase} after {outcome.steps} steps, "
                                f"object at {position.tolist()}")  # fmt: skip
        env.close()
        rows.append((task_id, task.language, solved, time.perf_counter() - start))
        print(f"task {task_id} ({task.language}): {solved}/{args.episodes}", flush=True)
        for failure in failures:
            print(f"    {failure}")
    print(f"\n| task | {args.suite} task | solved | time |\n|---|---|---|---|")
    for task_id, language, solved, seconds in rows:
        print(f"| {task_id} | {language} | {solved}/{args.episodes} | {seconds:.0f} s |")


if __name__ == "__main__":
    main()
