"""The scripted operator's building blocks: sub-goals and the motions tasks share.

A task's ``plan`` (``lerobot_clip_rt.envs.tasks``) is a sequence of sub-goals: ``Reach`` a point
(computed when the operator gets to it), set the ``Gripper``, or ``Turn`` about an axis. The
motions here (grasp from above, pick up, put down, the side grasp that turns a cup over) are the
ones several tasks use; ``lerobot_clip_rt.data.operator`` turns the sub-goals into words.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lerobot_clip_rt.envs.tasks.base import KIND_OF, REST_HEIGHT

if TYPE_CHECKING:
    from lerobot_clip_rt.envs.tabletop import TabletopEnv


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


SubGoal = Reach | Gripper | Turn
"""One step of a task's plan."""


def body_position(env: TabletopEnv, body: str) -> np.ndarray:
    return env.robot.body_pose(body)[0]


def tcp_above_bottom(env: TabletopEnv, held: str) -> float:
    """How far the tool centre is above the bottom (the face, for a stamp or an eraser) of ``held``."""
    return env.robot.tcp_pose()[0][2] - body_position(env, held)[2] + REST_HEIGHT[KIND_OF[held]]


def top_of(env: TabletopEnv, body: str) -> float:
    return float(body_position(env, body)[2] + REST_HEIGHT[KIND_OF[body]])


def above(env: TabletopEnv, body: str, height: float) -> Reach:
    return Reach(lambda: np.array([*body_position(env, body)[:2], height]))


def lift(env: TabletopEnv) -> Reach:
    """Straight up to the safe height from wherever the tool is."""
    return Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], SAFE_HEIGHT]))


def grasp(env: TabletopEnv, body: str) -> Iterator[Reach | Gripper]:
    """Open, come down on ``body`` from above and close on it where it stands."""
    yield Gripper(open=True)
    yield above(env, body, SAFE_HEIGHT)
    yield Reach(lambda: np.array([*body_position(env, body)[:2], body_position(env, body)[2] + 0.005]))
    yield Gripper(open=False)


def pick_up(env: TabletopEnv, body: str) -> Iterator[Reach | Gripper]:
    yield from grasp(env, body)
    yield lift(env)


def _over(env: TabletopEnv, where: str, held: str) -> np.ndarray:
    """Where the tool goes (xy) for ``held`` to be centred over ``where``: a cup held from the side
    is off the tool centre by a few centimetres."""
    return body_position(env, where)[:2] + env.robot.tcp_pose()[0][:2] - body_position(env, held)[:2]


def put_down_on(env: TabletopEnv, where: str, held: str, on_top: bool = True) -> Iterator[Reach | Gripper]:
    """Carry ``held`` over ``where`` and set it down on its top (a plate), or, ``on_top=False``, on the
    table around it (a cup over a toy): lowered until its bottom is just above, then let go."""
    yield Reach(lambda: np.array([*_over(env, where, held), SAFE_HEIGHT]))

    def just_above() -> np.ndarray:
        surface = top_of(env, where) if on_top else 0.0
        return np.array([*_over(env, where, held), surface + tcp_above_bottom(env, held) + 0.008])

    yield Reach(just_above)
    yield Gripper(open=True)
    yield lift(env)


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


def tool_roll(env: TabletopEnv) -> float:
    """The tool's roll from pointing down (positive: tipped to the left, towards pointing at +y)."""
    approach = env.robot.tcp_pose()[1][:, 2]  # (0, 0, -1) at home; rolled by r: (0, sin r, -cos r)
    return float(np.arctan2(approach[1], -approach[2]))


def onto_axis(angle: float) -> float:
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
    centre = body_position(env, body)

    def clearance(side: float) -> float:
        """How far back the nearest object in the strip on that side is."""
        distances = []
        for other in env.episode.colors:
            position = body_position(env, other)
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
        return onto_axis(_turn_about_tool(env, env.robot.tcp_pose()[1][:, 0], np.array([1.0, 0.0, 0.0])))

    def beside(along: float, height: float | None = None) -> np.ndarray:
        point = body_position(env, body) + np.array([0.0, side * along, 0.0])
        return point if height is None else np.array([*point[:2], height])

    yield Gripper(open=True)
    yield Turn(lambda: side * np.pi / 2 - tool_roll(env), dim=ROLL_DIM)
    yield Turn(fingers_along_x)
    yield Reach(lambda: beside(-SIDE_REACH_M, SAFE_HEIGHT))
    yield Reach(lambda: beside(-SIDE_REACH_M))
    yield Reach(lambda: beside(0.02), careful=True)  # the body's middle between the pads, 2 cm short of the tips
    yield Gripper(open=False)


def grasp_and_turn_over(env: TabletopEnv, cup: str) -> Iterator[Reach | Gripper | Turn]:
    """Grasp the cup from the side, lift it and turn it over by rotating the gripper half a turn."""
    yield from _side_grasp(env, cup)
    yield lift(env)
    wanted = np.array([0.0, 0.0, 1.0 if env.episode.progress["upside_down"] else -1.0])

    def rest_of_half_turn() -> float:
        angle = _turn_about_tool(env, env.robot.body_pose(cup)[1][:, 2], wanted)
        if abs(angle) < np.radians(150):
            return angle
        # Either way round: the one that turns the wrist back from its joint limit.
        return float(-np.sign(env.joints()[WRIST_TURN_JOINT]) * abs(angle))

    yield Turn(rest_of_half_turn)


TIP_OVER_LIFT_M = 0.05
"""How far a grasped cup is lifted before it is tipped in the hand: clear of the table once level."""


def grasp_and_tip_over(env: TabletopEnv, body: str) -> Iterator[Reach | Gripper | Turn]:
    """Grasp ``body`` from above, lift it a little, roll the tool level (towards the table's middle)
    and let go: it falls on its side (Appendix H's Knock Over: grasp, tilt, open the gripper)."""
    yield from grasp(env, body)
    yield Reach(lambda: env.robot.tcp_pose()[0] + np.array([0.0, 0.0, TIP_OVER_LIFT_M]))
    side = 1.0 if body_position(env, body)[1] < 0 else -1.0
    yield Turn(lambda: side * np.pi / 2 - tool_roll(env), dim=ROLL_DIM)
    yield Gripper(open=True)
