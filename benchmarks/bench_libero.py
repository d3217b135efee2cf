"""CLIP-RT+ on LIBERO end to end on a CPU: scripted demos, conversion, lerobot-train, lerobot-eval.

The paper's LIBERO pipeline, smaller: the scripted expert (``clip-rt-libero-demos``) records
demonstrations of a few ``libero_object`` tasks in LIBERO's hdf5 layout from init states the
evaluation never uses (from ``--first_init_state`` on); ``clip-rt-convert libero`` turns them into
LeRobotDatasets, continuous and k-means discretised (Appendix E-D); ``lerobot-train`` trains
plain CLIP-RT on the discretised actions with CIL, then CLIP-RT+ on the continuous ones starting
from that CLIP-RT (as the paper's CLIP-RT+ starts from CIL-trained CLIP-RT); stock
``lerobot-eval --env.type=libero --env.task=libero_object`` evaluates both on init states
0..episodes-1 with the paper's step limit; uniformly random actions run on the same init states.
Recipes: ``configs/bench_libero_clip_rt.json`` and ``configs/bench_libero_plus.json``.

Every stage is kept under ``--output`` and reused by a rerun (``--redo`` to start over); a table
of successes (k/n) per task and method and the time of each stage closes the run.

Run: ``make bench-libero`` (``.venv/bin/python benchmarks/bench_libero.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from lerobot_clip_rt.configs import CONFIG_DIR
from lerobot_clip_rt.converters.libero import LiberoConvertConfig, convert
from lerobot_clip_rt.data.libero_expert import make_task_env, settle
from lerobot_clip_rt.pipeline import Stages, cli_path, run_cli, train_stage

SUITE, STEP_LIMIT, EVAL_SEED = "libero_object", 280, 7  # the paper's libero_object limit and seed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=Path("outputs/bench_libero"))
    parser.add_argument("--task_ids", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--demos", type=int, default=30, help="scripted demonstrations per task")
    parser.add_argument("--first_init_state", type=int, default=20, help="init state of the first demonstration")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes per task (init states 0..)")
    parser.add_argument("--image_size", type=int, default=128)
    parser.add_argument("--discretize_k", type=int, default=8)
    parser.add_argument("--steps", type=int, help="training steps of each method (default: the recipes')")
    parser.add_argument("--step_limit", type=int, default=STEP_LIMIT)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel recordings and rollouts")
    parser.add_argument("--redo", action="store_true")
    args = parser.parse_args()
    if args.first_init_state < args.episodes:
        parser.error(f"--first_init_state={args.first_init_state} would demonstrate init states that the "
                     f"evaluation uses (0..{args.episodes - 1})")  # fmt: skip
    stages = Stages(args.output, args.redo, command="bench-libero")
    single_thread = {"OMP_NUM_THREADS": "1"} if args.workers > 1 else {}

    def demos(task_id: int) -> Path:
        """The collector resumes by itself (finished task files are kept, a ``.partial`` continues)."""
        folder = args.output / "demos" / f"task_{task_id}"
        folder.mkdir(parents=True, exist_ok=True)
        command = [cli_path("clip-rt-libero-demos"), f"--suite={SUITE}", f"--task_ids=[{task_id}]",
                   f"--episodes={args.demos}", f"--first_init_state={args.first_init_state}",
                   f"--image_size={args.image_size}", f"--output={folder}"]  # fmt: skip
        start = time.perf_counter()
        run_cli(command, folder.parent / f"task_{task_id}.log", None, f"demos task {task_id}", single_thread)
        (folder.parent / f"task_{task_id}.seconds").write_text(f"{time.perf_counter() - start:.1f}\n")
        return folder

    with ThreadPoolExecutor(args.workers) as pool:
        demo_folders = list(pool.map(demos, args.task_ids))

    def dataset(name: str, k: int | None) -> Path:
        def work(folder: Path) -> None:
            convert(LiberoConvertConfig(inputs=demo_folders, output=folder / "lerobot", repo_id=f"local/{name}",
                                        discretize_k=k, overwrite=True))  # fmt: skip

        return stages.run(f"datasets/{name}", work, title=f"2/5 LeRobotDataset '{name}'") / "lerobot"

    continuous, discrete = dataset("continuous", None), dataset(f"k{args.discretize_k}", args.discretize_k)
    clip_rt = train_stage(stages, "clip_rt", discrete, CONFIG_DIR / "bench_libero_clip_rt.json", args.steps, 0,
                          overrides={"policy.primitives_path": discrete / "meta" / "clip_rt_vocabulary.json"},
                          title="3/5 lerobot-train")  # fmt: skip
    clip_rt_plus = train_stage(stages, "clip_rt_plus", continuous, CONFIG_DIR / "bench_libero_plus.json", args.steps,
                               0, overrides={"policy.clip_pretrained": clip_rt}, title="4/5 lerobot-train")  # fmt: skip

    def evaluate(method: str, checkpoint: Path, task_id: int) -> int:
        def work(folder: Path) -> None:
            command = [cli_path("lerobot-eval"), f"--policy.path={checkpoint}", "--policy.device=cpu",
                       "--env.type=libero", f"--env.task={SUITE}", f"--env.task_ids=[{task_id}]",
                       f"--env.episode_length={args.step_limit}", f"--env.observation_height={args.image_size}",
                       f"--env.observation_width={args.image_size}", f"--eval.n_episodes={args.episodes}",
                       "--eval.batch_size=1", f"--seed={EVAL_SEED}", f"--output_dir={folder / 'run'}"]  # fmt: skip
            run_cli(command, folder / "eval.log", None, f"eval {method} task {task_id}", single_thread)
            info = json.loads((folder / "run" / "eval_info.json").read_text())
            successes = round(info["overall"]["pc_success"] * args.episodes / 100)
            (folder / "solved.txt").write_text(f"{successes}\n")

        folder = stages.run(f"eval/{method}/task_{task_id}", work, title=f"5/5 lerobot-eval {method}, task {task_id}")
        return int((folder / "solved.txt").read_text())

    def random_actions(task_id: int) -> int:
        def work(folder: Path) -> None:
            task_env = make_task_env(SUITE, task_id, image_size=None, seed=EVAL_SEED)
            env, rng, solved = task_env.env, np.random.default_rng(EVAL_SEED), 0
            for episode in range(args.episodes):
                settle(env, task_env.init_states[episode])
                for _ in range(args.step_limit):
                    env.step(rng.uniform(-1, 1, 7))
                    if env.check_success():
                        solved += 1
                        break
            env.close()
            (folder / "solved.txt").write_text(f"{solved}\n")

        folder = stages.run(f"eval/random/task_{task_id}", work, title=f"5/5 random actions, task {task_id}")
        return int((folder / "solved.txt").read_text())

    # Longest first, so that the workers finish together: failing CLIP-RT rollouts run the full
    # step limit; the random baseline renders nothing and runs its tasks one after another in one
    # thread of this process.
    jobs = {("clip_rt", t): (lambda t=t: evaluate("clip_rt", clip_rt, t)) for t in args.task_ids}
    jobs |= {("clip_rt_plus", t): (lambda t=t: evaluate("clip_rt_plus", clip_rt_plus, t)) for t in args.task_ids}
    jobs["random"] = lambda: [random_actions(t) for t in args.task_ids]
    with ThreadPoolExecutor(args.workers) as pool:
        futures = {key: pool.submit(job) for key, job in jobs.items()}
        solved = {key: future.result() for key, future in futures.items()}
    solved |= {("random", t): k for t, k in zip(args.task_ids, solved.pop("random"), strict=True)}

    methods = ("random", "clip_rt", "clip_rt_plus")
    results = {method: {t: solved[method, t] for t in args.task_ids} for method in methods}
    (args.output / "results.json").write_text(json.dumps(results, indent=1))
    n = args.episodes
    print(f"\n| method | {' | '.join(f'task {t}' for t in args.task_ids)} | average |")
    print("|---" * (len(args.task_ids) + 2) + "|")
    for method, row in results.items():
        cells = " | ".join(f"{k}/{n}" for k in row.values())
        print(f"| {method} | {cells} | {100 * sum(row.values()) / (n * len(row)):.0f}% |")
    print("\n| stage | seconds |\n|---|---|")
    timings = {f"demos/task_{t}": args.output / "demos" / f"task_{t}.seconds" for t in args.task_ids}
    timings |= {str(m.parent.relative_to(args.output)): m for m in sorted(args.output.glob("**/.done"))}
    for stage, marker in timings.items():  # a rerun's demos time is that of its resumption
        print(f"| {stage} | {float(marker.read_text()):.0f} |")


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"\ntotal {time.perf_counter() - started:.0f} s")
