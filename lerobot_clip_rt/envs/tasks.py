"""The paper's Common and Novel tasks in the tabletop sim: scene sampling, instructions and success checks.

The nine Common tasks (Appendix H): Point, Pick, Place, Push, Move, Knock Over, Flip, Slide and
Pull; the nine Novel tasks: Draw a Line, Pour, Open the Cabinet, Play with the Car, Close the
Laptop, Erase the Whiteboard, Open the Trashcan, Stamp and Hide. Each episode draws object kinds,
colours and placements from the env's seed; the instruction is phrased like the paper's ("point
at the yellow cup", "push the red dice to the blue dice", "pull out the tissue").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.envs.scene import (
    BEAR_RADIUS,
    BIN_HALF,
    BOARD_HALF,
    BOWL_HALF_HEIGHT,
    BOWL_RADIUS,
    CABINET_HALF,
    CABINET_HANDLE,
    CAR_HALF,
    COVER_CUP_HALF_HEIGHT,
    COVER_CUP_RADIUS,
    COVER_CUP_WALL,
    CUP_HALF_HEIGHT,
    CUPS,
    DICE,
    DIE_HALF,
    ERASER_HALF,
    FINGER_OPEN,
    FOOD,
    FOOD_RADIUS,
    LAPTOP_HALF,
    LID_OPEN_RAD,
    MARKER_HALF_LENGTH,
    PLATE_HALF_HEIGHT,
    PLATE_RADIUS,
    PLATES,
    SCOOP_TRAY_CENTRE,
    SCOOP_TRAY_HALF,
    STAMP_HALF,
    TISSUE_BOX_HALF,
    TISSUE_HALF,
    WALL,
)

if TYPE_CHECKING:  # the tasks only call the robot they are given; no MuJoCo import for their names
    from lerobot_clip_rt.envs.robot import TabletopRobot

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
    """Base: draws a scene; subclasses phrase the instruction and judge success."""

    name: str
    max_steps: int
    objects: tuple[str, ...]
    """Kinds on the table: the target first, then the reference, then distractors."""
    needed: int = 1
    """How many of ``objects`` the task itself uses (the rest are distractors)."""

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
        placed = dict(zip(bodies, _placements(rng, len(bodies)), strict=True))
        for body, xy in placed.items():
            robot.set_body_pose(body, np.array([*xy, REST_HEIGHT[KIND_OF[body]] + 0.001]))
        episode = Episode(instruction="", target=bodies[0], reference=bodies[1] if len(bodies) > 1 else None)
        episode.colors = colors
        self.prepare(robot, rng, episode, placed)
        episode.instruction = self.instruction(episode)
        return episode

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


def _shuffled_pools(rng: np.random.Generator) -> dict[str, list[str]]:
    """The pool's cups, dice and plates, each in a random order (and the one car, stamp, plastic cup, toy bear)."""
    kinds = ("cup", "dice", "plate", "car", "stamp", "plastic cup", "toy bear")
    pools = {kind: [b for b, k in KIND_OF.items() if k == kind] for kind in kinds}
    for pool in pools.values():
        rng.shuffle(pool)
    return pools


def _fixtures_and_distractors(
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


def _place_clear_of(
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


def _placements(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    points: list[np.ndarray] = []
    while len(points) < count:
        candidate = rng.uniform(PLACEMENT_LOW, PLACEMENT_HIGH)
        if all(np.linalg.norm(candidate - p) >= MIN_SEPARATION for p in points):
            points.append(candidate)
    return points


def _xy_distance(robot: TabletopRobot, a: str, b: str) -> float:
    return float(np.linalg.norm(robot.body_pose(a)[0][:2] - robot.body_pose(b)[0][:2]))


def _resting(robot: TabletopRobot, body: str) -> bool:
    return robot.attached != body and robot.body_pose(body)[0][2] < REST_HEIGHT[KIND_OF[body]] + 0.03


class PointTask(Task):
    name, max_steps = "point", 20

    def _kinds(self, rng: np.random.Generator) -> tuple[str, ...]:
        target = str(rng.choice(["cup", "dice"]))
        return (target, "cup", "dice")

    def instruction(self, episode: Episode) -> str:
        return f"point at the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        tip = robot.tcp_pose()[0]
        position = robot.body_pose(episode.target)[0]
        top = position[2] + REST_HEIGHT[KIND_OF[episode.target]]
        return bool(np.linalg.norm(tip[:2] - position[:2]) < 0.05 and top - 0.01 < tip[2] < top + 0.1)


class PickTask(Task):
    name, max_steps = "pick", 25

    def _kinds(self, rng: np.random.Generator) -> tuple[str, ...]:
        return (str(rng.choice(["cup", "dice"])), "dice", "cup")

    def instruction(self, episode: Episode) -> str:
        return f"pick the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        height = robot.body_pose(episode.target)[0][2] - REST_HEIGHT[KIND_OF[episode.target]]
        return robot.attached == episode.target and height > 0.05


class PlaceTask(Task):
    """Starts with the object already in the closed gripper, as in the paper."""

    name, max_steps, objects = "place", 25, ("dice", "plate", "cup")
    needed = 2

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        episode = super().setup(robot, rng, distractors)
        _hold(robot, episode.target, -0.02)
        return episode

    def instruction(self, episode: Episode) -> str:
        return f"place the {episode.describe(episode.target)} on the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return _resting_on(robot, episode.target, episode.reference)


def _resting_on(robot: TabletopRobot, body: str, plate: str) -> bool:
    height = robot.body_pose(body)[0][2] - robot.body_pose(plate)[0][2]
    on_top = height < REST_HEIGHT[KIND_OF[body]] + 2 * PLATE_HALF_HEIGHT + 0.02
    return robot.attached != body and _xy_distance(robot, body, plate) < PLATE_RADIUS and on_top


class PushTask(Task):
    name, max_steps, objects = "push", 60, ("dice", "dice", "cup")
    needed = 2

    def instruction(self, episode: Episode) -> str:
        return f"push the {episode.describe(episode.target)} to the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return _resting(robot, episode.target) and _xy_distance(robot, episode.target, episode.reference) < 0.07


class MoveTask(Task):
    """Pick the object up, carry it and put it down near the reference."""

    name, max_steps, objects = "move", 40, ("cup", "plate", "dice")
    needed = 2

    def instruction(self, episode: Episode) -> str:
        return f"move the {episode.describe(episode.target)} near the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        near = _xy_distance(robot, episode.target, episode.reference) < PLATE_RADIUS + 0.05
        return episode.lifted and _resting(robot, episode.target) and near


class KnockOverTask(Task):
    name, max_steps, objects = "knock_over", 25, ("cup", "dice", "dice")

    def instruction(self, episode: Episode) -> str:
        return f"knock over the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        axis = robot.body_pose(episode.target)[1][:, 2]
        return bool(np.degrees(np.arccos(np.clip(abs(axis[2]), 0, 1))) > 60)


UPSIDE_DOWN_WXYZ = np.array([0.0, 1.0, 0.0, 0.0])
"""A half turn about x: a cup with its opening down."""


def _cup_standing(robot: TabletopRobot, cup: str, upside_down: bool) -> bool:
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


class FlipTask(CupTask):
    """Turn the plastic cup over and lay it down (Appendix H's Flip). It starts upright or upside
    down at random, so the policy has to see which way up it stands. The sim flips no plates: a
    plain disc looks the same either way up."""

    name, max_steps, objects = "flip", 40, ("plastic cup", "dice")

    def instruction(self, episode: Episode) -> str:
        return f"flip the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return _cup_standing(robot, episode.target, upside_down=not episode.progress["upside_down"])


class SlideTask(Task):
    """Grasp the object and slide it along the table to the reference: carrying it over does not count."""

    name, max_steps, objects = "slide", 40, ("dice", "cup", "dice")
    needed = 2
    MAX_LIFT = 0.02

    def instruction(self, episode: Episode) -> str:
        return f"slide the {episode.describe(episode.target)} to the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        slid = episode.grasped and episode.peak_lift < self.MAX_LIFT
        near = _xy_distance(robot, episode.target, episode.reference) < 0.08
        return slid and near and _resting(robot, episode.target)


class PullTask(Task):
    """A tissue stands in the slot of a tissue box (turned at random); turn the gripper so the
    fingers close across it, grasp it and pull it out upwards."""

    name, max_steps = "pull", 30
    objects = ()
    OUT_BY = 0.01

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("tissue", "tissue_box"), ("tissue_box",), distractors)
        box_xy, *others = _placements(rng, 1 + len(extra))
        yaw = float(rng.uniform(0, np.pi))
        robot.set_body_pose("tissue_box", np.array([*box_xy, TISSUE_BOX_HALF[2] + 0.001]))
        robot.set_body_pose("tissue", np.array([*box_xy, 2 * WALL + TISSUE_HALF[2] + 0.001]))  # on the floor
        for body in ("tissue_box", "tissue"):
            robot.turn_body(body, yaw)
        for body, xy in zip(extra, others, strict=True):
            robot.set_body_pose(body, np.array([*xy, REST_HEIGHT[KIND_OF[body]] + 0.001]))
        episode = Episode(instruction=self.instruction(None), target="tissue", reference="tissue_box")
        episode.colors = {**colors, "tissue": "white"}
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "pull out the tissue"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        bottom = robot.body_pose("tissue")[0][2] - TISSUE_HALF[2]
        return bool(bottom > robot.body_pose("tissue_box")[0][2] + TISSUE_BOX_HALF[2] + self.OUT_BY)


class CloseLaptopTask(Task):
    """Novel: the laptop faces away from the robot with its lid open, leaning towards the robot;
    come behind it and push forward until it falls shut (Appendix H)."""

    name, max_steps = "close_laptop", 30
    objects = ()
    CLOSED_RAD = 0.17

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("laptop",), (), distractors)
        robot.set_color("laptop", (0.3, 0.3, 0.32, 1))
        laptop = np.array([rng.uniform(0.45, 0.55), rng.uniform(-0.15, 0.15)])
        robot.set_body_pose("laptop", np.array([*laptop, LAPTOP_HALF[2] + 0.001]))
        robot.turn_body("laptop", float(np.pi + rng.uniform(-0.2, 0.2)))  # the hinge on the robot's side
        robot.set_joint_position("laptop_lid", LID_OPEN_RAD)
        _place_clear_of(robot, rng, extra, laptop)
        episode = Episode(instruction=self.instruction(None), target="laptop")
        episode.colors = {"laptop": "grey", **colors}
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "close the laptop"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return robot.joint_position("laptop_lid") < self.CLOSED_RAD


class PlayCarTask(Task):
    """Novel: a pull-back car. Grasp it, move it backward and let go: it drives forward on its own.

    The spring motor is not simulated physically: when the gripper lets go of a car pulled back by
    at least 3 cm, the car is given a forward speed that grows with the pull-back distance.
    """

    name, max_steps, objects = "play_car", 30, ("car", "cup", "dice")
    needed = 1
    MIN_PULL_BACK = 0.03
    SPEED_PER_METRE = 8.0
    DRIVEN = 0.08

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        episode = super().setup(robot, rng, distractors)
        robot.turn_body("car", float(rng.uniform(-0.35, 0.35) + rng.choice([0.0, np.pi])))
        return episode

    def _kinds(self, rng: np.random.Generator) -> tuple[str, ...]:
        return ("car", "cup", "dice")

    def instruction(self, episode: Episode) -> str:
        return f"play with the {episode.describe(episode.target)}"

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        progress, car = episode.progress, episode.target
        position, heading = robot.body_pose(car)[0], robot.heading(car)
        if robot.attached == car:
            progress.setdefault("grasped_at", position)
            backwards = -(position - progress["grasped_at"]) @ heading
            progress["pulled_back"] = max(progress.get("pulled_back", 0.0), backwards)
        elif "grasped_at" in progress:  # just let go
            del progress["grasped_at"]
            pulled_back = progress.pop("pulled_back", 0.0)
            if pulled_back >= self.MIN_PULL_BACK:
                progress["released_at"] = position
                robot.set_body_velocity(car, heading * self.SPEED_PER_METRE * pulled_back)
                robot.settle(600)  # let it drive until friction stops it

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        if "released_at" not in episode.progress:
            return False
        driven = robot.body_pose(episode.target)[0] - episode.progress["released_at"]
        return bool(np.linalg.norm(driven[:2]) > self.DRIVEN)


class OpenTrashcanTask(Task):
    """Novel: a press-to-open trash can. Press the lid down, lift the arm, and it springs open.

    The latch is a rule, not a mechanism: while latched a stiff spring holds the lid shut; pressing
    the lid 3 degrees into the can unlatches it, and a spring towards 75 degrees opens it once
    nothing holds it down.
    """

    name, max_steps = "open_trashcan", 30
    objects = ()
    UNLATCH_RAD, OPEN_RAD, OPENED_RAD = -0.03, 1.3, 1.0

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("trash_bin",), ("trash_bin",), distractors)
        can = np.array([rng.uniform(0.38, 0.48), rng.uniform(-0.15, 0.15)])
        robot.set_body_pose("trash_bin", np.array([*can, BIN_HALF[2] + 0.001]))
        robot.set_joint_position("trash_bin_lid", 0.0)
        robot.set_joint_spring("trash_bin_lid", stiffness=20.0, rest=0.0)
        _place_clear_of(robot, rng, extra, can)
        episode = Episode(instruction=self.instruction(None), target="trash_bin")
        episode.colors = colors
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "open the trashcan"

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        if not episode.progress.get("unlatched") and robot.joint_position("trash_bin_lid") < self.UNLATCH_RAD:
            episode.progress["unlatched"] = True
            robot.set_joint_spring("trash_bin_lid", stiffness=0.6, rest=self.OPEN_RAD)
        elif episode.progress.get("unlatched") and robot.joint_position("trash_bin_lid") < self.OPENED_RAD:
            robot.settle(300)  # the time the spring takes to open it, unless something holds it down

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return robot.joint_position("trash_bin_lid") > self.OPENED_RAD


class StampTask(Task):
    """Novel: grasp the stamp and press it at the asked place: next to an object, on a plate, or
    between two objects (Appendix H).

    The ink is a rule: a press (the held stamp's face coming down onto the surface under it) leaves
    a square print there, and the task judges the prints.
    """

    name, max_steps = "stamp", 40
    needed = 3
    NEXT_TO_M = (0.045, 0.1)
    """A print "next to" an object has its centre this far from the object's (m)."""
    WITHIN_M = 0.03
    """A print "on" a plate or "between" two objects is this close to the plate's or the midpoint."""
    PRESSED_M, RAISED_M = 0.004, 0.01
    """The face within this of the surface is a press; it has to come this far off again for the next."""

    def _kinds(self, rng: np.random.Generator) -> tuple[str, ...]:
        return ("stamp", str(rng.choice(["cup", "dice", "plate"])), "dice", "cup")

    def prepare(
        self, robot: TabletopRobot, rng: np.random.Generator, episode: Episode, placed: dict[str, np.ndarray]
    ) -> None:
        mode = str(rng.choice(["on" if KIND_OF[episode.reference] == "plate" else "next to", "between"]))
        # The stamp stands on the table: it prints only once it has been lifted off it.
        episode.progress.update(mode=mode, other=list(placed)[2], prints=[], pressing=True)

    def instruction(self, episode: Episode) -> str:
        mode, reference = episode.progress["mode"], episode.describe(episode.reference)
        if mode == "between":
            return f"stamp between the {reference} and the {episode.describe(episode.progress['other'])}"
        return f"stamp {mode} the {reference}"

    def surface_height(self, robot: TabletopRobot, episode: Episode, xy: np.ndarray) -> float:
        """The top of what lies under ``xy``: a plate of the scene, or the table."""
        for body in episode.colors:
            if KIND_OF[body] == "plate" and np.linalg.norm(robot.body_pose(body)[0][:2] - xy) < PLATE_RADIUS:
                return float(robot.body_pose(body)[0][2] + PLATE_HALF_HEIGHT)
        return 0.0

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        if robot.attached != "stamp":
            return
        centre = robot.body_pose("stamp")[0]
        surface = self.surface_height(robot, episode, centre[:2])
        face = centre[2] - STAMP_HALF[2]
        progress = episode.progress
        if face < surface + self.PRESSED_M and not progress["pressing"]:
            progress["pressing"] = True
            progress["prints"].append(centre[:2].copy())
            robot.add_ink(np.array([*centre[:2], surface + 0.0006]), COLORS[episode.colors["stamp"]])
        elif face > surface + self.RAISED_M:
            progress["pressing"] = False

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        mode, reference = episode.progress["mode"], robot.body_pose(episode.reference)[0][:2]
        for spot in episode.progress["prints"]:
            if mode == "next to" and self.NEXT_TO_M[0] < np.linalg.norm(spot - reference) < self.NEXT_TO_M[1]:
                return True
            if mode == "on" and np.linalg.norm(spot - reference) < self.WITHIN_M:
                return True
            if mode == "between":
                midpoint = (reference + robot.body_pose(episode.progress["other"])[0][:2]) / 2
                if np.linalg.norm(spot - midpoint) < self.WITHIN_M:
                    return True
        return False


def _hold(robot: TabletopRobot, body: str, below_tcp: float) -> None:
    """Start the episode with ``body`` in the closed gripper, its centre ``below_tcp`` along the tool axis."""
    position, rotation = robot.tcp_pose()
    robot.set_body_pose(body, position + rotation @ np.array([0, 0, below_tcp]))
    robot.data.qpos[robot.finger_qpos] = FINGER_OPEN / 2
    robot.set_gripper(False, [body])


class DrawLineTask(Task):
    """Novel: start holding a board marker and draw a line on the whiteboard: vertically (away from
    the robot), horizontally, or from one printed shape to the other (Appendix H).

    The ink is a rule: while the marker's tip is within 5 mm of the board's height, each step's
    motion leaves a straight stroke on the part of it over the board, and strokes that follow each
    other make one line; running off the board's edge ends the line there.
    """

    name, max_steps = "draw_line", 30
    objects = ()
    TIP_BELOW_TCP = 0.02 + MARKER_HALF_LENGTH
    CONTACT_M = 0.005
    MIN_LENGTH_M, MAX_ANGLE_DEG, ENDPOINT_M = 0.08, 15.0, 0.03

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("whiteboard", "marker"), (), distractors)
        board = np.array([rng.uniform(0.47, 0.53), rng.uniform(-0.06, 0.06)])
        robot.set_body_pose("whiteboard", np.array([*board, BOARD_HALF[2] + 0.001]))
        _hold(robot, "marker", 0.02)
        _place_clear_of(robot, rng, extra, board, clearance=np.array(BOARD_HALF[:2]))
        mode = str(rng.choice(["vertically", "horizontally", "from", "between"]))
        shapes = {}
        if mode in ("from", "between"):
            names = list(rng.permutation(["circle", "square"]))
            inner = np.array(BOARD_HALF[:2]) - 0.04
            while (
                np.linalg.norm((a := board + rng.uniform(-inner, inner)) - (b := board + rng.uniform(-inner, inner)))
                < 0.1
            ):
                pass
            shape_colors = rng.choice(list(COLORS), size=2, replace=False)
            for name, xy, color in zip(names, (a, b), shape_colors, strict=True):
                robot.show_decal(name, np.array([*xy, 2 * BOARD_HALF[2] + 0.0006]), COLORS[color])
                shapes[name] = (xy, str(color))
        episode = Episode(instruction="", target="marker", reference="whiteboard")
        episode.colors = {**colors, "whiteboard": "white", "marker": "black"}
        episode.progress.update(mode=mode, shapes=shapes, lines=[], drawing=False, previous=None)
        episode.instruction = self.instruction(episode)
        return episode

    def instruction(self, episode: Episode) -> str:
        mode, shapes = episode.progress["mode"], episode.progress["shapes"]
        if mode in ("vertically", "horizontally"):
            return f"draw a line {mode} on the whiteboard"
        (first, (_, first_color)), (second, (_, second_color)) = shapes.items()
        start, end = f"the {first_color} {first}", f"the {second_color} {second}"
        return f"draw a line from {start} to {end}" if mode == "from" else f"draw a line between {start} and {end}"

    def tip(self, robot: TabletopRobot) -> np.ndarray:
        position, rotation = robot.tcp_pose()
        return position + rotation @ np.array([0, 0, self.TIP_BELOW_TCP])

    def board_top(self, robot: TabletopRobot) -> float:
        return float(robot.body_pose("whiteboard")[0][2] + BOARD_HALF[2])

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        progress, tip = episode.progress, self.tip(robot)[:2]
        low = robot.attached == "marker" and self.tip(robot)[2] < self.board_top(robot) + self.CONTACT_M
        previous, progress["previous"] = progress["previous"], (tip.copy() if low else None)
        board = robot.body_pose("whiteboard")[0][:2]
        if low and previous is None:  # touched down
            progress["drawing"] = bool(np.all(np.abs(tip - board) < BOARD_HALF[:2]))
            if progress["drawing"]:
                progress["lines"].append([tip.copy()])
            return
        clipped = _clip_to_rectangle(previous, tip, board, np.array(BOARD_HALF[:2])) if low else None
        if clipped is None:
            progress["drawing"] = False
            return
        start, end = clipped
        if not (progress["drawing"] and np.allclose(start, previous)):  # came onto the board from its edge
            progress["lines"].append([start])
        stroke = end - start
        if np.linalg.norm(stroke) > 0.002:
            progress["lines"][-1].append(end)
            middle = np.array([*(start + end) / 2, self.board_top(robot) + 0.0006])
            half = (np.linalg.norm(stroke) / 2 + 0.002, 0.002)
            robot.add_ink(middle, (0.05, 0.05, 0.05, 1), half, float(np.arctan2(stroke[1], stroke[0])))
        progress["drawing"] = bool(np.allclose(end, tip))  # a stroke that ran off the board ends there

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        mode, lines = episode.progress["mode"], episode.progress["lines"]
        if not lines:
            return False
        if mode in ("vertically", "horizontally"):
            axis = 0 if mode == "vertically" else 1
            for line in lines:
                chord = line[-1] - line[0]
                length = np.linalg.norm(chord)
                if length >= self.MIN_LENGTH_M and abs(chord[axis]) >= np.cos(np.radians(self.MAX_ANGLE_DEG)) * length:
                    return True
            return False
        # The drawing (one line, or several when the marker left the board) starts at one shape and ends at the other.
        (a, _), (b, _) = episode.progress["shapes"].values()
        ends = (lines[0][0], lines[-1][-1])
        return _close_to(ends, (a, b), self.ENDPOINT_M) or (
            mode == "between" and _close_to(ends, (b, a), self.ENDPOINT_M)
        )


def _clip_to_rectangle(
    start: np.ndarray, end: np.ndarray, centre: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of the segment ``start``-``end`` inside the axis-aligned rectangle (None: no part)."""
    low, high, path = 0.0, 1.0, end - start
    for axis in range(2):
        for bound, sign in ((centre[axis] - half[axis], -1), (centre[axis] + half[axis], 1)):
            if abs(path[axis]) < 1e-12:
                if sign * (start[axis] - bound) > 0:
                    return None
                continue
            t = (bound - start[axis]) / path[axis]
            if sign * path[axis] > 0:
                high = min(high, t)
            else:
                low = max(low, t)
    return (start + low * path, start + high * path) if low <= high else None


class EraseWhiteboardTask(Task):
    """Novel: find the doodle on the whiteboard, grasp the eraser and wipe the doodle off (Appendix H).

    The doodle is a winding line of ink dots; the erasing is a rule: a dot disappears when the held
    eraser's face passes over it within 5 mm of the board.
    """

    name, max_steps = "erase_whiteboard", 50
    objects = ()
    DOTS, CONTACT_M = 10, 0.005

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("whiteboard", "eraser"), ("eraser",), distractors)
        board = np.array([rng.uniform(0.5, 0.55), rng.uniform(-0.06, 0.06)])
        robot.set_body_pose("whiteboard", np.array([*board, BOARD_HALF[2] + 0.001]))
        side = float(rng.choice([-1.0, 1.0]))  # the eraser lies left or right of the board
        eraser = np.array([rng.uniform(0.4, 0.5), board[1] + side * (BOARD_HALF[1] + 0.045)])
        robot.set_body_pose("eraser", np.array([*eraser, ERASER_HALF[2] + 0.001]))
        _place_clear_of(robot, rng, extra, board, clearance=np.array(BOARD_HALF[:2]), taken=(eraser,))
        # A spring-like doodle: a sine along y with a random amplitude, phase and place on the board.
        centre = board + rng.uniform([-0.04, -0.05], [0.04, 0.05])
        along = np.linspace(-0.05, 0.05, self.DOTS)
        wiggle = rng.uniform(0.01, 0.025) * np.sin(along / 0.05 * np.pi * rng.uniform(1, 2) + rng.uniform(0, np.pi))
        dots = centre + np.stack([wiggle, along], axis=1)
        color = COLORS[str(rng.choice(["red", "blue", "green"]))]
        ink = [robot.add_ink(np.array([*dot, 2 * BOARD_HALF[2] + 0.0006]), color, (0.005, 0.005)) for dot in dots]
        episode = Episode(instruction=self.instruction(None), target="eraser", reference="whiteboard")
        episode.colors = {**colors, "whiteboard": "white"}
        episode.progress.update(dots=dots, ink=ink, erased=np.zeros(self.DOTS, dtype=bool), last=None)
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "erase the whiteboard"

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        progress = episode.progress
        centre = robot.body_pose("eraser")[0]
        top = robot.body_pose("whiteboard")[0][2] + BOARD_HALF[2]
        wiping = robot.attached == "eraser" and centre[2] - ERASER_HALF[2] < top + self.CONTACT_M
        if wiping:
            start = centre[:2] if progress["last"] is None else progress["last"]
            for i in np.flatnonzero(~progress["erased"]):
                if _under_wipe(progress["dots"][i], start, centre[:2], robot.body_pose("eraser")[1]):
                    progress["erased"][i] = True
                    robot.hide_decal(progress["ink"][i])
        progress["last"] = centre[:2].copy() if wiping else None

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return bool(episode.progress["erased"].all())


def _under_wipe(dot: np.ndarray, start: np.ndarray, end: np.ndarray, rotation: np.ndarray) -> bool:
    """Whether the eraser's footprint, moved in a straight line from ``start`` to ``end``, covered ``dot``."""
    path = end - start
    t = 0.0 if not path.any() else float(np.clip((dot - start) @ path / (path @ path), 0, 1))
    local = rotation[:2, :2].T @ (dot - (start + t * path))  # the nearest footprint centre, in eraser axes
    return bool(np.all(np.abs(local) < np.array(ERASER_HALF[:2]) + 0.003))


class PourTask(Task):
    """Novel: start holding a scoop of dog food; find the bowl and tilt the arm to pour the food in
    (Appendix H).

    The food in the scoop is a rule: it stays in the tray until the tray is tilted more than 60
    degrees, and then it slides out as pellets that fall and roll under physics from the tray's
    open end. Four of the six pellets must come to rest in the bowl.
    """

    name, max_steps = "pour", 30
    objects = ()
    POUR_TILT_DEG, IN_BOWL = 60.0, 4

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("scoop", "bowl"), ("bowl",), distractors)
        robot.set_color("bowl", (0.75, 0.75, 0.78, 1))
        bowl = np.array([rng.uniform(0.4, 0.52), rng.uniform(-0.18, 0.18)])  # tilted 90 degrees, the arm reaches 60 cm
        robot.set_body_pose("bowl", np.array([*bowl, BOWL_HALF_HEIGHT + 0.001]))
        _hold(robot, "scoop", 0.02)
        _place_clear_of(robot, rng, extra, bowl, clearance=0.15)
        robot.set_food_visible(True)
        episode = Episode(instruction=self.instruction(None), target="scoop", reference="bowl")
        episode.colors = {**colors, "bowl": "silver", "scoop": "blue"}
        episode.progress["poured"] = False
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "pour the dog food into the bowl"

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        if episode.progress["poured"] or robot.attached != "scoop":
            return
        position, rotation = robot.body_pose("scoop")
        if rotation[2, 2] > np.cos(np.radians(self.POUR_TILT_DEG)):
            return
        episode.progress["poured"] = True
        robot.set_food_visible(False)
        lip = position + rotation @ (np.array(SCOOP_TRAY_CENTRE) + np.array([SCOOP_TRAY_HALF[0], 0, 0.01]))
        across = np.linspace(-0.015, 0.015, FOOD)
        for i in range(FOOD):
            robot.set_in_scene(f"food{i}", True)
            robot.set_body_pose(f"food{i}", lip + rotation[:, 1] * across[i] - rotation[:, 0] * 0.015 * (i % 2))
        robot.settle(400)  # the time the pellets take to fall and roll to rest

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        bowl = robot.body_pose("bowl")[0]
        inside = 0
        for i in range(FOOD):
            pellet = robot.body_pose(f"food{i}")[0]
            inside += np.linalg.norm(pellet[:2] - bowl[:2]) < BOWL_RADIUS and pellet[2] < bowl[2] + BOWL_HALF_HEIGHT
        return bool(episode.progress["poured"] and inside >= self.IN_BOWL)


class OpenCabinetTask(Task):
    """Novel: a cabinet stands somewhere on the table with its door towards the robot; tilt the arm
    to face the door, grasp the upright handle and pull the door open (Appendix H).

    The door turns on a MuJoCo hinge. Holding its handle is a simplification like the grasp: once
    the fingers close on it, the door stops colliding and turns to the hinge angle that brings the
    handle nearest the hand, until the fingers open. It counts as open at 40 degrees.
    """

    name, max_steps = "open_cabinet", 40
    objects = ()
    OPEN_RAD = np.radians(40)

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = _fixtures_and_distractors(robot, rng, ("cabinet",), (), distractors)
        cabinet = np.array([rng.uniform(0.58, 0.64), rng.uniform(-0.1, 0.12)])
        robot.set_body_pose("cabinet", np.array([*cabinet, CABINET_HALF[2] + 0.001]))
        robot.turn_body("cabinet", float(rng.uniform(-0.25, 0.25)))
        robot.set_joint_position("cabinet_door", 0.0)
        # Clear of the cabinet and of the space in front of it, where the arm reaches for the handle.
        _place_clear_of(robot, rng, extra, cabinet - np.array([0.12, 0]), clearance=np.array([0.2, 0.13]))
        episode = Episode(instruction=self.instruction(None), target="cabinet")
        episode.colors = {"cabinet": "brown", **colors}
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "open the cabinet"

    def handle(self, robot: TabletopRobot, door_angle: float | None = None) -> np.ndarray:
        """The handle's centre in the world, with the door as it is or opened ``door_angle`` radians."""
        hinge, rotation = robot.body_pose("cabinet_door")
        if door_angle is not None:
            rotation = robot.body_pose("cabinet")[1] @ Rotation.from_euler("z", -door_angle).as_matrix()
        return hinge + rotation @ np.array(CABINET_HANDLE)

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return robot.joint_position("cabinet_door") > self.OPEN_RAD


def _close_to(points: tuple[np.ndarray, ...], targets: tuple[np.ndarray, ...], within: float) -> bool:
    return all(np.linalg.norm(p - t) < within for p, t in zip(points, targets, strict=True))


class HideTask(CupTask):
    """Novel: put the plastic cup upside down over the toy so that it is hidden (Appendix H). The
    cup stands upright, to be turned over first, or (one time in two) upside down already."""

    name, max_steps, objects = "hide", 50, ("plastic cup", "toy bear", "dice")
    needed = 2

    def instruction(self, episode: Episode) -> str:
        return f"hide the {episode.describe(episode.reference)} with the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        cup, toy = robot.body_pose(episode.target)[0], robot.body_pose(episode.reference)[0]
        around = np.linalg.norm(cup[:2] - toy[:2]) < COVER_CUP_RADIUS - COVER_CUP_WALL
        return bool(around and _cup_standing(robot, episode.target, upside_down=True))


TASKS: dict[str, Task] = {
    task.name: task
    for task in (
        PointTask(), PickTask(), PlaceTask(), PushTask(), MoveTask(), KnockOverTask(), FlipTask(), SlideTask(),
        PullTask(), CloseLaptopTask(), PlayCarTask(), OpenTrashcanTask(), StampTask(), HideTask(),
        DrawLineTask(), EraseWhiteboardTask(), PourTask(), OpenCabinetTask(),
    )
}  # fmt: skip
"""Task name (``--env.task``) -> task."""
TASK_SETS: dict[str, tuple[str, ...]] = {
    "common": ("point", "pick", "place", "push", "move", "knock_over", "flip", "slide", "pull"),
    "novel": (
        "draw_line",
        "pour",
        "open_cabinet",
        "play_car",
        "close_laptop",
        "erase_whiteboard",
        "open_trashcan",
        "stamp",
        "hide",
    ),
}
"""The paper's task sets by name (Fig. 4, in Appendix H's order)."""


def expand_task_sets(names: list[str]) -> list[str]:
    """Task names with every set name (``common``) replaced by its tasks, in order, without repeats."""
    expanded: list[str] = []
    for name in names:
        for task in TASK_SETS.get(name, (name,)):
            if task not in expanded:
                expanded.append(task)
    return expanded
