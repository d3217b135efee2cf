"""What every tabletop task shares: object kinds, colours and resting heights, the episode record,
the ``Task`` base class and scene placement."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lerobot_clip_rt.envs.scene import (
    BEAR_RADIUS,
    BOARD_HALF,
    BOWL_HALF_HEIGHT,
    CABINET_HALF,
    CAR_HALF,
    COVER_CUP_HALF_HEIGHT,
    CUP_HALF_HEIGHT,
    CUPS,
    DICE,
    DIE_HALF,
    ERASER_HALF,
    FINGER_OPEN,
    FOOD,
    FOOD_RADIUS,
    MARKER_HALF_LENGTH,
    PLATE_HALF_HEIGHT,
    PLATES,
    STAMP_HALF,
    TISSUE_BOX_HALF,
)

if TYPE_CHECKING:  # the tasks only call the robot they are given; no MuJoCo import for their names
    from lerobot_clip_rt.envs.robot import TabletopRobot
    from lerobot_clip_rt.envs.skills import SubGoal
    from lerobot_clip_rt.envs.tabletop import TabletopEnv

COLORS = {
    "red": (0.85, 0.12, 0.1, 1),
    "green": (0.15, 0.7, 0.2, 1),
    "blue": (0.12, 0.3, 0.9, 1),
    "yellow": (0.95, 0.85, 0.1, 1),
    "purple": (0.55, 0.2, 0.75, 1),
    "orange": (0.98, 0.5, 0.05, 1),
}
KIND_OF = {**{f"cup{i}": "cup" for i in range(CUPS)}, **{f"dice{i}": "dice" for i in range(DICE)}}
KIND_OF.update({f"plate{i}": "plate" for i in range(PLATES)})
KIND_OF.update({"tissue_box": "tissue box", "tissue": "tissue", "laptop": "laptop", "car": "car"})
KIND_OF.update({"trash_bin": "trashcan", "stamp": "stamp", "cover_cup": "plastic cup", "bear": "toy bear"})
KIND_OF.update({"marker": "marker", "whiteboard": "whiteboard", "eraser": "eraser", "scoop": "scoop", "bowl": "bowl"})
KIND_OF.update({f"food{i}": "dog food" for i in range(FOOD)})
KIND_OF["cabinet"] = "cabinet"
REST_HEIGHT = {
    "cup": CUP_HALF_HEIGHT, "dice": DIE_HALF, "plate": PLATE_HALF_HEIGHT, "tissue box": TISSUE_BOX_HALF[2],
    "car": CAR_HALF[2], "eraser": ERASER_HALF[2], "whiteboard": BOARD_HALF[2], "marker": MARKER_HALF_LENGTH,
    "stamp": STAMP_HALF[2], "bowl": BOWL_HALF_HEIGHT, "dog food": FOOD_RADIUS,
    "plastic cup": COVER_CUP_HALF_HEIGHT, "toy bear": BEAR_RADIUS, "cabinet": CABINET_HALF[2],
}  # fmt: skip
PLACEMENT_LOW, PLACEMENT_HIGH = np.array([0.35, -0.22]), np.array([0.62, 0.22])
MIN_SEPARATION = 0.11


@dataclass
class Episode:
    """What one reset drew, and what the success checks track along the way."""

    instruction: str
    target: str
    reference: str | None = None
    colors: dict[str, str] = field(default_factory=dict)
    lifted: bool = False
    """The target was carried higher than 8 cm."""
    grasped: bool = False
    """The target was held at some step."""
    peak_lift: float = 0.0
    """How far above its resting height the target was carried (m)."""
    progress: dict = field(default_factory=dict)
    """What a task keeps track of between steps (``Task.after_step``)."""

    def describe(self, body: str) -> str:
        return f"{self.colors[body]} {KIND_OF[body]}"


class Task:
    """Base: draws a scene; subclasses phrase the instruction, judge success and plan the scripted
    operator's sub-goals."""

    name: str
    max_steps: int
    objects: tuple[str, ...]
    """Kinds on the table: the target first, then the reference, then distractors."""
    needed: int = 1
    """How many of ``objects`` the task itself uses (the rest are distractors)."""
    any_object_is_target: bool = False
    """Every object the scene holds would do as the target (point, pick), so the same scene can
    be phrased naming any one of them (``name_object``)."""

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        """Draw a scene; ``distractors`` caps the extra objects (None: the task's default)."""
        bodies = self._draw_bodies(rng)
        if distractors is not None:
            bodies = bodies[: self.needed + distractors]
        for body in KIND_OF:
            robot.set_in_scene(body, body in bodies)
        colors = dict(zip(bodies, rng.choice(list(COLORS), size=len(bodies), replace=False), strict=True))
        for body, color in colors.items():
            robot.set_color(body, COLORS[color])
        placed = dict(zip(bodies, placements(rng, len(bodies)), strict=True))
        for body, xy in placed.items():
            robot.set_body_pose(body, np.array([*xy, REST_HEIGHT[KIND_OF[body]] + 0.001]))
        episode = Episode(instruction="", target=bodies[0], reference=bodies[1] if len(bodies) > 1 else None)
        episode.colors = colors
        self.prepare(robot, rng, episode, placed)
        episode.instruction = self.instruction(episode)
        return episode

    def name_object(self, episode: Episode, index: int) -> None:
        """Make the scene's ``index``-th object (in draw order) the target and rephrase the
        instruction; 0 keeps the drawn target. The scene itself does not change."""
        if index == 0:
            return
        bodies = list(episode.colors)
        if not (self.any_object_is_target and 0 < index < len(bodies)):
            why = "" if self.any_object_is_target else " (only the object it draws as its target)"
            raise ValueError(f"'{self.name}' cannot name object {index} of a scene of {len(bodies)} objects{why}")
        episode.target = bodies[index]
        episode.reference = next(b for b in bodies if b != episode.target)
        episode.instruction = self.instruction(episode)

    def prepare(
        self, robot: TabletopRobot, rng: np.random.Generator, episode: Episode, placed: dict[str, np.ndarray]
    ) -> None:
        """What a task draws or sets once the objects are placed (``placed``: body -> xy, in draw order)
        and before it is phrased; most tasks: nothing."""

    def _draw_bodies(self, rng: np.random.Generator) -> list[str]:
        pools = _shuffled_pools(rng)
        return [pools[kind].pop() for kind in self._kinds(rng)]

    def _kinds(self, rng: np.random.Generator) -> tuple[str, ...]:
        return self.objects

    def instruction(self, episode: Episode) -> str:
        raise NotImplementedError

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        raise NotImplementedError

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        """Mechanisms the physics does not model (a pull-back car's spring); most tasks have none."""

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        """The scripted operator's sub-goals for ``env``'s current episode (a point to reach, a
        gripper command, a turn), each computed when the operator reaches it."""
        raise NotImplementedError


def _shuffled_pools(rng: np.random.Generator) -> dict[str, list[str]]:
    """The pool's cups, dice and plates, each in a random order (and the one car, stamp, plastic cup, toy bear)."""
    kinds = ("cup", "dice", "plate", "car", "stamp", "plastic cup", "toy bear")
    pools = {kind: [b for b, k in KIND_OF.items() if k == kind] for kind in kinds}
    for pool in pools.values():
        rng.shuffle(pool)
    return pools


def fixtures_and_distractors(
    robot: TabletopRobot,
    rng: np.random.Generator,
    fixtures: tuple[str, ...],
    colored: tuple[str, ...],
    distractors: int | None,
) -> tuple[list[str], dict[str, str]]:
    """Scene set-up of the tasks built around one object (a tissue box, a laptop, a trashcan): it
    and up to two distractors (a cup, a die; None: both) are put in the scene, ``colored`` and the
    distractors get random colours. Returns the distractors and the colours; the caller places them."""
    pools = _shuffled_pools(rng)
    extra = [pools["cup"].pop(), pools["dice"].pop()][: 2 if distractors is None else distractors]
    for body in KIND_OF:
        robot.set_in_scene(body, body in (*fixtures, *extra))
    names = [*colored, *extra]
    colors = dict(zip(names, rng.choice(list(COLORS), size=len(names), replace=False), strict=True))
    for body, color in colors.items():
        robot.set_color(body, COLORS[color])
    return extra, colors


def place_clear_of(
    robot: TabletopRobot,
    rng: np.random.Generator,
    bodies: list[str],
    centre: np.ndarray,
    clearance: float | np.ndarray = 0.2,
    taken: tuple[np.ndarray, ...] = (),
) -> None:
    """Place ``bodies`` at random on the table clear of a large object at ``centre``: at least
    ``clearance`` from it, or, given half extents (x, y), 4 cm outside that rectangle (a board),
    and ``MIN_SEPARATION`` from each other and from the ``taken`` spots."""
    placed = list(taken)
    for body in bodies:
        for _ in range(10_000):
            xy = rng.uniform(PLACEMENT_LOW, PLACEMENT_HIGH)
            if np.ndim(clearance):
                clear = bool(np.any(np.abs(xy - centre) > np.asarray(clearance) + 0.04))
            else:
                clear = bool(np.linalg.norm(xy - centre) >= clearance)
            if clear and all(np.linalg.norm(xy - p) >= MIN_SEPARATION for p in placed):
                break
        else:
            raise RuntimeError(f"no room on the table for {body} next to the object at {centre}")
        placed.append(xy)
        robot.set_body_pose(body, np.array([*xy, REST_HEIGHT[KIND_OF[body]] + 0.001]))


def placements(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    points: list[np.ndarray] = []
    while len(points) < count:
        candidate = rng.uniform(PLACEMENT_LOW, PLACEMENT_HIGH)
        if all(np.linalg.norm(candidate - p) >= MIN_SEPARATION for p in points):
            points.append(candidate)
    return points


def start_in_gripper(robot: TabletopRobot, body: str, below_tcp: float) -> None:
    """Start the episode with ``body`` in the closed gripper, its centre ``below_tcp`` along the tool axis."""
    position, rotation = robot.tcp_pose()
    robot.set_body_pose(body, position + rotation @ np.array([0, 0, below_tcp]))
    robot.data.qpos[robot.finger_qpos] = FINGER_OPEN / 2
    robot.set_gripper(False, [body])


UPSIDE_DOWN_WXYZ = np.array([0.0, 1.0, 0.0, 0.0])
"""A half turn about x: a cup with its opening down."""


def cup_standing(robot: TabletopRobot, cup: str, upside_down: bool) -> bool:
    """The plastic cup stands on the table, let go, within 25 degrees of upright (or of upside down)."""
    position, rotation = robot.body_pose(cup)
    level = rotation[2, 2] < -0.9 if upside_down else rotation[2, 2] > 0.9
    return bool(level and position[2] < COVER_CUP_HALF_HEIGHT + 0.01 and robot.attached != cup)


class CupTask(Task):
    """Base of the tasks on the plastic cup (the target): it stands upright or upside down, one time
    in two (``progress["upside_down"]``)."""

    def prepare(
        self, robot: TabletopRobot, rng: np.random.Generator, episode: Episode, placed: dict[str, np.ndarray]
    ) -> None:
        upside_down = bool(rng.random() < 0.5)
        position = np.array([*placed[episode.target], COVER_CUP_HALF_HEIGHT + 0.001])
        robot.set_body_pose(episode.target, position, UPSIDE_DOWN_WXYZ if upside_down else None)
        episode.progress["upside_down"] = upside_down
