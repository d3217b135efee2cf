"""The paper's nine Novel tasks (Appendix H): Draw a Line, Pour, Open the Cabinet, Play with the Car,
Close the Laptop, Erase the Whiteboard, Open the Trashcan, Stamp and Hide. Each task class draws
its scene, phrases the instruction, judges success and plans the scripted operator's sub-goals
(``plan``, built from ``lerobot_clip_rt.envs.skills``)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.envs.scene import (
    BIN_HALF,
    BIN_LID_HALF,
    BOARD_HALF,
    BOWL_HALF_HEIGHT,
    BOWL_RADIUS,
    CABINET_HALF,
    CABINET_HANDLE,
    COVER_CUP_RADIUS,
    COVER_CUP_WALL,
    ERASER_HALF,
    FOOD,
    LAPTOP_HALF,
    LID_HALF,
    LID_OPEN_RAD,
    MARKER_HALF_LENGTH,
    PLATE_HALF_HEIGHT,
    PLATE_RADIUS,
    SCOOP_TRAY_CENTRE,
    SCOOP_TRAY_HALF,
    STAMP_HALF,
)
from lerobot_clip_rt.envs.skills import (
    SAFE_HEIGHT,
    Gripper,
    Reach,
    SubGoal,
    Turn,
    body_position,
    grasp,
    grasp_and_turn_over,
    lift,
    pick_up,
    put_down_on,
    tcp_above_bottom,
    top_of,
)
from lerobot_clip_rt.envs.tasks.base import (
    COLORS,
    KIND_OF,
    CupTask,
    Episode,
    Task,
    cup_standing,
    fixtures_and_distractors,
    place_clear_of,
    start_in_gripper,
)

if TYPE_CHECKING:  # the tasks only call the robot and env they are given; no MuJoCo import for their names
    from lerobot_clip_rt.envs.robot import TabletopRobot
    from lerobot_clip_rt.envs.tabletop import TabletopEnv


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


def _under_wipe(dot: np.ndarray, start: np.ndarray, end: np.ndarray, rotation: np.ndarray) -> bool:
    """Whether the eraser's footprint, moved in a straight line from ``start`` to ``end``, covered ``dot``."""
    path = end - start
    t = 0.0 if not path.any() else float(np.clip((dot - start) @ path / (path @ path), 0, 1))
    local = rotation[:2, :2].T @ (dot - (start + t * path))  # the nearest footprint centre, in eraser axes
    return bool(np.all(np.abs(local) < np.array(ERASER_HALF[:2]) + 0.003))


def _close_to(points: tuple[np.ndarray, ...], targets: tuple[np.ndarray, ...], within: float) -> bool:
    return all(np.linalg.norm(p - t) < within for p, t in zip(points, targets, strict=True))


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
    yield from grasp(env, car)
    yield Reach(lambda: env.robot.tcp_pose()[0] - 0.08 * env.robot.heading(car))
    yield Gripper(open=True)
    yield lift(env)


def _press_to_open(env: TabletopEnv, lid: str) -> Iterator[Reach | Gripper]:
    """Press the lid's front half down with the closed fingers, then lift the arm clear."""
    hinge, rotation = env.robot.body_pose(lid)
    front = hinge + rotation @ np.array([-1.4 * BIN_LID_HALF[0], 0, 2 * BIN_LID_HALF[2]])
    yield Gripper(open=False)
    yield Reach(lambda: np.array([*front[:2], front[2] + 0.06]))
    yield Reach(lambda: front - np.array([0, 0, 0.005]))  # the lid gives 6 mm there
    yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], front[2] + 0.15]))


def stamp_spot(env: TabletopEnv) -> np.ndarray:
    """Where the stamp task asks for a print: on the plate, at the midpoint, or 7 cm beside the object
    on the side farthest from the other objects."""
    progress, reference = env.episode.progress, body_position(env, env.episode.reference)[:2]
    if progress["mode"] == "on":
        return reference
    if progress["mode"] == "between":
        return (reference + body_position(env, progress["other"])[:2]) / 2
    others = [body_position(env, b)[:2] for b in env.episode.colors if b not in (env.episode.reference, "stamp")]
    sides = [reference + 0.07 * np.array(d) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    return max(sides, key=lambda spot: min((np.linalg.norm(spot - o) for o in others), default=1.0))


def _stamp(env: TabletopEnv) -> Iterator[Reach | Gripper]:
    """Pick the stamp up, bring it over the spot, press its face onto the surface there, lift."""
    yield from pick_up(env, "stamp")
    yield Reach(lambda: np.array([*stamp_spot(env), SAFE_HEIGHT]))

    def pressed() -> np.ndarray:
        spot = stamp_spot(env)
        surface = env.task.surface_height(env.robot, env.episode, spot)
        return np.array([*spot, surface + tcp_above_bottom(env, "stamp") - 0.002])

    yield Reach(pressed)
    yield lift(env)


PITCH_DIM = 4
"""Index of the arm's pitch in the 8D action; positive tilts the tool down (forward goes down)."""


def _pour(env: TabletopEnv) -> Iterator[Reach | Turn]:
    """Bring the held scoop where tilting it down 90 degrees puts its open end 6 cm over the bowl, tilt."""
    tilt = Rotation.from_euler("y", 90, degrees=True)

    def before_tilting() -> np.ndarray:
        position, rotation = env.robot.body_pose("scoop")
        lip = position + rotation @ (np.array(SCOOP_TRAY_CENTRE) + np.array([SCOOP_TRAY_HALF[0], 0, 0.0]))
        after = tilt.apply(lip - env.robot.tcp_pose()[0])
        rim = top_of(env, "bowl")
        return np.array([*(body_position(env, "bowl")[:2] - after[:2]), rim + 0.06 - after[2]])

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
    progress, board = env.episode.progress, body_position(env, "whiteboard")[:2]
    if progress["mode"] in ("vertically", "horizontally"):
        half = np.array([0.05, 0.0] if progress["mode"] == "vertically" else [0.0, 0.06])
        start, end = board - half, board + half
    else:
        (start, _), (end, _) = progress["shapes"].values()
    tip_offset = env.task.TIP_BELOW_TCP  # the tool points down: the tip is this far below the tcp
    yield Reach(lambda: np.array([*start, SAFE_HEIGHT + 0.05]))
    yield Reach(lambda: np.array([*start, env.task.board_top(env.robot) + tip_offset - 0.002]))
    yield Reach(lambda: np.array([*end, env.robot.tcp_pose()[0][2]]), careful=True)  # not over the edge
    yield lift(env)


def doodle_left(episode: Episode) -> np.ndarray:
    """The erase task's ink dots (N, 2) not yet wiped off; all of them once every one is."""
    progress = episode.progress
    return progress["dots"][~progress["erased"]] if not progress["erased"].all() else progress["dots"]


def _erase(env: TabletopEnv) -> Iterator[Reach | Gripper]:
    """Pick the eraser up, put it on the board at one end of the doodle and wipe along it to the other."""
    yield from pick_up(env, "eraser")

    def end_of_doodle(first: bool) -> np.ndarray:
        dots = doodle_left(env.episode)
        y = dots[:, 1].min() - 0.02 if first else dots[:, 1].max() + 0.02
        return np.array([(dots[:, 0].min() + dots[:, 0].max()) / 2, y])

    def on_board(xy: np.ndarray) -> np.ndarray:
        return np.array([*xy, top_of(env, "whiteboard") + tcp_above_bottom(env, "eraser") - 0.002])

    yield Reach(lambda: np.array([*end_of_doodle(first=True), SAFE_HEIGHT]))
    yield Reach(lambda: on_board(end_of_doodle(first=True)))
    yield Reach(lambda: on_board(end_of_doodle(first=False)))
    yield lift(env)


class CloseLaptopTask(Task):
    """Novel: the laptop faces away from the robot with its lid open, leaning towards the robot;
    come behind it and push forward until it falls shut (Appendix H). It stands to the left or the
    right of the arm's home, whose wrist would otherwise sweep the lid shut by chance. Shoving the
    whole laptop across the table does not count: its base has to stay within ``MAX_SHIFT_M`` of
    where it stood."""

    name, max_steps = "close_laptop", 30
    objects = ()
    CLOSED_RAD = 0.17
    MAX_SHIFT_M = 0.02

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = fixtures_and_distractors(robot, rng, ("laptop",), (), distractors)
        robot.set_color("laptop", (0.3, 0.3, 0.32, 1))
        laptop = np.array([rng.uniform(0.45, 0.55), rng.choice([-1, 1]) * rng.uniform(0.14, 0.22)])
        robot.set_body_pose("laptop", np.array([*laptop, LAPTOP_HALF[2] + 0.001]))
        robot.turn_body("laptop", float(np.pi + rng.uniform(-0.2, 0.2)))  # the hinge on the robot's side
        robot.set_joint_position("laptop_lid", LID_OPEN_RAD)
        place_clear_of(robot, rng, extra, laptop)
        episode = Episode(instruction=self.instruction(None), target="laptop")
        episode.colors = {"laptop": "grey", **colors}
        episode.progress["stood_at"] = laptop
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "close the laptop"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        shift = np.linalg.norm(robot.body_pose("laptop")[0][:2] - episode.progress["stood_at"])
        return bool(robot.joint_position("laptop_lid") < self.CLOSED_RAD and shift < self.MAX_SHIFT_M)

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _close_lid(env, "laptop_lid")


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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target = env.episode.target
        yield from _pull_back_and_let_go(env, target)


class OpenTrashcanTask(Task):
    """Novel: a press-to-open trash can. Press the lid down at its latch, lift the arm, and it
    springs open (Appendix H: "precisely press the lid downward and lift its arm").

    The latch is a rule, not a mechanism: while latched a stiff spring holds the lid shut. Pressing
    the lid 3 degrees into the can unlatches it only when the tool presses on the latch, a patch
    at the middle of the lid's front edge (``in_latch_zone``); a press elsewhere on the lid, or
    with the tool centre more than 3 cm above it, does nothing. Once unlatched, a spring towards
    75 degrees opens the lid when nothing holds it down.
    """

    name, max_steps = "open_trashcan", 30
    objects = ()
    UNLATCH_RAD, OPEN_RAD, OPENED_RAD = -0.03, 1.3, 1.0
    LATCH_FROM_HINGE = (0.1, 0.17)
    """The latch patch, along the lid from its hinge (m; the lid is 16 cm deep)."""
    LATCH_HALF_WIDTH = 0.045
    LATCH_REACH_M = 0.03
    """How far above the lid's surface the tool centre may be while it presses there."""

    def in_latch_zone(self, robot: TabletopRobot) -> bool:
        """The tool centre is over the latch patch and within ``LATCH_REACH_M`` of the lid's top."""
        hinge, rotation = robot.body_pose("trash_bin_lid")
        along, across, up = rotation.T @ (robot.tcp_pose()[0] - hinge)
        low, high = self.LATCH_FROM_HINGE
        return bool(low <= -along <= high and abs(across) <= self.LATCH_HALF_WIDTH
                    and up <= 2 * BIN_LID_HALF[2] + self.LATCH_REACH_M)  # fmt: skip

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = fixtures_and_distractors(robot, rng, ("trash_bin",), ("trash_bin",), distractors)
        can = np.array([rng.uniform(0.38, 0.48), rng.uniform(-0.15, 0.15)])
        robot.set_body_pose("trash_bin", np.array([*can, BIN_HALF[2] + 0.001]))
        robot.set_joint_position("trash_bin_lid", 0.0)
        robot.set_joint_spring("trash_bin_lid", stiffness=20.0, rest=0.0)
        place_clear_of(robot, rng, extra, can)
        episode = Episode(instruction=self.instruction(None), target="trash_bin")
        episode.colors = colors
        return episode

    def instruction(self, episode: Episode | None) -> str:
        return "open the trashcan"

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        pressed = robot.joint_position("trash_bin_lid") < self.UNLATCH_RAD
        if not episode.progress.get("unlatched") and pressed and self.in_latch_zone(robot):
            episode.progress["unlatched"] = True
            robot.set_joint_spring("trash_bin_lid", stiffness=0.6, rest=self.OPEN_RAD)
        elif episode.progress.get("unlatched") and robot.joint_position("trash_bin_lid") < self.OPENED_RAD:
            robot.settle(300)  # the time the spring takes to open it, unless something holds it down

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return robot.joint_position("trash_bin_lid") > self.OPENED_RAD

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _press_to_open(env, "trash_bin_lid")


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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _stamp(env)


class DrawLineTask(Task):
    """Novel: start holding a board marker and draw a line on the whiteboard: vertically (away from
    the robot), horizontally, or from one printed shape to the other (Appendix H).

    The ink is a rule: while the marker's tip is within 5 mm of the board's height, each step's
    motion leaves a straight stroke on the part of it over the board, and strokes that follow each
    other make one line; running off the board's edge ends the line there, and a vertical or
    horizontal line that runs over an edge does not count (an arm swept across the board draws one).
    """

    name, max_steps = "draw_line", 30
    objects = ()
    TIP_BELOW_TCP = 0.02 + MARKER_HALF_LENGTH
    CONTACT_M = 0.005
    MIN_LENGTH_M, MAX_ANGLE_DEG, ENDPOINT_M = 0.08, 15.0, 0.03

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = fixtures_and_distractors(robot, rng, ("whiteboard", "marker"), (), distractors)
        board = np.array([rng.uniform(0.47, 0.53), rng.uniform(-0.06, 0.06)])
        robot.set_body_pose("whiteboard", np.array([*board, BOARD_HALF[2] + 0.001]))
        start_in_gripper(robot, "marker", 0.02)
        place_clear_of(robot, rng, extra, board, clearance=np.array(BOARD_HALF[:2]))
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
            board, half = robot.body_pose("whiteboard")[0][:2], np.array(BOARD_HALF[:2]) - 1e-6
            for line in lines:
                if any(np.any(np.abs(end - board) >= half) for end in (line[0], line[-1])):
                    continue  # over the board's edge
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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _draw_line(env)


class EraseWhiteboardTask(Task):
    """Novel: find the doodle on the whiteboard, grasp the eraser and wipe the doodle off (Appendix H).

    The doodle is a winding line of ink dots; the erasing is a rule: a dot disappears when the held
    eraser's face passes over it within 5 mm of the board.
    """

    name, max_steps = "erase_whiteboard", 50
    objects = ()
    DOTS, CONTACT_M = 10, 0.005

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = fixtures_and_distractors(robot, rng, ("whiteboard", "eraser"), ("eraser",), distractors)
        board = np.array([rng.uniform(0.5, 0.55), rng.uniform(-0.06, 0.06)])
        robot.set_body_pose("whiteboard", np.array([*board, BOARD_HALF[2] + 0.001]))
        side = float(rng.choice([-1.0, 1.0]))  # the eraser lies left or right of the board
        eraser = np.array([rng.uniform(0.4, 0.5), board[1] + side * (BOARD_HALF[1] + 0.045)])
        robot.set_body_pose("eraser", np.array([*eraser, ERASER_HALF[2] + 0.001]))
        place_clear_of(robot, rng, extra, board, clearance=np.array(BOARD_HALF[:2]), taken=(eraser,))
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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _erase(env)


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
        extra, colors = fixtures_and_distractors(robot, rng, ("scoop", "bowl"), ("bowl",), distractors)
        robot.set_color("bowl", (0.75, 0.75, 0.78, 1))
        bowl = np.array([rng.uniform(0.4, 0.52), rng.uniform(-0.18, 0.18)])  # tilted 90 degrees, the arm reaches 60 cm
        robot.set_body_pose("bowl", np.array([*bowl, BOWL_HALF_HEIGHT + 0.001]))
        start_in_gripper(robot, "scoop", 0.02)
        place_clear_of(robot, rng, extra, bowl, clearance=0.15)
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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _pour(env)


class OpenCabinetTask(Task):
    """Novel: a cabinet stands somewhere on the table with its door towards the robot; tilt the arm
    to face the door, grasp the upright handle and pull the door open (Appendix H).

    The door turns on a MuJoCo hinge. Holding its handle is a simplification like the grasp: once
    the fingers close on it, the door stops colliding and turns to the hinge angle that brings the
    handle nearest the hand, until the fingers open. It counts as open at 40 degrees once the handle
    has been held (the paper: "pick up the cabinet handle"); a door knocked open does not count.
    """

    name, max_steps = "open_cabinet", 40
    objects = ()
    OPEN_RAD = np.radians(40)

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = fixtures_and_distractors(robot, rng, ("cabinet",), (), distractors)
        cabinet = np.array([rng.uniform(0.58, 0.64), rng.uniform(-0.1, 0.12)])
        robot.set_body_pose("cabinet", np.array([*cabinet, CABINET_HALF[2] + 0.001]))
        robot.turn_body("cabinet", float(rng.uniform(-0.25, 0.25)))
        robot.set_joint_position("cabinet_door", 0.0)
        # Clear of the cabinet and of the space in front of it, where the arm reaches for the handle.
        place_clear_of(robot, rng, extra, cabinet - np.array([0.12, 0]), clearance=np.array([0.2, 0.13]))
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

    def after_step(self, robot: TabletopRobot, episode: Episode) -> None:
        episode.progress["handle_held"] = episode.progress.get("handle_held") or robot.held_handle is not None

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        opened = robot.joint_position("cabinet_door") > self.OPEN_RAD
        return bool(opened and episode.progress.get("handle_held"))

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from _open_door(env)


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
        return bool(around and cup_standing(robot, episode.target, upside_down=True))

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target, reference = env.episode.target, env.episode.reference
        if env.episode.progress["upside_down"]:
            yield from pick_up(env, target)
        else:
            yield from grasp_and_turn_over(env, target)
        yield from put_down_on(env, reference, target, on_top=False)
