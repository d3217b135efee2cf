"""The paper's nine Common tasks (Appendix H): Point, Pick, Place, Push, Move, Knock Over, Flip,
Slide and Pull. Each task class draws its scene, phrases the instruction, judges success and
plans the scripted operator's sub-goals (``plan``, built from ``lerobot_clip_rt.envs.skills``)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from lerobot_clip_rt.envs.scene import (
    DIE_HALF,
    PLATE_HALF_HEIGHT,
    PLATE_RADIUS,
    TISSUE_BOX_HALF,
    TISSUE_HALF,
    WALL,
)
from lerobot_clip_rt.envs.skills import (
    SAFE_HEIGHT,
    Gripper,
    Reach,
    SubGoal,
    Turn,
    above,
    body_position,
    grasp,
    grasp_and_tip_over,
    grasp_and_turn_over,
    lift,
    onto_axis,
    pick_up,
    put_down_on,
    tcp_above_bottom,
    top_of,
)
from lerobot_clip_rt.envs.tasks.base import (
    KIND_OF,
    REST_HEIGHT,
    CupTask,
    Episode,
    Task,
    cup_standing,
    fixtures_and_distractors,
    placements,
    start_in_gripper,
)

if TYPE_CHECKING:  # the tasks only call the robot and env they are given; no MuJoCo import for their names
    from lerobot_clip_rt.envs.robot import TabletopRobot
    from lerobot_clip_rt.envs.tabletop import TabletopEnv


def _xy_distance(robot: TabletopRobot, a: str, b: str) -> float:
    return float(np.linalg.norm(robot.body_pose(a)[0][:2] - robot.body_pose(b)[0][:2]))


def _resting(robot: TabletopRobot, body: str) -> bool:
    return robot.attached != body and robot.body_pose(body)[0][2] < REST_HEIGHT[KIND_OF[body]] + 0.03


def _resting_on(robot: TabletopRobot, body: str, plate: str) -> bool:
    height = robot.body_pose(body)[0][2] - robot.body_pose(plate)[0][2]
    on_top = height < REST_HEIGHT[KIND_OF[body]] + 2 * PLATE_HALF_HEIGHT + 0.02
    return robot.attached != body and _xy_distance(robot, body, plate) < PLATE_RADIUS and on_top


PUSH_PASSES = 3
"""Rounds of pushing: a die that slid off the closed fingers is pushed again from where it stopped."""


def _push_legs(env: TabletopEnv, body: str, reference: str) -> Iterator[Reach | Gripper]:
    """Close the fingers into a paddle, then push along x and then along y from behind."""
    yield Gripper(open=False)
    for axis in (0, 1):
        gap = body_position(env, reference)[axis] - body_position(env, body)[axis]
        if abs(gap) < 0.03:
            continue
        sign = np.sign(gap)

        def behind(axis: int = axis, sign: float = sign) -> np.ndarray:
            point = body_position(env, body).copy()
            point[axis] -= sign * (DIE_HALF + 0.035)
            return np.array([*point[:2], SAFE_HEIGHT])

        yield Reach(behind)
        yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], 0.015]))

        def through(axis: int = axis, sign: float = sign) -> np.ndarray:
            point = env.robot.tcp_pose()[0].copy()
            point[axis] = body_position(env, reference)[axis] - sign * (2 * DIE_HALF + 0.03)
            return point

        yield Reach(through)
        yield lift(env)


def _flip(env: TabletopEnv, cup: str) -> Iterator[Reach | Gripper | Turn]:
    """Turn the cup over and lay it down where it is."""
    yield from grasp_and_turn_over(env, cup)
    yield Reach(lambda: np.array([*env.robot.tcp_pose()[0][:2], tcp_above_bottom(env, cup) + 0.008]))
    yield Gripper(open=True)


def _slide_to(env: TabletopEnv, body: str, reference: str) -> Iterator[Reach | Gripper]:
    """Grasp at table height, slide it to 6 cm short of the reference, let go."""
    yield from grasp(env, body)

    def short_of_reference(keep_y: bool) -> np.ndarray:
        tcp = env.robot.tcp_pose()[0]
        gap = body_position(env, reference)[0] - body_position(env, body)[0]
        x = body_position(env, reference)[0] - np.copysign(0.06, gap)
        return np.array([x, tcp[1] if keep_y else body_position(env, reference)[1], tcp[2]])

    # Along x first, then along y 6 cm off the reference: the fingers, which stick out along y,
    # then pass it instead of pushing it away.
    yield Reach(lambda: short_of_reference(keep_y=True))
    yield Reach(lambda: short_of_reference(keep_y=False))
    yield Gripper(open=True)
    yield lift(env)


def _turn_across(env: TabletopEnv, sheet: str) -> float:
    """Gripper rotation that brings the fingers' opening axis onto the sheet's thin axis (either way)."""
    opening, thin = env.robot.tcp_pose()[1][:2, 0], env.robot.body_pose(sheet)[1][:2, 0]
    angle = float(np.arctan2(opening[0] * thin[1] - opening[1] * thin[0], opening @ thin))
    return -onto_axis(angle)  # positive gripper rotation turns the tool clockwise seen from above


def _pull_out(env: TabletopEnv, sheet: str) -> Iterator[Reach | Gripper | Turn]:
    yield Gripper(open=True)
    yield Turn(lambda: _turn_across(env, sheet))
    yield above(env, sheet, SAFE_HEIGHT)

    def into_the_sheet() -> np.ndarray:
        position = body_position(env, sheet)
        return np.array([*position[:2], position[2] + TISSUE_HALF[2] - 0.035])

    yield Reach(into_the_sheet)
    yield Gripper(open=False)
    yield Reach(lambda: env.robot.tcp_pose()[0] + np.array([0, 0, 0.12]))


class PointTask(Task):
    name, max_steps = "point", 20
    any_object_is_target = True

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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target = env.episode.target
        yield Reach(lambda: np.array([*body_position(env, target)[:2], top_of(env, target) + 0.04]))


class PickTask(Task):
    name, max_steps = "pick", 25
    any_object_is_target = True

    def _kinds(self, rng: np.random.Generator) -> tuple[str, ...]:
        return (str(rng.choice(["cup", "dice"])), "dice", "cup")

    def instruction(self, episode: Episode) -> str:
        return f"pick the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        height = robot.body_pose(episode.target)[0][2] - REST_HEIGHT[KIND_OF[episode.target]]
        return robot.attached == episode.target and height > 0.05

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target = env.episode.target
        yield from pick_up(env, target)


class PlaceTask(Task):
    """Starts with the object already in the closed gripper, as in the paper."""

    name, max_steps, objects = "place", 25, ("dice", "plate", "cup")
    needed = 2

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        episode = super().setup(robot, rng, distractors)
        start_in_gripper(robot, episode.target, -0.02)
        return episode

    def instruction(self, episode: Episode) -> str:
        return f"place the {episode.describe(episode.target)} on the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return _resting_on(robot, episode.target, episode.reference)

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target, reference = env.episode.target, env.episode.reference
        yield from put_down_on(env, reference, target)


class PushTask(Task):
    name, max_steps, objects = "push", 80, ("dice", "dice", "cup")
    needed = 2

    def instruction(self, episode: Episode) -> str:
        return f"push the {episode.describe(episode.target)} to the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return _resting(robot, episode.target) and _xy_distance(robot, episode.target, episode.reference) < 0.07

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target, reference = env.episode.target, env.episode.reference
        for _ in range(PUSH_PASSES):
            yield from _push_legs(env, target, reference)


class MoveTask(Task):
    """Pick the object up, carry it and put it down near the reference."""

    name, max_steps, objects = "move", 40, ("cup", "plate", "dice")
    needed = 2

    def instruction(self, episode: Episode) -> str:
        return f"move the {episode.describe(episode.target)} near the {episode.describe(episode.reference)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        near = _xy_distance(robot, episode.target, episode.reference) < PLATE_RADIUS + 0.05
        return episode.lifted and _resting(robot, episode.target) and near

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target, reference = env.episode.target, env.episode.reference
        yield from pick_up(env, target)
        yield from put_down_on(env, reference, target)


class KnockOverTask(Task):
    """Grasp the cup, tilt it in the hand and let go, so that it falls over (Appendix H). A cup
    pushed over without having been held does not count: a random walk of the arm does that."""

    name, max_steps, objects = "knock_over", 25, ("cup", "dice", "dice")

    def instruction(self, episode: Episode) -> str:
        return f"knock over the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        axis = robot.body_pose(episode.target)[1][:, 2]
        lying = np.degrees(np.arccos(np.clip(abs(axis[2]), 0, 1))) > 60
        return bool(lying and episode.grasped and robot.attached != episode.target)

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        yield from grasp_and_tip_over(env, env.episode.target)


class FlipTask(CupTask):
    """Turn the plastic cup over and lay it down (Appendix H's Flip). It starts upright or upside
    down at random, so the policy has to see which way up it stands. The sim flips no plates: a
    plain disc looks the same either way up."""

    name, max_steps, objects = "flip", 40, ("plastic cup", "dice")

    def instruction(self, episode: Episode) -> str:
        return f"flip the {episode.describe(episode.target)}"

    def success(self, robot: TabletopRobot, episode: Episode) -> bool:
        return cup_standing(robot, episode.target, upside_down=not episode.progress["upside_down"])

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target = env.episode.target
        yield from _flip(env, target)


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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target, reference = env.episode.target, env.episode.reference
        yield from _slide_to(env, target, reference)


class PullTask(Task):
    """A tissue stands in the slot of a tissue box (turned at random); turn the gripper so the
    fingers close across it, grasp it and pull it out upwards."""

    name, max_steps = "pull", 30
    objects = ()
    OUT_BY = 0.01

    def setup(self, robot: TabletopRobot, rng: np.random.Generator, distractors: int | None = None) -> Episode:
        extra, colors = fixtures_and_distractors(robot, rng, ("tissue", "tissue_box"), ("tissue_box",), distractors)
        box_xy, *others = placements(rng, 1 + len(extra))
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

    def plan(self, env: TabletopEnv) -> Iterator[SubGoal]:
        target = env.episode.target
        yield from _pull_out(env, target)
