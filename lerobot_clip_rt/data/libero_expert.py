"""``clip-rt-libero-demos``: a scripted expert for LIBERO's pick-and-place tasks, writing LIBERO's hdf5.

No LIBERO demonstrations can be downloaded offline, but the offline LIBERO sim exposes every
object's pose, so demonstrations are made the way the tabletop's scripted operator makes its
own: from the sim state. The expert drives LIBERO's own controller (robosuite's OSC_POSE, 7D
delta actions in [-1, 1], gripper -1 open / +1 close) through a few waypoints:

1. above the object, the gripper open, turned about the vertical to the object's narrow side;
2. down to the grasp height, then the gripper closes;
3. up to the carrying height, across to above the container, down into its mouth;
4. the gripper opens, and the episode ends when LIBERO reports success.

Like a person at a teleop device it is imprecise: each waypoint is aimed a few millimetres off,
the arm moves at a speed drawn per demonstration, and it pauses now and then.

Demonstrations are written in LIBERO's own hdf5 layout (``data/demo_<i>`` with ``actions``,
``obs/agentview_rgb``, ``obs/eye_in_hand_rgb``, ``obs/ee_states``, ``obs/gripper_states``,
``obs/joint_states``, ``states``, ``rewards``, ``dones``, and the attributes LIBERO's files
carry), one ``<task name>_demo.hdf5`` per task, so ``clip-rt-convert libero`` reads them as it
reads LIBERO's. The expert works through the suite's init states in order; one it fails from
is skipped (counted in ``report.json``), as LIBERO's own collection kept successful demos only.

    clip-rt-libero-demos --suite=libero_object --task_ids='[0,1,2]' --episodes=20 --output=outputs/libero_demos

Rerunning continues where it stopped: a task's file is built as ``.partial`` and renamed when
it holds ``--episodes`` demonstrations.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.util import find_spec
from pathlib import Path

import h5py
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from lerobot_clip_rt.converters.libero import OSC_MAX_ROTATION_RAD, OSC_MAX_TRANSLATION_M
from lerobot_clip_rt.envs.libero_setup import ensure_libero_init_states
from lerobot_clip_rt.errors import ConfigError

GRIPPER_OPEN, GRIPPER_CLOSE = -1.0, 1.0
WAIT_STEPS = 10
"""No-op steps before the expert starts, as LIBERO's evaluation settles the scene (``num_steps_wait``)."""
TRAVEL_CLEARANCE_M = 0.12
"""How far above the object's top the gripper travels to and from it."""
DROP_CLEARANCE_M = 0.02
"""How far above the container's top the held object's bottom is when it is let go."""
GRASP_END_MARGIN_M = 0.02
"""How close to a long object's end its grasp point may come."""
ELONGATED = 1.3
"""A footprint this much longer than wide is grasped across its narrow side."""
FINGER_REACH_M = 0.02
"""How far below an object's top the fingers close on a tall object."""
REACHED_M = 0.01
GRASP_HOLD, RELEASE_HOLD = 8, 15
"""Steps the arm keeps still while the fingers close or open."""
FINGERS_OPEN_M = 0.07
"""Finger opening (the two finger joints' travel added up) from which the gripper counts as open."""
WAYPOINT_STEPS = 80
"""A waypoint not reached in this many steps is given up (the arm is blocked)."""


@dataclass
class Waypoint:
    """Bring the gripper site to ``target`` (world frame, metres) with the gripper at ``gripper``,
    then keep still for ``hold`` steps (for the fingers to close or open)."""

    target: np.ndarray
    gripper: float
    hold: int = 0
    tolerance: float = REACHED_M
    until_open: bool = False
    """Also keep still until the fingers are fully open."""


class PickPlaceExpert:
    """Picks LIBERO's first object of interest and lets it go above the second one.

    ``rng`` draws the demonstration's imprecision: its speed, each waypoint's aiming error and
    the odd pause. Each waypoint is computed from the scene when the previous one is reached.
    """

    def __init__(self, env, rng: np.random.Generator):
        self.env, self.rng = env, rng
        self.target, self.container = env.obj_of_interest[:2]
        self.speed = rng.uniform(0.6, 1.0)
        self.pause_probability = 0.02
        self.phases: list[Callable[[dict], Waypoint]] = [
            self._above_object, self._down_to_grasp, self._close, self._lift, self._above_container, self._release,
            self._off_the_fingers, self._retreat,
        ]  # fmt: skip
        self.phase = -1
        self.waypoint: Waypoint | None = None
        self.held = self.steps_on_waypoint = 0
        self.orientation: Rotation | None = None
        self.grasp_shift = np.zeros(3)
        """Offset of the grasp point from the object's centre (along a long object, away from obstacles)."""

    # ---------------------------------------------------------------------------- the plan

    def _extent(self, name: str, frame: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (low, high corners) of the collision geoms of object ``name``, in the world's axes
        or, given ``frame`` (a rotation matrix), in that frame's axes."""
        model, data = self.env.sim.model._model, self.env.sim.data._data
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.env.env.objects_dict[name].root_body)
        axes = np.eye(3) if frame is None else frame.T
        low, high = np.full(3, np.inf), np.full(3, -np.inf)
        for geom in range(model.ngeom):
            if model.geom_contype[geom] == 0 and model.geom_conaffinity[geom] == 0:
                continue  # visual only
            body = model.geom_bodyid[geom]
            while body not in (0, root):
                body = model.body_parentid[body]
            if body != root:
                continue
            rotation = axes @ data.geom_xmat[geom].reshape(3, 3)
            centre = axes @ data.geom_xpos[geom] + rotation @ model.geom_aabb[geom][:3]
            half = np.abs(rotation) @ model.geom_aabb[geom][3:]
            low, high = np.minimum(low, centre - half), np.maximum(high, centre + half)
        return low, high

    def _top(self, name: str) -> float:
        return float(self._extent(name)[1][2])

    def _aim(self, spread_m: float) -> np.ndarray:
        return np.append(self.rng.normal(0.0, spread_m, 2), 0.0)

    def _turn_to_narrow_side(self, observation: dict) -> None:
        """Turn the gripper about the vertical so that its fingers close across the object's
        narrower horizontal side (a box longer than the fingers open would be landed on)."""
        body = Rotation.from_quat(observation[f"{self.target}_quat"]).as_matrix()
        low, high = self._extent(self.target, frame=body)
        size = high - low
        horizontal = [axis for axis in range(3) if abs(body[2, axis]) < 0.7]  # body axes lying flat
        if len(horizontal) != 2 or max(size[horizontal]) < ELONGATED * min(size[horizontal]):
            return
        narrow = body[:, min(horizontal, key=lambda axis: size[axis])]
        long_axis = max(horizontal, key=lambda axis: size[axis])
        self.grasp_shift = self._clear_end(observation, body[:, long_axis], size[long_axis])
        closing = Rotation.from_quat(observation["robot0_eef_quat"]).as_matrix()[:, 1]
        angle = np.arctan2(closing[0] * narrow[1] - closing[1] * narrow[0], closing[:2] @ narrow[:2])
        angle = (angle + np.pi / 2) % np.pi - np.pi / 2  # either way along the axis will do
        self.orientation = Rotation.from_rotvec([0.0, 0.0, angle]) * self.orientation

    def _clear_end(self, observation: dict, along: np.ndarray, length: float) -> np.ndarray:
        """Where along a long object to grasp it: the point farthest from taller neighbours, which
        the wide hand would land on (at most ``length / 2 - GRASP_END_MARGIN_M`` off its centre)."""
        centre = np.asarray(observation[f"{self.target}_pos"])
        top = self._top(self.target)
        others = [name for name in self.env.env.objects_dict if name not in (self.target, self.container)]
        taller = [np.asarray(observation[f"{n}_pos"])[:2] for n in others if self._top(n) > top + 0.02]
        reach = max(0.0, length / 2 - GRASP_END_MARGIN_M)
        if not taller or reach == 0.0:
            return np.zeros(3)
        shifts = np.linspace(-reach, reach, 9)
        clearance = [min(np.linalg.norm(centre[:2] + s * along[:2] - other) for other in taller) for s in shifts]
        return shifts[int(np.argmax(clearance))] * np.array([along[0], along[1], 0.0])

    def _above_object(self, observation: dict) -> Waypoint:
        self._turn_to_narrow_side(observation)
        x, y, _ = observation[f"{self.target}_pos"] + self.grasp_shift
        return Waypoint(np.array([x, y, self._top(self.target) + TRAVEL_CLEARANCE_M]) + self._aim(0.003),
                        GRIPPER_OPEN)  # fmt: skip

    def _down_to_grasp(self, observation: dict) -> Waypoint:
        """Around the object's middle, or just below the top of a tall one (the fingers are short)."""
        low, high = self._extent(self.target)
        x, y, _ = observation[f"{self.target}_pos"] + self.grasp_shift
        z = max((low[2] + high[2]) / 2, high[2] - FINGER_REACH_M)
        return Waypoint(np.array([x, y, z]) + self._aim(0.002), GRIPPER_OPEN, tolerance=0.006)

    def _close(self, observation: dict) -> Waypoint:
        return Waypoint(observation["robot0_eef_pos"].copy(), GRIPPER_CLOSE, hold=GRASP_HOLD, tolerance=np.inf)

    def _lift(self, observation: dict) -> Waypoint:
        x, y, _ = observation["robot0_eef_pos"]
        return Waypoint(np.array([x, y, self._top(self.target) + TRAVEL_CLEARANCE_M]), GRIPPER_CLOSE)

    def _above_container(self, observation: dict) -> Waypoint:
        x, y, _ = observation[f"{self.container}_pos"]
        held_above_bottom = observation["robot0_eef_pos"][2] - self._extent(self.target)[0][2]
        z = self._top(self.container) + DROP_CLEARANCE_M + held_above_bottom
        return Waypoint(np.array([x, y, z]) + self._aim(0.006), GRIPPER_CLOSE)

    def _release(self, observation: dict) -> Waypoint:
        return Waypoint(observation["robot0_eef_pos"].copy(), GRIPPER_OPEN, hold=RELEASE_HOLD, tolerance=np.inf,
                        until_open=True)  # fmt: skip

    def _off_the_fingers(self, observation: dict) -> Waypoint:
        """Draw the open hand 2 cm sideways, away from the let-go object: a carton leaning on one
        finger pad would otherwise rise with the hand."""
        away = observation["robot0_eef_pos"] - observation[f"{self.target}_pos"]
        away[2] = 0.0
        away *= 0.02 / max(float(np.linalg.norm(away)), 1e-6)
        return Waypoint(observation["robot0_eef_pos"] + away, GRIPPER_OPEN, tolerance=0.004)

    def _retreat(self, observation: dict) -> Waypoint:
        return Waypoint(observation["robot0_eef_pos"] + np.array([0.0, 0.0, 0.08]), GRIPPER_OPEN)

    # ---------------------------------------------------------------------------- control

    def act(self, observation: dict) -> np.ndarray | None:
        """The next 7D OSC action; None once the plan is done or a waypoint could not be reached."""
        if self.orientation is None:
            self.orientation = Rotation.from_quat(observation["robot0_eef_quat"])  # xyzw, as robosuite gives it
        if self.waypoint is None or self._finished(observation):
            self.phase += 1
            if self.phase == len(self.phases):
                return None
            self.waypoint, self.held, self.steps_on_waypoint = self.phases[self.phase](observation), 0, 0
        self.steps_on_waypoint += 1
        if self.steps_on_waypoint > WAYPOINT_STEPS:
            return None
        action = np.zeros(7)
        action[6] = self.waypoint.gripper
        if self.rng.random() < self.pause_probability:
            return action
        error = self.waypoint.target - observation["robot0_eef_pos"]
        action[:3] = np.clip(error / OSC_MAX_TRANSLATION_M * 2.0, -self.speed, self.speed)
        turn = (self.orientation * Rotation.from_quat(observation["robot0_eef_quat"]).inv()).as_rotvec()
        action[3:6] = np.clip(turn / OSC_MAX_ROTATION_RAD, -0.5, 0.5)
        return action

    def _finished(self, observation: dict) -> bool:
        waypoint = self.waypoint
        if np.linalg.norm(waypoint.target - observation["robot0_eef_pos"]) > waypoint.tolerance:
            return False
        self.held += 1
        if waypoint.until_open and np.abs(observation["robot0_gripper_qpos"]).sum() < FINGERS_OPEN_M:
            return False
        return self.held > waypoint.hold


# -------------------------------------------------------------------------------- recording


@dataclass
class LiberoDemosConfig:
    # LIBERO suite whose pick-and-place tasks are demonstrated (libero_object, libero_spatial).
    suite: str = "libero_object"
    # Task indices in the suite; empty: all of them.
    task_ids: list[int] = field(default_factory=list)
    # Demonstrations per task, from the suite's init states in order (LIBERO stores 50 per task).
    episodes: int = 20
    # The init state the demonstrations start from. lerobot-eval runs episode i from init state i,
    # so demonstrations from 25 on leave the scenes of a 20-episode evaluation unseen.
    first_init_state: int = 0
    # Folder the <task name>_demo.hdf5 files are written to.
    output: Path = Path("outputs/libero_demos")
    # Camera image size (square); LIBERO's own files are recorded at 128.
    image_size: int = 128
    # Step budget of one demonstration after the settling steps (LIBERO's evaluation: 280 for libero_object).
    max_steps: int = 280
    # Seeds the expert's imprecision; demo i of task t draws from (seed, t, i).
    seed: int = 0

    def __post_init__(self) -> None:
        if self.suite not in SUITES:
            raise ConfigError(f"--suite must be one of {', '.join(SUITES)} (pick-and-place suites), got {self.suite}")
        if self.episodes < 1 or self.image_size < 16 or self.max_steps < 1 or self.first_init_state < 0:
            raise ConfigError("--episodes and --max_steps must be >= 1, --image_size >= 16, --first_init_state >= 0")


SUITES = ("libero_object", "libero_spatial")


@dataclass
class Recording:
    """One demonstration's per-step records, in LIBERO's hdf5 names."""

    steps: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def add(self, observation: dict, action: np.ndarray, state: np.ndarray) -> None:
        from robosuite.utils.transform_utils import quat2axisangle  # LIBERO's own convention (angle in [0, 2 pi))

        ee_pos = np.asarray(observation["robot0_eef_pos"], dtype=np.float64)
        ee_ori = quat2axisangle(np.asarray(observation["robot0_eef_quat"], dtype=np.float64))
        gripper = np.asarray(observation["robot0_gripper_qpos"], dtype=np.float64)
        values = {
            "obs/agentview_rgb": observation["agentview_image"],
            "obs/eye_in_hand_rgb": observation["robot0_eye_in_hand_image"],
            "obs/ee_states": np.concatenate([ee_pos, ee_ori]),
            "obs/ee_pos": ee_pos,
            "obs/ee_ori": ee_ori,
            "obs/gripper_states": gripper,
            "obs/joint_states": np.asarray(observation["robot0_joint_pos"], dtype=np.float64),
            "actions": np.asarray(action, dtype=np.float64),
            "states": state,
            "robot_states": np.concatenate([gripper, ee_pos, observation["robot0_eef_quat"]]),
        }
        for key, value in values.items():
            self.steps.setdefault(key, []).append(value)

    def __len__(self) -> int:
        return len(self.steps.get("actions", []))


@dataclass
class Outcome:
    solved: bool
    steps: int
    phase: int
    """The expert's phase when the episode ended (``PickPlaceExpert.phases`` index; its length: done)."""


def settle(env, init_state: np.ndarray) -> dict:
    """Reset to ``init_state`` and let the scene settle as LIBERO's evaluation does; the observation."""
    env.reset()
    observation = env.set_init_state(init_state)
    for _ in range(WAIT_STEPS):
        observation, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, GRIPPER_OPEN]))
    return observation


def demonstrate(
    env, init_state: np.ndarray, rng: np.random.Generator, max_steps: int,
    on_step: Callable[[dict, np.ndarray, np.ndarray], None] | None = None,
) -> Outcome:  # fmt: skip
    """One expert episode from ``init_state``, until LIBERO reports success or ``max_steps``.

    ``on_step(observation, action, sim_state)`` sees every step, the observation and state
    before the action (a recording); the settling steps are not shown.
    """
    observation = settle(env, init_state)
    expert = PickPlaceExpert(env, rng)
    for step in range(max_steps):
        action = expert.act(observation)
        if action is None:
            return Outcome(False, step, expert.phase)
        if on_step is not None:
            on_step(observation, action, env.get_sim_state())
        observation, *_ = env.step(action)
        if env.check_success():
            return Outcome(True, step + 1, expert.phase)
    return Outcome(False, max_steps, expert.phase)


def _write_demo(handle: h5py.File, index: int, recording: Recording, model_xml: str) -> None:
    group = handle["data"].create_group(f"demo_{index}")
    for key, values in recording.steps.items():
        array = np.stack(values)
        if array.dtype == np.uint8:
            group.create_dataset(key, data=array, compression="gzip", compression_opts=9, chunks=(1, *array.shape[1:]))
        else:
            group.create_dataset(key, data=array)
    done = np.zeros(len(recording), dtype=np.uint8)
    done[-1] = 1
    group.create_dataset("rewards", data=done)
    group.create_dataset("dones", data=done)
    group.attrs["num_samples"] = len(recording)
    group.attrs["model_file"] = model_xml
    group.attrs["init_state"] = group["states"][0]  # where the recorded actions start (after settling)
    data = handle["data"]
    data.attrs["num_demos"] = int(data.attrs.get("num_demos", 0)) + 1
    data.attrs["total"] = int(data.attrs.get("total", 0)) + len(recording)


def _file_attributes(env, bddl_file: Path, image_size: int) -> dict:
    """The ``data`` attributes LIBERO's demonstration files carry."""
    problem = {"problem_name": env.problem_name, "domain_name": env.domain_name,
               "language_instruction": env.language_instruction}  # fmt: skip
    package = Path(find_spec("libero").submodule_search_locations[0]).parent
    env_kwargs = {"robots": ["Panda"], "controller_configs": env.env.robots[0].controller_config,
                  "camera_names": ["agentview", "robot0_eye_in_hand"], "camera_heights": image_size,
                  "camera_widths": image_size, "control_freq": 20, "has_renderer": False,
                  "has_offscreen_renderer": True, "use_camera_obs": True}  # fmt: skip
    env_args = {"type": 1, "env_name": type(env.env).__name__, "problem_name": env.problem_name,
                "bddl_file": str(bddl_file), "env_kwargs": env_kwargs}  # fmt: skip
    return {
        "env_name": type(env.env).__name__,
        "problem_info": json.dumps(problem),
        "macros_image_convention": "opengl",
        "bddl_file_name": str(bddl_file.relative_to(package)) if bddl_file.is_relative_to(package) else str(bddl_file),
        "bddl_file_content": bddl_file.read_text(),
        "env_args": json.dumps(env_args, default=str),
    }


@dataclass
class TaskEnv:
    """One LIBERO task's env, ready for ``demonstrate``, with the suite's init states for it."""

    task: object
    env: object
    init_states: np.ndarray
    bddl_file: Path


def make_task_env(suite_name: str, task_id: int, image_size: int | None, seed: int) -> TaskEnv:
    """The task's LIBERO env with two ``image_size`` cameras, or none (``None``: physics only,
    about ten times faster on a CPU, for measuring success)."""
    from lerobot.envs.libero import get_task_init_states
    from libero.libero import benchmark, get_libero_path
    from libero.libero.envs import OffScreenRenderEnv

    ensure_libero_init_states()
    suite = benchmark.get_benchmark_dict()[suite_name]()
    task = suite.get_task(task_id)
    bddl_file = Path(get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file
    cameras = (dict(camera_heights=image_size, camera_widths=image_size) if image_size is not None
               else dict(use_camera_obs=False, has_offscreen_renderer=False))  # fmt: skip
    env = OffScreenRenderEnv(bddl_file_name=str(bddl_file), **cameras)
    env.seed(seed)
    env.reset()
    return TaskEnv(task, env, get_task_init_states(suite, task_id), bddl_file)


def collect_task(config: LiberoDemosConfig, task_id: int, progress: tqdm) -> dict:
    """Demonstrations of one task into ``<task name>_demo.hdf5``; returns its counts."""
    from lerobot.envs.libero import get_task_init_states
    from libero.libero import benchmark

    suite = benchmark.get_benchmark_dict()[config.suite]()
    task = suite.get_task(task_id)
    final = config.output / f"{task.name}_demo.hdf5"
    partial = final.with_name(final.name + ".partial")
    report = {"task_id": task_id, "task": task.language, "file": str(final), "attempts": 0, "demos": 0}
    if final.is_file():
        with h5py.File(final, "r") as handle:
            attributes = handle["data"].attrs
            first = int(attributes.get("first_init_state", config.first_init_state))
            report.update(demos=int(attributes["num_demos"]), attempts=int(attributes["attempts"]))
        # A finished file of another request would be reused silently: refuse it, naming it. Fewer
        # demos than asked is that request only if the file ran out of init states.
        if (
            first != config.first_init_state
            or report["demos"] > config.episodes
            or (
                report["demos"] < config.episodes
                and first + report["attempts"] < len(get_task_init_states(suite, task_id))
            )
        ):
            raise ConfigError(f"{final} holds {report['demos']} demos from init state {first}, not "
                              f"--episodes={config.episodes} from --first_init_state={config.first_init_state}: "
                              "rerun with those, or delete the file")  # fmt: skip
        progress.update(report["demos"])
        return report | {"reused": True}
    task_env = make_task_env(config.suite, task_id, config.image_size, config.seed)
    env, init_states = task_env.env, task_env.init_states
    config.output.mkdir(parents=True, exist_ok=True)
    with h5py.File(partial, "a") as handle:
        data = handle.require_group("data")
        if "env_name" not in data.attrs:
            data.attrs.update(_file_attributes(env, task_env.bddl_file, config.image_size))
        first = int(data.attrs.setdefault("first_init_state", config.first_init_state))
        if first != config.first_init_state:
            raise ConfigError(f"{partial} was started from init state {first}, not --first_init_state="
                              f"{config.first_init_state}: rerun with that, or delete the file")  # fmt: skip
        done = int(data.attrs.get("num_demos", 0))
        attempts = int(data.attrs.get("attempts", done))
        progress.update(done)
        while done < config.episodes and config.first_init_state + attempts < len(init_states):
            state = config.first_init_state + attempts
            rng = np.random.default_rng([config.seed, task_id, state])
            recording = Recording()
            outcome = demonstrate(env, init_states[state], rng, config.max_steps, on_step=recording.add)
            attempts += 1
            if outcome.solved:
                _write_demo(handle, done, recording, env.sim.model.get_xml())
                done += 1
                progress.update(1)
            data.attrs["attempts"] = attempts
            handle.flush()
    env.close()
    report.update(attempts=attempts, demos=done)
    if done < config.episodes:
        logging.warning("%s: %d of %d init states demonstrated (%d wanted)", task.name, done, attempts, config.episodes)
    partial.replace(final)
    return report


def collect(config: LiberoDemosConfig) -> list[dict]:
    """Every requested task's demonstrations; returns per-task counts (also written to report.json)."""
    from libero.libero import benchmark

    ensure_libero_init_states()
    suite = benchmark.get_benchmark_dict()[config.suite]()
    task_ids = config.task_ids or list(range(suite.n_tasks))
    unknown = [t for t in task_ids if not 0 <= t < suite.n_tasks]
    if unknown:
        raise ConfigError(f"--task_ids {unknown} are not in {config.suite} (0..{suite.n_tasks - 1})")
    with tqdm(total=config.episodes * len(task_ids), desc=f"{config.suite} demos", unit="demo") as progress:
        reports = [collect_task(config, task_id, progress) for task_id in task_ids]
    (config.output / "report.json").write_text(json.dumps(reports, indent=1))
    for report in reports:
        print(f"task {report['task_id']} ({report['task']}): {report['demos']} demos, {report['attempts']} init states")
    return reports
