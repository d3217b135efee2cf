"""CLIP-RT+'s regression recipe on exact state instead of images: an upper bound for its features.

The scripted operator's demos of one task are recorded with the sim's privileged state (the tool,
the target's pose and offset, the task's goal and offset, whether it is held) instead of images. A
small MLP maps that state to the same targets CLIP-RT+ regresses (8-step chunks of the recorded
actions, the gripper as its state; ``--loss l1`` or ``mse``), or classifies the recorded primitive
as CLIP-RT does (``--loss ce``, the lookup table's action executed). Each is rolled out closed
loop (one action per chunk) on the unseen seeds the demo evaluates on. With features this exact,
what still fails is the loss on this kind of data, not the backbone.

Run: ``.venv/bin/python benchmarks/probe_state_regression.py --task pick --loss l1,mse,ce --seeds 0,1,2``
(about 40 s per row on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import random
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lerobot_clip_rt.data.operator import ScriptedOperator
from lerobot_clip_rt.data.session import run_episode
from lerobot_clip_rt.data.translate import OfflineTranslator
from lerobot_clip_rt.envs.tabletop import TabletopEnv, count_successes
from lerobot_clip_rt.envs.tasks.novel import doodle_left, stamp_spot
from lerobot_clip_rt.pipeline import EVAL_SEED
from lerobot_clip_rt.supervision import ActionChunkTable
from lerobot_clip_rt.vocabulary import NO_MOTION, MotionVocabulary, gripper_commands_to_states

GRIPPER = 7
"""Index of the gripper command in the 8D action and of the gripper state in the features."""


def task_goal(env: TabletopEnv) -> np.ndarray:
    """Where the task asks the target to go (x, y, z): the print's spot for stamp, the middle and
    both ends of the doodle still on the board for erase_whiteboard, else the reference object
    (zeros for tasks without one)."""
    episode = env.episode
    if env.task.name == "stamp":
        return np.array([*stamp_spot(env), 0.0])
    if env.task.name == "erase_whiteboard":
        dots = doodle_left(episode)
        return np.array([dots[:, 0].mean(), dots[:, 1].min(), dots[:, 1].max()])
    return env.robot.body_pose(episode.reference)[0] if episode.reference else np.zeros(3)


def privileged_state(env: TabletopEnv) -> np.ndarray:
    """The tool (position, rotation, gripper 1 open), the target's position, its up axis and its
    offset from the tool, the task's goal and its offset from the tool, held (1 or 0)."""
    state, (target, rotation) = env.state(), env.robot.body_pose(env.episode.target)
    goal, held = task_goal(env), float(env.robot.attached is not None)
    return np.concatenate([state, target, rotation[:, 2], target - state[:3], goal, goal - state[:3],
                           [held]]).astype(np.float32)  # fmt: skip


class _StateRecorder:
    """A ``StepRecorder`` keeping each executed step's action with the state seen before it."""

    def __init__(self) -> None:
        self.states, self.actions, self.demos = [], [], []
        self.seen: np.ndarray | None = None
        self.demo = 0

    def write_step(self, *, action: np.ndarray, **_: object) -> None:
        self.states.append(self.seen)
        self.actions.append(np.asarray(action, dtype=np.float32))
        self.demos.append(self.demo)


def record_demos(env: TabletopEnv, demos: int) -> _StateRecorder:
    """The scripted operator's demos on seeds 0..demos-1, through ``run_episode`` as ``clip-rt-teleop`` runs them."""
    recorder, translator = _StateRecorder(), OfflineTranslator()
    for demo in range(demos):
        env.reset(seed=demo)
        operator, recorder.demo = ScriptedOperator(random.Random(demo)), demo
        operator.reset(env)

        def say(_: np.ndarray, operator: ScriptedOperator = operator) -> str:
            recorder.seen = privileged_state(env)
            return operator.next_supervision(env)

        run_episode(env, say, translator, recorder, lambda _: None, env.episode_length)
    return recorder


def chunk_targets(actions: np.ndarray, demos: np.ndarray, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    """Per frame the next ``chunk`` actions of its demo (the gripper as the state each leaves) and the
    padding mask past the demo's end, as LeRobot's ``delta_timestamps`` give CLIP-RT+."""
    targets = actions.copy()
    for demo in np.unique(demos):
        rows = np.flatnonzero(demos == demo)
        targets[rows, GRIPPER] = gripper_commands_to_states(actions[rows, GRIPPER])
    table = ActionChunkTable.from_columns(np.arange(len(actions)), targets, demos, chunk)
    chunks, padded = table.lookup(torch.arange(len(actions)))  # padded steps are masked out of the loss
    return chunks.numpy(), padded.numpy()


def train_and_roll_out(env: TabletopEnv, recorded: _StateRecorder, loss: str, chunk: int, steps: int,
                       seed: int, episodes: int) -> int:  # fmt: skip
    torch.manual_seed(seed)
    vocabulary = MotionVocabulary.default()
    states, actions = np.stack(recorded.states), np.stack(recorded.actions)
    mean, std = states.mean(0), states.std(0) + 1e-2  # features constant up to numerical noise stay near 0
    targets, padded = chunk_targets(actions, np.array(recorded.demos), chunk)
    scale = np.abs(targets).reshape(-1, 8).max(0) + 1e-6  # every dimension to [-1, 1], as MIN_MAX would
    inputs = torch.from_numpy((states - mean) / std)
    chunks, valid = torch.from_numpy(targets / scale), torch.from_numpy(~padded)
    labels = torch.from_numpy(vocabulary.match_actions(actions))
    outputs = len(vocabulary) if loss == "ce" else chunk * 8
    net = nn.Sequential(nn.Linear(inputs.shape[1], 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                        nn.Linear(256, outputs))  # fmt: skip
    optimizer = torch.optim.AdamW(net.parameters(), lr=1e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps)
    for _ in range(steps):
        rows = torch.randint(0, len(inputs), (64,))
        predicted = net(inputs[rows])
        if loss == "ce":
            value = F.cross_entropy(predicted, labels[rows], ignore_index=NO_MOTION)
        else:
            error = predicted.view(-1, chunk, 8) - chunks[rows]
            error = error.abs() if loss == "l1" else error.pow(2)
            value = (error.mean(-1) * valid[rows]).sum() / valid[rows].sum()
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        schedule.step()

    def act(_: dict, __: str) -> np.ndarray:
        with torch.no_grad():
            predicted = net(torch.from_numpy((privileged_state(env) - mean) / std)[None])[0]
        if loss == "ce":
            return vocabulary.actions[int(predicted.argmax())]
        return predicted.view(chunk, 8)[0].numpy() * scale

    return count_successes(env, act, episodes, EVAL_SEED)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="pick")
    parser.add_argument("--demos", type=int, default=120)
    parser.add_argument("--loss", default="l1,mse,ce", help="l1, mse (regression), ce (classification)")
    parser.add_argument("--chunk", type=int, default=8)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--budget", type=int, help="steps per evaluation episode (default: the task's)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # a small MLP: one thread is fastest and leaves the other core to MuJoCo

    env = TabletopEnv(args.task, observation_width=32, observation_height=32, distractors=0,
                      render_observations=False)  # fmt: skip
    start = time.perf_counter()
    recorded = record_demos(env, args.demos)
    print(f"{args.demos} scripted demos of {args.task}: {len(recorded.actions)} frames "
          f"({time.perf_counter() - start:.0f} s)")  # fmt: skip
    env.episode_length = args.budget or env.episode_length
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"\n| loss | chunk | {' | '.join(f'seed {s}' for s in seeds)} |\n|---|---|{'---|' * len(seeds)}")
    for loss in args.loss.split(","):
        counts = [train_and_roll_out(env, recorded, loss, args.chunk, args.steps, s, args.episodes) for s in seeds]
        chunk = 1 if loss == "ce" else args.chunk
        print(f"| {loss} | {chunk} | {' | '.join(f'{c}/{args.episodes}' for c in counts)} |", flush=True)
    env.close()


if __name__ == "__main__":
    main()
