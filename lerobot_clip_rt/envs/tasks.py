"""The paper's Common tasks in the tabletop sim: scene sampling, instructions and success checks.

Eight of the nine Common tasks (Appendix H): Point, Pick, Place, Push, Move, Knock Over, Slide
and Pull. Each episode draws object kinds, colours and placements from the env's seed; the
instruction is phrased like the paper's ("point at the yellow cup", "push the red dice to the
blue dice", "pull out the tissue").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lerobot_clip_rt.envs.scene import (
    BIN_HALF,
    CAR_HALF,
    CUP_HALF_HEIGHT,
    CUPS,
    DICE,
    DIE_HALF,
    FINGER_OPEN,
    LAPTOP_HALF,
    LID_OPEN_RAD,
    PLATE_HALF_HEIGHT,
    PLATE_RADIUS,
    PLATES,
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
KIND_OF["trash_bin"] = "trashcan"
REST_HEIGHT = {
    "cup": CUP_HALF_HEIGHT, "dice": DIE_HALF, "plate": PLATE_HALF_HEIGHT, "tissue box": TISSUE_BOX_HALF[2],
    "car": CAR_HALF[2],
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
        for body, xy in zip(bodies, _placements(rng, len(bodies)), strict=True):
            robot.set_body_pose(body, np.array([*xy, REST_HEIGHT[KIND_OF[body]] + 0.001]))
        episode = Episode(instruction="", target=bodies[0], reference=bodies[1] if len(bodies) > 1 else None)
        episode.colors = colors
        episode.instruction = self.instruction(episode)
        return episode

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
    """The pool's cups, dice and plates, each in a random order (and the one car)."""
    pools = {kind: [b for b, k in KIND_OF.items() if k == kind] for kind in ("cup", "dice", "plate", "car")}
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


def _place_clear_of(robot: TabletopRobot, rng: np.random.Generator, bodies: list[str], centre: np.ndarray) -> None:
    """Place ``bodies`` at random on the table, at least 20 cm from ``centre`` (a large object's)."""
    for body in bodies:
        while np.linalg.norm((xy := rng.uniform(PLACEMENT_LOW, PLACEMENT_HIGH)) - centre) < 0.2:
            pass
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
        position, rotation = robot.tcp_pose()
        robot.set_body_pose(episode.target, position + rotation @ np.array([0, 0, -0.02]))
        robot.data.qpos[robot.finger_qpos] = FINGER_OPEN / 2
        robot.set_gripper(False, [episode.target])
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
    name, max_steps, objects = "push", 40, ("dice", "dice", "cup")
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


TASKS: dict[str, Task] = {
    task.name: task
    for task in (
        PointTask(), PickTask(), PlaceTask(), PushTask(), MoveTask(), KnockOverTask(), SlideTask(), PullTask(),
        CloseLaptopTask(), PlayCarTask(), OpenTrashcanTask(),
    )
}  # fmt: skip
"""Task name (``--env.task``) -> task."""
TASK_SETS: dict[str, tuple[str, ...]] = {
    "common": ("point", "pick", "place", "push", "move", "knock_over", "slide", "pull"),
    "novel": ("close_laptop", "play_car", "open_trashcan"),
}
"""The paper's task sets by name (Fig. 4), as far as the sim has them."""


def expand_task_sets(names: list[str]) -> list[str]:
    """Task names with every set name (``common``) replaced by its tasks, in order, without repeats."""
    expanded: list[str] = []
    for name in names:
        for task in TASK_SETS.get(name, (name,)):
            if task not in expanded:
                expanded.append(task)
    return expanded
