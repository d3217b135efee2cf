"""Stochastic trajectory augmentation (STA), Algorithm 1 of the paper's Appendix E.

A demo is cut into segments at *waypoints*: a gripper change, or a reversal of the cumulative
progress along any axis. The start of each segment is re-walked in a new order of steps from
S = {1, 5, 10} cm (*diversification*); its last ``FINE_ACTIONS`` steps, those close to the
waypoint, are the demo's own, each preceded by a deviation that pushes the gripper off course
and the deviation's reversal (*recovery*: only the reversal is recorded); the re-walked part's
rotations come where the demo made them, before its translation or after. Every segment's summed
motion is preserved exactly.

Where this differs from Algorithm 1, and why (measured in docs/data_collection.md, *Why STA is built this way*):

* Each step moves along one axis. A CLIP-RT training frame needs one language supervision, and
  only a single-axis step is a primitive with one ("move arm to the left by 5cm").
* The re-walk takes each axis's distance in the largest steps of S that fit (10 cm steps, then
  5, then 1) and shuffles their order, instead of drawing every step's size uniformly from the
  sizes that fit. Uniform draws make 1 cm the most frequent label in every view (1 cm always
  fits; near a waypoint it is the only size that does), and a policy trained on them creeps.
* Near a waypoint the demo's own steps are kept, with a recovery before each, as the authors'
  release does (its last three actions of a segment). Their precision is what the task needs
  there; re-walking them in 1 cm steps replaced it with labels the camera cannot tell apart.
* With the fingers open and the tool low, a deviation goes upwards (``LOW_TOOL_M``): a sideways
  one can knock the object about to be grasped, and the demo's own steps then miss it.
* With an object held and the tool low, a deviation backs off the way the tool came, against the
  largest part of the motion left to the waypoint (never down): an upward one lifted what the
  demo kept on the table (a slide counts only an object that stayed within 2 cm of it), and a
  sideways one swept the fingers, which stick out along y, into the object the slide was nearing.
* Where the gripper touches an object it does not hold, at a step of the demo's own or at the
  waypoint they lead to (a lid it presses, a die it pushes), a deviation goes upwards too: a
  sideways one ran the fingers into the trash can's rim and its recovery was blocked.
* A deviation never takes the tool nearer the arm's base than the demo came. There the arm folds,
  and with a turned tool (the cabinet's handle, gripped from the front) it cannot follow: such
  deviations were most of open_cabinet's drops.
* A demo's own step counts as blocked only when it ends more than ``MAX_REACH_ERROR_M`` farther
  from its target than it did in the demo: pulling the cabinet's door, the demo's own steps end
  up to 4 cm short, and were dropped on replay for what the demo itself did.

The augmented actions are executed in the sim, so every recorded state has its real image;
trajectories the sim cannot execute (workspace clipping, collisions) are reported and dropped.
"""

from __future__ import annotations

import logging
import multiprocessing
import random
import shutil
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_clip_rt.data.episodes import (
    EPISODE_META,
    EpisodeWriter,
    Step,
    complete_episode_directories,
    episode_index,
    episode_meta,
    episode_path,
    read_episode,
)
from lerobot_clip_rt.data.session import step_and_record
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.vocabulary import (
    GRIPPER_KEEP,
    GRIPPER_OPEN,
    ROTATION_STEPS_RAD,
    supervision_for,
)

STEP_SIZES_M = (0.01, 0.05, 0.1)
"""S of Algorithm 1."""
EPSILON_M = 1e-6
FINE_ACTIONS = 3
"""The demo's own last steps of each segment, kept as they are, each after a recovery."""
ARM_STILL = 1e-6
MAX_CLIP_M = 0.003
"""A step the workspace box shortened by more than this left the workspace. A demo's own step that
ended on the box's floor (push's closed fingers at the table) is shortened by a millimetre or two
when it is replayed after a deviation's round trip, and is recorded as executed."""
MAX_REACH_ERROR_M = 0.01
"""A step that ends farther than this from its commanded pose was blocked by a collision; a demo's
own step may end as far from it as it did in the demo, plus this."""
LOW_TOOL_M = 0.1
"""Below this tool height open fingers sweep through the objects on the table (a cup is 9 cm tall),
so a deviation there goes upwards: a sideways one knocked a stamp before its grasp, and the demo's
own steps that followed no longer did the task."""


@dataclass(frozen=True)
class AugmentedStep:
    action: np.ndarray
    kind: str
    """``diversify``, ``fine`` (the demo's step), ``deviation`` (executed, never recorded), ``recovery``,
    ``rotation``, ``gripper``."""
    segment: int
    demo_step: int | None = None
    """The index in the demo of a ``fine`` step."""

    @property
    def recorded(self) -> bool:
        return self.kind != "deviation"


def is_gripper_event(action: np.ndarray) -> bool:
    return bool(np.abs(action[:7]).max() <= ARM_STILL and action[7] != GRIPPER_KEEP)


def segment_bounds(actions: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each segment: gripper events alone, arm motion cut at progress reversals."""
    bounds: list[tuple[int, int]] = []
    start, direction = 0, np.zeros(3)
    for t, action in enumerate(actions):
        if is_gripper_event(action):
            if t > start:
                bounds.append((start, t))
            bounds.append((t, t + 1))
            start, direction = t + 1, np.zeros(3)
            continue
        sign = np.sign(np.where(np.abs(action[:3]) > ARM_STILL, action[:3], 0))
        if np.any(sign * direction < 0) and t > start:
            bounds.append((start, t))
            start, direction = t, np.zeros(3)
        direction = np.where(sign != 0, sign, direction)
    if start < len(actions):
        bounds.append((start, len(actions)))
    return bounds


def _single_axis(dim: int, value: float) -> np.ndarray:
    action = np.zeros(8, dtype=np.float32)
    action[dim] = value
    action[7] = GRIPPER_KEEP
    return action


def _rotation_steps(total: float) -> list[float]:
    """Split an angle into the table's rotation steps (largest first); an odd remainder last."""
    steps, remaining = [], abs(total)
    for size in sorted(ROTATION_STEPS_RAD, reverse=True):
        while remaining >= size - 1e-3:
            steps.append(size)
            remaining -= size
    if remaining > 1e-3:
        steps.append(remaining)
    return [float(np.copysign(s, total)) for s in steps]


def _largest_steps(distance: np.ndarray) -> list[tuple[int, float]]:
    """(axis, signed step) covering each axis's distance in the largest sizes of S, then the remainder."""
    steps = []
    for axis, value in enumerate(distance):
        left = abs(float(value))
        for size in sorted(STEP_SIZES_M, reverse=True):
            count = int((left + 1e-9) // size)
            steps += [(axis, float(np.copysign(size, value)))] * count
            left -= count * size
        if left > EPSILON_M:
            steps.append((axis, float(np.copysign(left, value))))
    return steps


def augment(
    actions: np.ndarray,
    rng: random.Random,
    open_and_low: np.ndarray | None = None,
    held_and_low: np.ndarray | None = None,
    positions: np.ndarray | None = None,
    touching: np.ndarray | None = None,
) -> list[AugmentedStep]:
    """One augmented trajectory for a demo's (T, 8) actions.

    ``open_and_low`` (T,) marks the demo steps before which the fingers are open and the tool is
    below ``LOW_TOOL_M`` (``fingers_open_and_low``); their deviations go upwards. ``held_and_low``
    marks those before which an object is held that low (``replay_demo``); theirs back off.
    ``touching`` marks those before which the gripper touches an object it does not hold
    (``replay_demo``): the deviations before a step that touches one, or that leads to a
    waypoint that does, go upwards. None: no step is. ``positions`` (T, 3), the tool's position
    before each demo step, keeps deviations no nearer the arm's base than the demo came (None: no
    such limit). A fine step starts where the demo's did: re-walks keep each segment's sum and
    recoveries undo deviations.
    """
    actions = np.asarray(actions, dtype=np.float64)
    closest = None if positions is None else float(np.linalg.norm(np.asarray(positions)[:, :2], axis=1).min())
    out: list[AugmentedStep] = []
    for segment, (start, end) in enumerate(segment_bounds(actions)):
        if end - start == 1 and is_gripper_event(actions[start]):
            out.append(AugmentedStep(actions[start].astype(np.float32), "gripper", segment))
            continue
        fine_start = max(start, end - FINE_ACTIONS)
        rewalked = actions[start:fine_start, :7].sum(axis=0)
        steps = _largest_steps(rewalked[:3])
        rng.shuffle(steps)
        translations = [AugmentedStep(_single_axis(axis, value), "diversify", segment) for axis, value in steps]
        rotations = [
            AugmentedStep(_single_axis(dim, angle), "rotation", segment)
            for dim in range(3, 7)
            for angle in (_rotation_steps(rewalked[dim]) if abs(rewalked[dim]) > 1e-6 else [])
        ]
        turned_first = _turns_before_moving(actions[start:fine_start])
        out += rotations + translations if turned_first else translations + rotations
        for t in range(fine_start, end):
            to_waypoint = actions[t:end, :3].sum(axis=0)
            if np.linalg.norm(to_waypoint) > EPSILON_M:
                reach = None if closest is None else (np.asarray(positions[t], dtype=np.float64), closest)
                touches = touching is not None and bool(touching[t : end + 1].any())
                upward = touches or (open_and_low is not None and bool(open_and_low[t]))
                deviation = _deviation(to_waypoint, rng, upward_only=upward,
                                       back_off=held_and_low is not None and held_and_low[t], reach=reach)  # fmt: skip
                recovery = -deviation
                recovery[7] = GRIPPER_KEEP
                out += [AugmentedStep(deviation, "deviation", segment), AugmentedStep(recovery, "recovery", segment)]
            out.append(AugmentedStep(actions[t].astype(np.float32), "fine", segment, t))
    return out


def _turns_before_moving(actions: np.ndarray) -> bool:
    """Whether the demo's first rotation comes before its first translation: the tool was turned
    where there was room (a level tool's roll before coming down beside a cup), so the re-walk turns
    it first too; otherwise its rotations follow its translation."""
    moving = np.flatnonzero(np.abs(actions[:, :3]).max(axis=1) > ARM_STILL)
    turning = np.flatnonzero(np.abs(actions[:, 3:7]).max(axis=1) > ARM_STILL)
    return bool(turning.size and (not moving.size or turning[0] < moving[0]))


def _deviation(
    remaining: np.ndarray,
    rng: random.Random,
    upward_only: bool = False,
    back_off: bool = False,
    reach: tuple[np.ndarray, float] | None = None,
) -> np.ndarray:
    """A one-axis step that takes the gripper farther from the waypoint (z only ever upwards).

    ``upward_only`` keeps it on z, unless no upward step of S leads away: the waypoint is at least
    5 cm above, the fingers are leaving the table, and a sideways step is allowed again.
    ``back_off`` takes it against the largest part of ``remaining``, back along the way it came,
    unless that is down (a held object being lifted off the table). ``reach`` (the tool's
    position, the demo's closest horizontal distance to the base) refuses steps that end nearer
    the base, unless every step that leads away would.
    """

    def within_reach(candidate: np.ndarray) -> bool:
        return reach is None or np.linalg.norm(reach[0][:2] + candidate[:2]) >= reach[1] - EPSILON_M

    if back_off:
        axis = int(np.argmax(np.abs(remaining)))
        candidate = _single_axis(axis, -float(np.sign(remaining[axis])) * rng.choice(STEP_SIZES_M))
        if (axis != 2 or candidate[2] > 0) and within_reach(candidate):
            return candidate
    distance = np.linalg.norm(remaining)
    upward_only = upward_only and any(np.linalg.norm(remaining - (0, 0, size)) > distance for size in STEP_SIZES_M)
    away = [
        _single_axis(axis, value)
        for axis in ((2,) if upward_only else (0, 1, 2))
        for size in STEP_SIZES_M
        for value in ((size,) if axis == 2 else (-size, size))
        if np.linalg.norm(remaining - _single_axis(axis, value)[:3]) > distance
    ]
    allowed = [c for c in away if within_reach(c)] or away
    while True:  # the same draws as before the reach limit wherever it allows the first step drawn
        axis = 2 if upward_only else rng.choice((0, 1, 2))
        size = rng.choice(STEP_SIZES_M)
        value = size if axis == 2 else rng.choice((-size, size))
        candidate = _single_axis(axis, value)
        if any(np.array_equal(candidate, c) for c in allowed):
            return candidate


def fingers_open_and_low(steps: list[Step], starts_open: bool) -> np.ndarray:
    """Per step of a recorded demo: whether the fingers are open and the tool is below ``LOW_TOOL_M``
    before it (``starts_open``: the fingers at reset; some tasks start holding an object)."""
    is_open, marks = starts_open, []
    for step in steps:
        marks.append(is_open and step.prev_eef_pose[2] < LOW_TOOL_M)
        if is_gripper_event(step.action):
            is_open = bool(step.action[7] == GRIPPER_OPEN)
    return np.array(marks, dtype=bool)


@dataclass(frozen=True)
class DemoReplay:
    """What replaying a demo in the sim tells that its recording does not, per step."""

    starts_open: bool
    """The fingers are open at reset (some tasks start holding an object)."""
    held_and_low: np.ndarray
    """An object is held and the tool is below ``LOW_TOOL_M`` before the step."""
    touching: np.ndarray
    """The gripper touches an object it does not hold before the step (a lid it presses, a die it pushes)."""
    reached_errors: np.ndarray
    """How far (m) the step ended from its commanded pose: near the arm's reach, a demo's own
    steps end a few centimetres off, as they did when it was recorded."""


def replay_demo(env: TabletopEnv, seed: int, actions: np.ndarray, target: int = 0) -> DemoReplay:
    """Replay a demo's actions in ``env`` from scene ``seed`` (and ``target``), without rendering."""
    env.render_observations = False
    env.reset(seed=seed, options={"target": target})
    starts_open = env.robot.gripper_open
    held, touching, errors = [], [], []
    for action in actions:
        held.append(env.robot.attached is not None and env.robot.tcp_pose()[0][2] < LOW_TOOL_M)
        touching.append(env.robot.touches_unheld_object())
        errors.append(env.step(action)[4]["reached_error"])
    return DemoReplay(starts_open, np.array(held, dtype=bool), np.array(touching), np.array(errors))


def segment_sums(steps: list[AugmentedStep], executed_only: bool = True) -> dict[int, np.ndarray]:
    """Net 7D arm motion per segment (deviations included when executed_only)."""
    sums: dict[int, np.ndarray] = {}
    for step in steps:
        if executed_only or step.recorded:
            sums.setdefault(step.segment, np.zeros(7))
            sums[step.segment] += step.action[:7]
    return sums


# ------------------------------------------------------------------------------------ in the sim


@dataclass
class ExecutionReport:
    recorded: int
    success: bool
    failure: str | None
    """Why the sim could not execute the trajectory (None when it could)."""


def execute_in_sim(
    env: TabletopEnv,
    seed: int,
    steps: list[AugmentedStep],
    writer: EpisodeWriter,
    rng: random.Random,
    demo_errors: np.ndarray | None = None,
    target: int = 0,
) -> ExecutionReport:
    """Replay an augmented trajectory from the demo's initial scene, recording each kept step.

    ``demo_errors`` (``DemoReplay.reached_errors``) lets a demo's own step end as far off as it did
    in the demo. A failing trajectory may leave steps in ``writer``'s folder; the caller discards
    it. Only the views before recorded steps are rendered (a deviation's is never stored).
    """
    try:
        env.render_observations = bool(steps) and steps[0].recorded
        observation, _ = env.reset(seed=seed, options={"target": target})
        recorded = 0
        for i, step in enumerate(steps):
            supervision = supervision_for(step.action, rng) if step.recorded else None
            image = observation["pixels"]["image"]
            env.render_observations = i + 1 < len(steps) and steps[i + 1].recorded
            observation, _, _, info = step_and_record(env, step.action, image, writer, supervision, "augmented")
            if np.abs(step.action[:3] - info["executed_action"][:3]).max() > MAX_CLIP_M:
                return ExecutionReport(recorded, False, f"a {step.kind} step left the workspace")
            own_error = demo_errors[step.demo_step] if demo_errors is not None and step.demo_step is not None else 0
            if info["reached_error"] > MAX_REACH_ERROR_M + own_error:
                return ExecutionReport(recorded, False, f"a {step.kind} step was blocked by a collision")
            recorded += step.recorded
    finally:
        env.render_observations = True
    success = bool(env.task.success(env.robot, env.episode))
    return ExecutionReport(
        recorded, success, None if success else "the augmented trajectory does not complete the task"
    )


@dataclass
class AugmentConfig:
    """``clip-rt-augment``: STA over every complete demo collected with ``clip-rt-teleop``."""

    # Collection root of the demos (clip-rt-teleop's --output).
    input: Path = Path("outputs/teleop")
    # Where the augmented episodes go (same layout).
    output: Path = Path("outputs/sta")
    # Augmented trajectories per demo (the paper: 3).
    per_demo: int = 3
    # Seeds the sampled steps and deviations.
    seed: int = 0
    # Camera image size (square) that is recorded.
    image_size: int = 128
    # Demos augmented at once, one process each (the sim is single-threaded).
    workers: int = 1

    def __post_init__(self) -> None:
        if self.per_demo < 0 or self.workers < 1:
            raise ConfigError("--per_demo must be >= 0 and --workers >= 1")


def augment_demos(config: AugmentConfig) -> dict[str, int]:
    """Augment every demo; resumable. Returns counts.

    Finished augmentations are kept and counted on a rerun; if a demo fails to read or replay,
    the trajectory in flight is removed and the error names the demo, so the output never holds
    a partial episode that looks finished.
    """
    demos = complete_episode_directories(config.input)
    # Rollouts recorded with --record=corrections hold only the corrected steps: nothing to replay.
    replayable = [d for d in demos if episode_meta(d).get("recorded", "all") != "corrections"]
    if len(replayable) < len(demos):
        logging.warning("STA skips %d corrections-only rollout episodes", len(demos) - len(replayable))
    if config.workers == 1:
        results = [_augment_shard(config, replayable, 0)]
    else:  # every trajectory has its own seed and folder: the shards are independent
        shards = [replayable[i :: config.workers] for i in range(config.workers)]
        with ProcessPoolExecutor(config.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            results = list(pool.map(_augment_shard, [config] * len(shards), shards, range(len(shards))))
    counts, reasons = Counter(), Counter()
    for shard_counts, shard_reasons in results:
        counts.update(shard_counts)
        reasons.update(shard_reasons)
    for reason, n in sorted(reasons.items()):
        logging.warning("STA dropped %d trajectories: %s", n, reason)
    return {key: counts[key] for key in ("demos", "kept", "dropped", "frames", "existed")}


def _augment_shard(config: AugmentConfig, demos: list[Path], position: int) -> tuple[Counter, Counter]:
    counts, reasons = Counter(), Counter()
    envs: dict[tuple[str, int | None], TabletopEnv] = {}
    try:
        for directory in tqdm(demos, desc="STA", unit="demo", position=position):
            _augment_demo(config, directory, envs, counts, reasons)
    finally:
        for env in envs.values():
            env.close()
    return counts, reasons


def _augment_demo(
    config: AugmentConfig,
    directory: Path,
    envs: dict[tuple[str, int | None], TabletopEnv],
    counts: Counter,
    reasons: Counter,
) -> None:
    meta = episode_meta(directory)
    if "seed" not in meta or "task" not in meta:
        raise ValueError(f"{directory}: no sim seed/task in {EPISODE_META}; STA replays demos in the sim")
    demo = read_episode(directory)
    actions = np.stack([s.action for s in demo])
    task, distractors = meta["task"], meta.get("distractors")
    if (task, distractors) not in envs:
        size = config.image_size
        envs[task, distractors] = TabletopEnv(
            task, observation_width=size, observation_height=size, episode_length=10_000, distractors=distractors
        )
    env = envs[task, distractors]
    named = meta.get("target", 0)  # the object of the scene the demo's instruction names
    replay = replay_demo(env, meta["seed"], actions, named)
    open_and_low = fingers_open_and_low(demo, starts_open=replay.starts_open)
    positions = np.stack([s.prev_eef_pose[:3] for s in demo])
    counts["demos"] += 1
    for k in range(config.per_demo):
        target = episode_path(config.output, directory.parent.name, episode_index(directory) * config.per_demo + k)
        if target.exists() and episode_meta(target).get("complete"):
            counts["kept"] += 1
            counts["existed"] += 1
            continue
        shutil.rmtree(target, ignore_errors=True)
        rng = random.Random(f"{config.seed}/{directory.parent.name}/{directory.name}/{k}")
        trajectory = augment(actions, rng, open_and_low, replay.held_and_low, positions, replay.touching)
        writer = EpisodeWriter(target, {**meta, "source": "augmented", "augments": str(directory), "sta_index": k})
        try:
            report = execute_in_sim(env, meta["seed"], trajectory, writer, rng, replay.reached_errors, named)
        except Exception as error:
            shutil.rmtree(target)
            raise RuntimeError(f"STA of {directory} failed ({error}); finished trajectories are kept, "
                               "rerun to resume") from error  # fmt: skip
        if report.failure is not None:
            shutil.rmtree(target)
            counts["dropped"] += 1
            reasons[report.failure] += 1
            continue
        writer.finish(steps=report.recorded)
        counts["kept"] += 1
        counts["frames"] += report.recorded
