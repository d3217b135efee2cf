"""A scripted non-expert operator for the tabletop sim: it watches the scene and talks.

It reads the sim state, plans the task as a few sub-goals (a point to reach, a gripper
command) and each step says one natural-language supervision towards the current sub-goal,
drawn from the vocabulary's phrasings (exact, vague, synonyms). Now and then it misjudges the
distance by one granularity and corrects itself on a later step, like a person would. It says
``done`` when the task succeeds.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.data.episodes import DONE
from lerobot_clip_rt.data.session import run_episode
from lerobot_clip_rt.data.translate import OfflineTranslator
from lerobot_clip_rt.envs.scene import (
    BIN_LID_HALF,
    DIE_HALF,
    LID_HALF,
    SCOOP_TRAY_CENTRE,
    SCOOP_TRAY_HALF,
    TISSUE_HALF,
)
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.envs.tasks import KIND_OF, REST_HEIGHT
from lerobot_clip_rt.vocabulary import (
    CLOSE_PRIMITIVE,
    OPEN_PRIMITIVE,
    POSITION_STEPS_M,
    ROTATION_STEPS_DEG,
    MotionVocabulary,
    sample_paraphrase,
)

TOLERANCE_M = 0.006
TURN_TOLERANCE_RAD = np.radians(10)
GRIPPER_ROTATION_DIM = 6
"""Index of the gripper rotation in the 8D action (its primitives are ids 48-55)."""
SAFE_HEIGHT = 0.15


@dataclass
class Reach:
    """Bring the tool centre point to ``target()`` (computed when the sub-goal starts)."""

    target: Callable[[], np.ndarray]
    careful: bool = False
    """The operator's misjudgements fall short and never overshoot (moving in on a cup from the side,
    an overshoot would push it away)."""


@dataclass
class Gripper:
    open: bool


@dataclass
class Turn:
    """Rotate by ``remaining()`` radians (measured afresh each step): the gripper about its axis, or
    ``dim`` 3-5 for the arm's roll, pitch or yaw."""

    remaining: Callable[[], float]
    dim: int = GRIPPER_ROTATION_DIM


def _position(env: TabletopEnv, body: str) -> np.ndarray:
    return env.robot.body_pose(body)[0]


def _tcp_above_bottom(env: TabletopEnv, held: str) -> float:
    """How far the tool centre is above the bottom (the face, for a stamp or an eraser) of ``held``."""
    return env.robot.tcp_pose()[0][2] - _position(env, held)[2] + REST_HEIGHT[KIND_OF[held]]


def _top(env: TabletopEnv, body: str) -> float:
    return float(_position(env, body)[2] + REST_HEIGHT[KIND_OF[body]])


def _above(env: TabletopEnv, body: str, height: float) -> Reach:
    return Reach(lambda: np.array([*_position(env, body)[:2], height]))


def _lift(env: TabletopEnv) -> Reach:
    """Straight up to the safe height from wherever the tool is."""
    return Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], SAFE_HEIGHT]))


def _grasp(env: TabletopEnv, body: str) -> Iterator[Reach | Gripper]:
    """Open, come down on ``body`` from above and close on it where it stands."""
    yield Gripper(open=True)
    yield _above(env, body, SAFE_HEIGHT)
    yield Reach(lambda: np.array([*_position(env, body)[:2], _position(env, body)[2] + 0.005]))
    yield Gripper(open=False)


def _pick(env: TabletopEnv, body: str) -> Iterator[Reach | Gripper]:
    yield from _grasp(env, body)
    yield _lift(env)


def _over(env: TabletopEnv, where: str, held: str) -> np.ndarray:
    """Where the tool goes (xy) for ``held`` to be centred over ``where``: a cup held from the side
    is off the tool centre by a few centimetres."""
    return _position(env, where)[:2] + env.robot.tcp_pose()[0][:2] - _position(env, held)[:2]


def _put_down_on(env: TabletopEnv, where: str, held: str, on_top: bool = True) -> Iterator[Reach | Gripper]:
    """Carry ``held`` over ``where`` and set it down on its top (a plate), or, ``on_top=False``, on the
    table around it (a cup over a toy): lowered until its bottom is just above, then let go."""
    yield Reach(lambda: np.array([*_over(env, where, held), SAFE_HEIGHT]))

    def just_above() -> np.ndarray:
        surface = _top(env, where) if on_top else 0.0
        return np.array([*_over(env, where, held), surface + _tcp_above_bottom(env, held) + 0.008])

    yield Reach(just_above)
    yield Gripper(open=True)
    yield _lift(env)


PUSH_PASSES = 3
"""Rounds of pushing: a die that slid off the closed fingers is pushed again from where it stopped."""


def _push_legs(env: TabletopEnv, body: str, reference: str) -> Iterator[Reach | Gripper]:
    """Close the fingers into a paddle, then push along x and then along y from behind."""
    yield Gripper(open=False)
    for axis in (0, 1):
        gap = _position(env, reference)[axis] - _position(env, body)[axis]
        if abs(gap) < 0.03:
            continue
        sign = np.sign(gap)

        def behind(axis: int = axis, sign: float = sign) -> np.ndarray:
            point = _position(env, body).copy()
            point[axis] -= sign * (DIE_HALF + 0.035)
            return np.array([*point[:2], SAFE_HEIGHT])

        yield Reach(behind)
        yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], 0.015]))

        def through(axis: int = axis, sign: float = sign) -> np.ndarray:
            point = env.robot.tcp_pose()[0].copy()
            point[axis] = _position(env, reference)[axis] - sign * (2 * DIE_HALF + 0.03)
            return point

        yield Reach(through)
        yield _lift(env)


ROLL_DIM = 3
"""Index of the arm's roll in the 8D action; positive tips the tool to the left."""
SIDE_REACH_M = 0.1
"""How far beside a body the level tool comes down before moving in on it."""
SIDE_CLEARANCE_M = 0.45
"""How far the level gripper and wrist reach back along the table from the body they grasp."""
SIDE_STRIP_HALF_WIDTH_M = 0.08
"""Half the width of the strip they sweep: the gripper housing is 5 cm either side of the tool, and
a cup is 3 cm across the middle."""
WRIST_TURN_JOINT = 5
"""Index of the arm joint that turns the gripper (positive gripper rotation turns it positive)."""


def _roll(env: TabletopEnv) -> float:
    """The tool's roll from pointing down (positive: tipped to the left, towards pointing at +y)."""
    approach = env.robot.tcp_pose()[1][:, 2]  # (0, 0, -1) at home; rolled by r: (0, sin r, -cos r)
    return float(np.arctan2(approach[1], -approach[2]))


def _onto_axis(angle: float) -> float:
    """A turn onto an axis, either of whose directions will do: ``angle`` or the one a half turn
    from it, whichever is smaller."""
    return (angle + np.pi / 2) % np.pi - np.pi / 2


def _turn_about_tool(env: TabletopEnv, current: np.ndarray, wanted: np.ndarray) -> float:
    """Gripper rotation (right-handed about the tool axis) that turns direction ``current`` onto
    ``wanted``, both seen along the tool axis."""
    axis = env.robot.tcp_pose()[1][:, 2]
    return float(np.arctan2(axis @ np.cross(current, wanted), current @ wanted))


def _side_of_approach(env: TabletopEnv, body: str) -> float:
    """+1 to come at ``body`` pointing left (+y), -1 pointing right: the side whose strip of table
    under the level gripper and wrist is clear, else the one whose nearest object is farthest; the
    side towards the table's middle when both are clear."""
    centre = _position(env, body)

    def clearance(side: float) -> float:
        """How far back the nearest object in the strip on that side is."""
        distances = []
        for other in env.episode.colors:
            position = _position(env, other)
            behind = -side * (position[1] - centre[1])
            if other != body and abs(position[0] - centre[0]) < SIDE_STRIP_HALF_WIDTH_M and behind > 0:
                distances.append(behind)
        return min(distances, default=np.inf)

    inward = 1.0 if centre[1] >= 0 else -1.0
    return inward if clearance(inward) >= min(clearance(-inward), SIDE_CLEARANCE_M) else -inward


def _side_grasp(env: TabletopEnv, body: str) -> Iterator[Reach | Gripper | Turn]:
    """Roll the tool level, pointing at ``body`` from its clear side (``_side_of_approach``), turn the
    fingers to open along x, come down beside it, move in at its middle height and close: the grasp
    that lets a gripper rotation turn a cup over."""
    side = _side_of_approach(env, body)

    def fingers_along_x() -> float:
        return _onto_axis(_turn_about_tool(env, env.robot.tcp_pose()[1][:, 0], np.array([1.0, 0.0, 0.0])))

    def beside(along: float, height: float | None = None) -> np.ndarray:
        point = _position(env, body) + np.array([0.0, side * along, 0.0])
        return point if height is None else np.array([*point[:2], height])

    yield Gripper(open=True)
    yield Turn(lambda: side * np.pi / 2 - _roll(env), dim=ROLL_DIM)
    yield Turn(fingers_along_x)
    yield Reach(lambda: beside(-SIDE_REACH_M, SAFE_HEIGHT))
    yield Reach(lambda: beside(-SIDE_REACH_M))
    yield Reach(lambda: beside(0.02), careful=True)  # the body's middle between the pads, 2 cm short of the tips
    yield Gripper(open=False)


def _grasp_and_turn_over(env: TabletopEnv, cup: str) -> Iterator[Reach | Gripper | Turn]:
    """Grasp the cup from the side, lift it and turn it over by rotating the gripper half a turn."""
    yield from _side_grasp(env, cup)
    yield _lift(env)
    wanted = np.array([0.0, 0.0, 1.0 if env.episode.progress["upside_down"] else -1.0])

    def rest_of_half_turn() -> float:
        angle = _turn_about_tool(env, env.robot.body_pose(cup)[1][:, 2], wanted)
        if abs(angle) < np.radians(150):
            return angle
        # Either way round: the one that turns the wrist back from its joint limit.
        return float(-np.sign(env.joints()[WRIST_TURN_JOINT]) * abs(angle))

    yield Turn(rest_of_half_turn)


def _flip(env: TabletopEnv, cup: str) -> Iterator[Reach | Gripper | Turn]:
    """Turn the cup over and lay it down where it is."""
    yield from _grasp_and_turn_over(env, cup)
    yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], _tcp_above_bottom(env, cup) + 0.008]))
    yield Gripper(open=True)


def _slide_to(env: TabletopEnv, body: str, reference: str) -> Iterator[Reach | Gripper]:
    """Grasp at table height, slide it to 6 cm short of the reference, let go."""
    yield from _grasp(env, body)

    def short_of_reference(keep_y: bool) -> np.ndarray:
        tcp = env.robot.tcp_pose()[0]
        gap = _position(env, reference)[0] - _position(env, body)[0]
        x = _position(env, reference)[0] - np.copysign(0.06, gap)
        return np.array([x, tcp[1] if keep_y else _position(env, reference)[1], tcp[2]])

    # Along x first, then along y 6 cm off the reference: the fingers, which stick out along y,
    # then pass it instead of pushing it away.
    yield Reach(lambda: short_of_reference(keep_y=True))
    yield Reach(lambda: short_of_reference(keep_y=False))
    yield Gripper(open=True)
    yield _lift(env)


def _turn_across(env: TabletopEnv, sheet: str) -> float:
    """Gripper rotation that brings the fingers' opening axis onto the sheet's thin axis (either way)."""
    opening, thin = env.robot.tcp_pose()[1][:2, 0], env.robot.body_pose(sheet)[1][:2, 0]
    angle = float(np.arctan2(opening[0] * thin[1] - opening[1] * thin[0], opening @ thin))
    return -_onto_axis(angle)  # positive gripper rotation turns the tool clockwise seen from above


def _pull_out(env: TabletopEnv, sheet: str) -> Iterator[Reach | Gripper | Turn]:
    yield Gripper(open=True)
    yield Turn(lambda: _turn_across(env, sheet))
    yield _above(env, sheet, SAFE_HEIGHT)
    yield Reach(lambda: np.array([*_position(env, sheet)[:2], _position(env, sheet)[2] + TISSUE_HALF[2] - 0.035]))
    yield Gripper(open=False)
    yield Reach(lambda: env.robot.tcp_pose()[0] + np.array([0, 0, 0.12]))


def _close_lid(env: TabletopEnv, lid: str) -> Iterator[Reach | Gripper]:
    """Close the fingers into a paddle, come down behind the open lid and push it past upright."""
    hinge, rotation = env.robot.body_pose(lid)
    top_edge = hinge + rotation @ np.array([-2 * LID_HALF[0], 0, 0])
    away = env.robot.heading(env.episode.target)  # from the lid's front to its hinge
    behind = top_edge + 0.06 * away
    yield Gripper(open=False)
    yield Reach(lambda: np.array([*behind[:2], top_edge[2] + 0.06]))
    yield Reach(lambda: np.array([*behind[:2], hinge[2] + 0.1]))
    yield Reach(lambda: np.array([*(hinge - 0.12 * away)[:2], hinge[2] + 0.1]))


def _pull_back_and_let_go(env: TabletopEnv, car: str) -> Iterator[Reach | Gripper]:
    yield from _grasp(env, car)
    yield Reach(lambda: env.robot.tcp_pose()[0] - 0.08 * env.robot.heading(car))
    yield Gripper(open=True)
    yield _lift(env)


def _press_to_open(env: TabletopEnv, lid: str) -> Iterator[Reach | Gripper]:
    """Press the lid's front half down with the closed fingers, then lift the arm clear."""
    hinge, rotation = env.robot.body_pose(lid)
    front = hinge + rotation @ np.array([-1.4 * BIN_LID_HALF[0], 0, 2 * BIN_LID_HALF[2]])
    yield Gripper(open=False)
    yield Reach(lambda: np.array([*front[:2], front[2] + 0.06]))
    yield Reach(lambda: front - np.array([0, 0, 0.005]))  # the lid gives 6 mm there
    yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], front[2] + 0.15]))


def _stamp_spot(env: TabletopEnv) -> np.ndarray:
    """Where the stamp task asks for a print: on the plate, at the midpoint, or 7 cm beside the object
    on the side farthest from the other objects."""
    progress, reference = env.episode.progress, _position(env, env.episode.reference)[:2]
    if progress["mode"] == "on":
        return reference
    if progress["mode"] == "between":
        return (reference + _position(env, progress["other"])[:2]) / 2
    others = [_position(env, b)[:2] for b in env.episode.colors if b not in (env.episode.reference, "stamp")]
    sides = [reference + 0.07 * np.array(d) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    return max(sides, key=lambda spot: min((np.linalg.norm(spot - o) for o in others), default=1.0))


def _stamp(env: TabletopEnv) -> Iterator[Reach | Gripper]:
    """Pick the stamp up, bring it over the spot, press its face onto the surface there, lift."""
    yield from _pick(env, "stamp")
    yield Reach(lambda: np.array([*_stamp_spot(env), SAFE_HEIGHT]))

    def pressed() -> np.ndarray:
        spot = _stamp_spot(env)
        surface = env.task.surface_height(env.robot, env.episode, spot)
        return np.array([*spot, surface + _tcp_above_bottom(env, "stamp") - 0.002])

    yield Reach(pressed)
    yield _lift(env)


PITCH_DIM = 4
"""Index of the arm's pitch in the 8D action; positive tilts the tool down (forward goes down)."""


def _pour(env: TabletopEnv) -> Iterator[Reach | Turn]:
    """Bring the held scoop where tilting it down 90 degrees puts its open end 6 cm over the bowl, tilt."""
    tilt = Rotation.from_euler("y", 90, degrees=True)

    def before_tilting() -> np.ndarray:
        position, rotation = env.robot.body_pose("scoop")
        lip = position + rotation @ (np.array(SCOOP_TRAY_CENTRE) + np.array([SCOOP_TRAY_HALF[0], 0, 0.0]))
        after = tilt.apply(lip - env.robot.tcp_pose()[0])
        rim = _top(env, "bowl")
        return np.array([*(_position(env, "bowl")[:2] - after[:2]), rim + 0.06 - after[2]])

    yield Reach(before_tilting)
    yield Turn(lambda: np.pi / 2 - _pitch(env), dim=PITCH_DIM)


def _pitch(env: TabletopEnv) -> float:
    """The tool's tilt from pointing down (positive: tilted down, forward going down)."""
    approach = env.robot.tcp_pose()[1][:, 2]  # (0, 0, -1) at home; tilted down by t: (-sin t, 0, -cos t)
    return float(np.arctan2(-approach[0], -approach[2]))


def _open_door(env: TabletopEnv) -> Iterator[Reach | Gripper | Turn]:
    """Tilt the arm up to face the door, come to the handle from the front, grasp it and pull it to
    where the handle is with the door 55 degrees open."""
    task = env.task
    yield Gripper(open=True)
    yield Turn(lambda: -np.pi / 2 - _pitch(env), dim=PITCH_DIM)
    yield Reach(lambda: task.handle(env.robot) - np.array([0.08, 0, 0]))
    yield Reach(lambda: task.handle(env.robot))
    yield Gripper(open=False)
    yield Reach(lambda: task.handle(env.robot, door_angle=np.radians(55)))


def _draw_line(env: TabletopEnv) -> Iterator[Reach | Gripper]:
    """Bring the held marker over the line's start, put its tip on the board, move to the end, lift."""
    progress, board = env.episode.progress, _position(env, "whiteboard")[:2]
    if progress["mode"] in ("vertically", "horizontally"):
        half = np.array([0.05, 0.0] if progress["mode"] == "vertically" else [0.0, 0.06])
        start, end = board - half, board + half
    else:
        (start, _), (end, _) = progress["shapes"].values()
    tip_offset = env.task.TIP_BELOW_TCP  # the tool points down: the tip is this far below the tcp
    yield Reach(lambda: np.array([*start, SAFE_HEIGHT + 0.05]))
    yield Reach(lambda: np.array([*start, env.task.board_top(env.robot) + tip_offset - 0.002]))
    yield Reach(lambda: np.array([*end, env.robot.tcp_pose()[0][2]]))
    yield _lift(env)


def _erase(env: TabletopEnv) -> Iterator[Reach | Gripper]:
    """Pick the eraser up, put it on the board at one end of the doodle and wipe along it to the other."""
    yield from _pick(env, "eraser")
    progress = env.episode.progress

    def remaining() -> np.ndarray:
        return progress["dots"][~progress["erased"]] if not progress["erased"].all() else progress["dots"]

    def end_of_doodle(first: bool) -> np.ndarray:
        dots = remaining()
        y = dots[:, 1].min() - 0.02 if first else dots[:, 1].max() + 0.02
        return np.array([(dots[:, 0].min() + dots[:, 0].max()) / 2, y])

    def on_board(xy: np.ndarray) -> np.ndarray:
        return np.array([*xy, _top(env, "whiteboard") + _tcp_above_bottom(env, "eraser") - 0.002])

    yield Reach(lambda: np.array([*end_of_doodle(first=True), SAFE_HEIGHT]))
    yield Reach(lambda: on_board(end_of_doodle(first=True)))
    yield Reach(lambda: on_board(end_of_doodle(first=False)))
    yield _lift(env)


def plan(env: TabletopEnv) -> Iterator[Reach | Gripper | Turn]:
    """Sub-goals for the current episode's task."""
    episode, task = env.episode, env.task.name
    target, reference = episode.target, episode.reference
    if task == "point":
        yield Reach(lambda: np.array([*_position(env, target)[:2], _top(env, target) + 0.04]))
    elif task == "pick":
        yield from _pick(env, target)
    elif task == "place":
        yield from _put_down_on(env, reference, target)
    elif task == "move":
        yield from _pick(env, target)
        yield from _put_down_on(env, reference, target)
    elif task == "push":
        for _ in range(PUSH_PASSES):
            yield from _push_legs(env, target, reference)
    elif task == "knock_over":
        yield Gripper(open=False)
        yield Reach(lambda: _position(env, target) + np.array([-0.075, 0, SAFE_HEIGHT]))
        yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], _top(env, target) - 0.025]))
        yield Reach(lambda: env.robot.tcp_pose()[0] + np.array([0.15, 0, 0]))
    elif task == "slide":
        yield from _slide_to(env, target, reference)
    elif task == "pull":
        yield from _pull_out(env, target)
    elif task == "close_laptop":
        yield from _close_lid(env, "laptop_lid")
    elif task == "play_car":
        yield from _pull_back_and_let_go(env, target)
    elif task == "open_trashcan":
        yield from _press_to_open(env, "trash_bin_lid")
    elif task == "pour":
        yield from _pour(env)
    elif task == "open_cabinet":
        yield from _open_door(env)
    elif task == "draw_line":
        yield from _draw_line(env)
    elif task == "erase_whiteboard":
        yield from _erase(env)
    elif task == "stamp":
        yield from _stamp(env)
    elif task == "flip":
        yield from _flip(env, target)
    elif task == "hide":
        if episode.progress["upside_down"]:
            yield from _pick(env, target)
        else:
            yield from _grasp_and_turn_over(env, target)
        yield from _put_down_on(env, reference, target, on_top=False)
    else:
        raise ValueError(f"no script for task '{task}'")


class ScriptedOperator:
    """Issues supervision text for ``env`` until its task succeeds, then ``done``."""

    def __init__(self, rng: random.Random, misjudge_probability: float = 0.15):
        self.rng = rng
        self.misjudge_probability = misjudge_probability
        self._plan: Iterator[Reach | Gripper | Turn] | None = None
        self._goal: Reach | Gripper | Turn | None = None
        self._target: np.ndarray | None = None

    def reset(self, env: TabletopEnv) -> None:
        self._plan = plan(env)
        self._goal = None

    def feedback(self, message: str) -> None:
        """What the system told the operator (clipping, refused text); the script needs none."""

    def next_supervision(self, env: TabletopEnv) -> str:
        if env.task.success(env.robot, env.episode):
            return DONE
        while True:
            if self._goal is None:
                self._goal = next(self._plan, None)
                if self._goal is None:
                    return DONE
                self._target = self._goal.target() if isinstance(self._goal, Reach) else None
            if isinstance(self._goal, Gripper):
                goal, self._goal = self._goal, None
                if goal.open != env.robot.gripper_open:
                    return sample_paraphrase(OPEN_PRIMITIVE if goal.open else CLOSE_PRIMITIVE, self.rng)
                continue
            if isinstance(self._goal, Turn):
                remaining = self._goal.remaining()
                if abs(remaining) < TURN_TOLERANCE_RAD:
                    self._goal = None
                    continue
                return self._say_turn(remaining, self._goal.dim)
            error = self._target - env.robot.tcp_pose()[0]
            if np.abs(error).max() < TOLERANCE_M:
                self._goal = None
                continue
            return self._say_move(error, self._goal.careful)

    def _say_turn(self, remaining: float, dim: int) -> str:
        """The largest rotation of the table about ``dim`` that does not overshoot by more than 2.5 degrees."""
        degrees = np.degrees(abs(remaining))
        granularity = max([i for i, step in enumerate(ROTATION_STEPS_DEG) if step <= degrees + 2.5] or [0])
        offset = 4 + granularity if remaining > 0 else 3 - granularity
        return sample_paraphrase(dim * 8 + offset, self.rng)

    def _say_move(self, error: np.ndarray, careful: bool) -> str:
        axis = int(np.argmax(np.abs(error)))
        distance = abs(error[axis])
        granularity = max([i for i, step in enumerate(POSITION_STEPS_M) if step <= distance + 0.004] or [0])
        if self.rng.random() < self.misjudge_probability:
            # Misjudged by one granularity, but never overshooting downwards onto the table.
            wrong = granularity + self.rng.choice([-1, 1])
            short_only = careful or (axis == 2 and error[axis] < 0)
            granularity = min(3, max(0, min(wrong, granularity) if short_only else wrong))
        offset = 4 + granularity if error[axis] > 0 else 3 - granularity
        return sample_paraphrase(axis * 8 + offset, self.rng)


@dataclass
class ScriptedFrames:
    """In-memory scripted demos: per frame the image before the step, instruction, words, primitive."""

    images: list[np.ndarray] = field(default_factory=list)
    instructions: list[str] = field(default_factory=list)
    supervisions: list[str] = field(default_factory=list)
    motion_ids: list[int] = field(default_factory=list)
    demos: list[int] = field(default_factory=list)
    """Index of the demo each frame belongs to (demos are collected in seed order)."""

    def first(self, demos: int) -> ScriptedFrames:
        """The frames of the first ``demos`` demos."""
        count = sum(1 for demo in self.demos if demo < demos)
        return ScriptedFrames(*(getattr(self, name)[:count] for name in self.__dataclass_fields__))


@dataclass
class _FrameRecorder:
    """A ``StepRecorder`` that appends each executed step of one demo to ``frames``."""

    frames: ScriptedFrames
    demo: int
    vocabulary: MotionVocabulary

    def write_step(self, *, image: np.ndarray, instruction: str, supervision: str, action: np.ndarray,
                   **_: object) -> None:  # fmt: skip
        self.frames.images.append(image)
        self.frames.instructions.append(instruction)
        self.frames.supervisions.append(supervision)
        self.frames.motion_ids.append(int(self.vocabulary.match_actions(action[None])[0]))
        self.frames.demos.append(self.demo)


def scripted_frames(env: TabletopEnv, demos: int, first_seed: int) -> ScriptedFrames:
    """The scripted operator's demos on seeds ``first_seed + i``, without writing anything.

    The episodes run through ``run_episode`` as in ``clip-rt-teleop``; each frame's primitive is
    that of the executed step (after workspace clipping). For studies and tests that need
    frames in memory rather than a recorded dataset.
    """
    translator, vocabulary, frames = OfflineTranslator(), MotionVocabulary.default(), ScriptedFrames()
    for demo in range(demos):
        env.reset(seed=first_seed + demo)
        operator = ScriptedOperator(random.Random(first_seed + demo))
        operator.reset(env)
        recorder = _FrameRecorder(frames, demo, vocabulary)
        run_episode(env, lambda _, operator=operator: operator.next_supervision(env), translator, recorder,
                    operator.feedback, env.episode_length)  # fmt: skip
    return frames
