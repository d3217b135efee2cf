"""The 18 tasks: each success rule, on a scripted success and on the failures it must reject."""

from __future__ import annotations

import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_clip_rt.data.operator import ScriptedOperator
from lerobot_clip_rt.data.teleop import TeleopConfig
from lerobot_clip_rt.data.translate import OfflineTranslator
from lerobot_clip_rt.demo import DemoConfig
from lerobot_clip_rt.envs.scene import BOARD_HALF, CUP_HALF_HEIGHT, ERASER_HALF, STAMP_HALF, TISSUE_HALF
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.envs.tasks import TASK_SETS, TASKS, UPSIDE_DOWN_WXYZ
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.vocabulary import GRIPPER_CLOSE, GRIPPER_KEEP, GRIPPER_OPEN, LOOKUP_TABLE, PRIMITIVE_TEXTS


def _primitive(text: str) -> np.ndarray:
    return LOOKUP_TABLE[PRIMITIVE_TEXTS.index(text)].copy()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_task_success_on_a_scripted_success_and_a_failure(task):
    env = TabletopEnv(task)
    env.reset(seed=15)
    assert not env.task.success(env.robot, env.episode), "a fresh scene must not count as solved"
    # Failure: wander away from the objects for the whole budget.
    for _ in range(4):
        env.step(_primitive("move arm back by 5cm"))
        env.step(_primitive("raise arm up by 5cm"))
    assert not env.task.success(env.robot, env.episode)
    # Success: the scripted operator solves the same scene.
    env.reset(seed=15)
    operator, translator = ScriptedOperator(random.Random(0)), OfflineTranslator()
    operator.reset(env)
    success = False
    for _ in range(env.episode_length):
        text = operator.next_supervision(env)
        if text == "done":
            break
        _, _, success, _, _ = env.step(translator.translate(text).action)
    assert success, f"{task}: {env.task_description} not solved"
    env.close()


def _go(env: TabletopEnv, point: np.ndarray, gripper: float = GRIPPER_KEEP) -> None:
    """Straight to ``point`` in steps of at most 20 cm per axis (the env takes any 8D delta)."""
    for _ in range(10):
        delta = point - env.robot.tcp_pose()[0]
        if np.abs(delta).max() < 0.003:
            break
        env.step(np.array([*np.clip(delta, -0.2, 0.2), 0, 0, 0, 0, GRIPPER_KEEP]))
    if gripper != GRIPPER_KEEP:
        env.step(np.array([0, 0, 0, 0, 0, 0, 0, gripper]))


def test_slide_counts_only_an_object_moved_along_the_table():
    def run(carry_height: float) -> bool:
        env.reset(seed=4)
        die, cup = (env.robot.body_pose(b)[0] for b in (env.episode.target, env.episode.reference))
        _go(env, np.array([*die[:2], 0.15]))
        _go(env, die + np.array([0, 0, 0.005]), gripper=GRIPPER_CLOSE)
        _go(env, die + np.array([0, 0, 0.005 + carry_height]))
        beside = cup - np.array([np.copysign(0.06, cup[0] - die[0]), 0, 0])
        _go(env, np.array([beside[0], die[1], die[2] + 0.005 + carry_height]))
        _go(env, np.array([beside[0], beside[1], die[2] + 0.005 + carry_height]))
        _go(env, np.array([*beside[:2], die[2] + 0.005]), gripper=GRIPPER_OPEN)
        return env.task.success(env.robot, env.episode)

    env = TabletopEnv("slide", observation_width=32, observation_height=32, distractors=0)
    assert run(carry_height=0.0), "slid along the table next to the reference"
    assert not run(carry_height=0.1), "carried over and put down next to it: not a slide"
    assert env.episode.peak_lift > 0.09
    env.close()


def test_the_tissue_is_grasped_only_with_the_fingers_across_it_and_pulled_out_upwards():
    env = TabletopEnv("pull", observation_width=32, observation_height=32, distractors=0)
    env.reset(seed=7)
    tissue = env.robot.body_pose("tissue")[0]
    grasp = np.array([*tissue[:2], tissue[2] + TISSUE_HALF[2] - 0.035])
    thin_axis, opening = env.robot.body_pose("tissue")[1][:, 0], env.robot.tcp_pose()[1][:, 0]
    assert abs(thin_axis @ opening) < 0.1, "seed 7 starts with the fingers along the tissue"
    _go(env, np.array([*tissue[:2], 0.15]))
    _go(env, grasp, gripper=GRIPPER_CLOSE)
    assert env.robot.attached is None, "fingers along the sheet close on nothing"
    # The scripted operator turns the gripper first, then grasps and pulls.
    env.reset(seed=7)
    operator, translator = ScriptedOperator(random.Random(0)), OfflineTranslator()
    operator.reset(env)
    said = []
    while (text := operator.next_supervision(env)) != "done":
        said.append(text)
        env.step(translator.translate(text).action)
    assert any("rotate" in text or "turn" in text or "twist" in text for text in said[:3]), said
    assert env.robot.attached == "tissue" and env.task.success(env.robot, env.episode)
    env.close()


def test_plates_are_too_wide_to_grasp():
    env = TabletopEnv("move", observation_width=32, observation_height=32, distractors=0)
    env.reset(seed=1)
    plate = env.robot.body_pose(env.episode.reference)[0]
    _go(env, np.array([*plate[:2], 0.15]))
    _go(env, plate + np.array([0, 0, 0.005]), gripper=GRIPPER_CLOSE)
    assert env.robot.attached is None
    env.close()


def test_task_sets_name_the_papers_sets():
    common = ["point", "pick", "place", "push", "move", "knock_over", "flip", "slide", "pull"]
    assert TeleopConfig(tasks=["common"]).tasks == common
    assert TeleopConfig(tasks=["point", "common"]).tasks == common
    novel = [
        "draw_line",
        "pour",
        "open_cabinet",
        "play_car",
        "close_laptop",
        "erase_whiteboard",
        "open_trashcan",
        "stamp",
        "hide",
    ]
    assert DemoConfig(tasks=["common", "novel"]).tasks == [*common, *novel]
    assert sorted(TASK_SETS["common"] + TASK_SETS["novel"]) == sorted(TASKS)
    with pytest.raises(ConfigError, match="or a set"):
        TeleopConfig(tasks=["fly"])


def test_the_pull_back_car_drives_off_only_after_being_pulled_back_and_let_go():
    def play(move_along_heading: float) -> bool:
        env.reset(seed=3)
        car, heading = env.robot.body_pose("car")[0], env.robot.heading("car")
        _go(env, np.array([*car[:2], 0.15]))
        _go(env, car + np.array([0, 0, 0.005]), gripper=GRIPPER_CLOSE)
        _go(env, env.robot.tcp_pose()[0] + move_along_heading * heading, gripper=GRIPPER_OPEN)
        return env.task.success(env.robot, env.episode)

    env = TabletopEnv("play_car", observation_width=32, observation_height=32, distractors=0)
    assert play(-0.08), "pulled back 8 cm and released: it drives off"
    assert np.linalg.norm(env.robot.body_pose("car")[0][:2] - env.episode.progress["released_at"][:2]) > 0.1
    assert not play(-0.01), "1 cm is not enough to wind it up"
    assert not play(+0.08), "pushed forward by hand, it does not drive on its own"
    env.close()


def test_the_press_to_open_trashcan_opens_only_after_its_latch_is_pressed_down():
    def press(depth: float, from_hinge: float = 0.11, across: float = 0.0) -> bool:
        env.reset(seed=2)
        hinge, rotation = env.robot.body_pose("trash_bin_lid")
        spot = hinge + rotation @ np.array([-from_hinge, across, 0.01])
        env.step(np.array([0, 0, 0, 0, 0, 0, 0, GRIPPER_CLOSE]))
        _go(env, spot + np.array([0, 0, 0.06]))
        _go(env, spot - np.array([0, 0, depth]))
        pressed = env.robot.joint_position("trash_bin_lid") < env.task.UNLATCH_RAD
        _go(env, spot + np.array([0, 0, 0.15]))
        return pressed, env.task.success(env.robot, env.episode)

    env = TabletopEnv("open_trashcan", observation_width=32, observation_height=32, distractors=0)
    assert press(-0.01) == (False, False), "coming down to 1 cm above the lid does not unlatch it"
    assert press(0.005) == (True, True), "pressed down at the latch and let go, it springs open"
    assert press(0.005, from_hinge=0.05) == (True, False), "pressed down near the hinge: no latch there"
    assert press(0.005, across=0.065) == (True, False), "pressed down at the front corner, beside the latch"
    env.close()


def test_a_cabinet_door_knocked_open_without_holding_its_handle_does_not_count():
    env, _ = _seed_with("open_cabinet", lambda env: True)
    env.robot.set_joint_position("cabinet_door", np.radians(60))
    env.step(np.array([0, 0, 0.01, 0, 0, 0, 0, GRIPPER_KEEP]))
    assert env.robot.joint_position("cabinet_door") > env.task.OPEN_RAD
    assert not env.task.success(env.robot, env.episode), "open, but the handle was never held"
    env.close()


def test_knock_over_counts_a_cup_tipped_out_of_the_hand_not_one_pushed_over():
    env, _ = _seed_with("knock_over", lambda env: True)
    cup = env.robot.body_pose(env.episode.target)[0]
    top = cup[2] + CUP_HALF_HEIGHT
    env.step(np.array([0, 0, 0, 0, 0, 0, 0, GRIPPER_CLOSE]))
    _go(env, cup + np.array([-0.075, 0, 0.15]))
    _go(env, np.array([cup[0] - 0.075, cup[1], top - 0.025]))
    _go(env, env.robot.tcp_pose()[0] + np.array([0.15, 0, 0]))  # push it over with the closed fingers
    tilt = np.degrees(np.arccos(abs(env.robot.body_pose(env.episode.target)[1][2, 2])))
    assert tilt > 60 and not env.episode.grasped, "the cup lies on its side, never held"
    assert not env.task.success(env.robot, env.episode), "pushed over is not knocked over from the hand"
    env.close()


def test_close_laptop_does_not_count_a_laptop_shoved_across_the_table():
    env, _ = _seed_with("close_laptop", lambda env: True)
    stood_at = env.robot.body_pose("laptop")[0]
    env.robot.set_joint_position("laptop_lid", 0.0)
    env.robot.settle(1)
    assert env.task.success(env.robot, env.episode), "shut where it stands"
    env.robot.set_body_pose("laptop", stood_at + np.array([0.05, 0, 0]))
    env.robot.settle(1)
    assert not env.task.success(env.robot, env.episode), "shut, but 5 cm from where it stood"
    env.close()


def _seed_with(task: str, accept) -> tuple[TabletopEnv, int]:
    """An env of ``task`` and the first seed whose episode ``accept(env)`` takes."""
    env = TabletopEnv(task, observation_width=32, observation_height=32, distractors=0)
    seed = next(seed for seed in range(100) if env.reset(seed=seed) and accept(env))
    env.reset(seed=seed)
    return env, seed


@pytest.mark.parametrize("mode", ["next to", "on", "between"])
def test_the_stamp_prints_where_it_is_pressed_down_and_only_the_right_place_counts(mode):
    def stamp_at(spot: np.ndarray) -> bool:
        env.reset(seed=seed)
        stamp = env.robot.body_pose("stamp")[0]
        _go(env, np.array([*stamp[:2], 0.15]))
        _go(env, stamp + np.array([0, 0, 0.005]), gripper=GRIPPER_CLOSE)
        assert env.robot.attached == "stamp" and env.episode.progress["prints"] == [], "grasping is no press"
        _go(env, np.array([*spot, 0.15]))
        surface = env.task.surface_height(env.robot, env.episode, spot)
        _go(env, np.array([*spot, surface + STAMP_HALF[2] + 0.005 - 0.002]))
        _go(env, np.array([*spot, 0.15]))
        assert len(env.episode.progress["prints"]) == 1
        return env.task.success(env.robot, env.episode)

    env, seed = _seed_with("stamp", lambda env: env.episode.progress["mode"] == mode)
    assert env.task_description.startswith(f"stamp {mode} the ")
    reference = env.robot.body_pose(env.episode.reference)[0][:2]
    other = env.robot.body_pose(env.episode.progress["other"])[0][:2]
    right = {"next to": _stamp_spot_beside(reference, other), "on": reference, "between": (reference + other) / 2}
    assert stamp_at(right[mode]), f"{env.task_description}: stamped at the right place"
    ink = env.robot.model.geom("ink0")
    assert np.linalg.norm(env.robot.data.geom_xpos[ink.id][:2] - right[mode]) < 0.01, "the print shows where"
    wrong = reference + 0.5 * (right[mode] - reference) if mode == "next to" else reference + (reference - other) / 2
    assert not stamp_at(np.clip(wrong, [0.3, -0.3], [0.7, 0.3])), "stamped beside the asked place"
    env.close()


def _stamp_spot_beside(reference: np.ndarray, other: np.ndarray) -> np.ndarray:
    away = (reference - other) / np.linalg.norm(reference - other)
    return reference + 0.07 * away


def test_hide_needs_the_cup_upside_down_over_the_toy_and_let_go():
    def put_cup(offset: np.ndarray, release: bool = True) -> bool:
        env.reset(seed=seed)
        cup, toy = (env.robot.body_pose(b)[0] for b in (env.episode.target, env.episode.reference))
        _go(env, np.array([*cup[:2], 0.15]))
        _go(env, cup + np.array([0, 0, 0.005]), gripper=GRIPPER_CLOSE)
        _go(env, np.array([*(toy[:2] + offset), 0.15]))
        tip_to_rim = env.robot.tcp_pose()[0][2] - env.robot.body_pose(env.episode.target)[0][2] + 0.04
        _go(env, np.array([*(toy[:2] + offset), tip_to_rim + 0.008]), gripper=GRIPPER_OPEN if release else GRIPPER_KEEP)
        return env.task.success(env.robot, env.episode)

    env, seed = _seed_with("hide", lambda env: env.episode.progress["upside_down"])
    assert env.task_description.startswith("hide the ") and " toy bear with the " in env.task_description
    assert env.robot.body_pose(env.episode.target)[1][2, 2] < -0.9, "this scene's cup starts upside down"
    assert put_cup(np.zeros(2)), "set down over the toy"
    assert not put_cup(np.array([0.0, 0.08])), "set down beside the toy"
    assert not put_cup(np.zeros(2), release=False), "still held over it"
    env.close()


@pytest.mark.parametrize("task", ["flip", "hide"])
@pytest.mark.parametrize("upside_down", [False, True])
def test_the_operator_turns_the_cup_over_by_a_side_grasp_when_it_must(task, upside_down):
    """Flip turns the cup over from either start; hide turns an upright cup over before covering the
    toy and lifts one already upside down from above."""
    env, seed = _seed_with(task, lambda env: env.episode.progress["upside_down"] == upside_down)
    assert (env.robot.body_pose(env.episode.target)[1][2, 2] < 0) == upside_down
    operator, translator, said = ScriptedOperator(random.Random(seed)), OfflineTranslator(), []
    operator.reset(env)
    while (text := operator.next_supervision(env)) != "done" and len(said) < env.episode_length:
        said.append(text)
        env.step(translator.translate(text).action)
    assert env.task.success(env.robot, env.episode), f"{env.task_description}: not solved by {said}"
    ends_upside_down = env.robot.body_pose(env.episode.target)[1][2, 2] < -0.9
    assert ends_upside_down == (task == "hide" or not upside_down)
    side_grasp = any(text.startswith("roll") for text in said)
    assert side_grasp == (task == "flip" or not upside_down), said
    env.close()


def test_flip_counts_only_a_cup_turned_over_standing_and_let_go():
    env, _ = _seed_with("flip", lambda env: not env.episode.progress["upside_down"])
    cup, position = env.episode.target, env.robot.body_pose(env.episode.target)[0]
    lying = Rotation.from_euler("x", 90, degrees=True).as_quat(scalar_first=True)
    for quat, solved in ((None, False), (lying, False), (UPSIDE_DOWN_WXYZ, True)):
        env.robot.set_body_pose(cup, position, quat)
        env.robot.settle()
        assert env.task.success(env.robot, env.episode) == solved, quat
    env.robot.set_body_pose(cup, position + np.array([0, 0, 0.1]), UPSIDE_DOWN_WXYZ)
    env.robot.settle(1)  # one physics step: the pose is read back, the cup has not fallen yet
    assert not env.task.success(env.robot, env.episode), "turned over but in the air"
    env.close()


def test_the_marker_draws_where_its_tip_touches_the_board_and_the_line_is_judged():
    env = TabletopEnv("draw_line", observation_width=32, observation_height=32, distractors=0)

    def draw(seed: int, start: np.ndarray, end: np.ndarray, lift_by: float = 0.0) -> bool:
        env.reset(seed=seed)
        tip_above_board = env.task.TIP_BELOW_TCP + env.task.board_top(env.robot) - 0.002 + lift_by
        _go(env, np.array([*start, 0.2]))
        _go(env, np.array([*start, tip_above_board]))
        _go(env, np.array([*end, tip_above_board]))
        _go(env, np.array([*end, 0.2]))
        return env.task.success(env.robot, env.episode)

    seed = next(s for s in range(100) if env.reset(seed=s) and env.episode.progress["mode"] == "vertically")
    board, forward, left = env.robot.body_pose("whiteboard")[0][:2], np.array([0.05, 0]), np.array([0, 0.05])
    assert env.task_description == "draw a line vertically on the whiteboard"
    assert draw(seed, board - forward, board + forward), "a 10 cm line away from the robot"
    assert len(env.episode.progress["lines"]) == 1 and env.robot.ink_used >= 1, "it left ink"
    assert not draw(seed, board - left, board + left), "a horizontal line"
    assert not draw(seed, board - forward, board + forward, lift_by=0.02), "the tip 2 cm above the board"
    assert env.episode.progress["lines"] == [] and env.robot.ink_used == 0
    seed = next(s for s in range(100) if env.reset(seed=s) and env.episode.progress["mode"] == "from")
    (a, _), (b, _) = env.episode.progress["shapes"].values()
    assert env.task_description.startswith("draw a line from the ")
    assert draw(seed, a, b), "from the first shape to the second"
    assert not draw(seed, b, a), "the other way round"
    env.close()


def test_a_stroke_that_runs_off_the_board_ends_at_its_edge_and_does_not_count():
    env, _ = _seed_with("draw_line", lambda env: env.episode.progress["mode"] == "horizontally")
    board, half = env.robot.body_pose("whiteboard")[0][:2], np.array(BOARD_HALF[:2])
    height = env.task.TIP_BELOW_TCP + env.task.board_top(env.robot) - 0.002
    _go(env, np.array([*board, 0.2]))
    _go(env, np.array([*board, height]))
    _go(env, np.array([board[0], board[1] + half[1] + 0.06, height]))
    (line,) = env.episode.progress["lines"]
    np.testing.assert_allclose(line[-1], [board[0], board[1] + half[1]], atol=0.005)
    assert np.linalg.norm(line[-1] - line[0]) > env.task.MIN_LENGTH_M, "long enough, and horizontal"
    assert not env.task.success(env.robot, env.episode), "a line over the board's edge does not count"
    env.close()


def test_the_eraser_wipes_off_only_the_dots_it_passes_over_on_the_board():
    env = TabletopEnv("erase_whiteboard", observation_width=32, observation_height=32, distractors=0)

    def wipe(seed: int, y_from: float, y_to: float, above_board: float = -0.002) -> np.ndarray:
        env.reset(seed=seed)
        eraser, dots = env.robot.body_pose("eraser")[0], env.episode.progress["dots"]
        _go(env, np.array([*eraser[:2], 0.15]))
        _go(env, eraser + np.array([0, 0, 0.005]), gripper=GRIPPER_CLOSE)
        assert env.robot.attached == "eraser"
        x = (dots[:, 0].min() + dots[:, 0].max()) / 2
        _go(env, np.array([x, y_from, 0.15]))
        tip_to_face = env.robot.tcp_pose()[0][2] - env.robot.body_pose("eraser")[0][2] + ERASER_HALF[2]
        height = env.robot.body_pose("whiteboard")[0][2] + BOARD_HALF[2]
        _go(env, np.array([x, y_from, height + tip_to_face + above_board]))
        _go(env, np.array([x, y_to, height + tip_to_face + above_board]))
        return env.episode.progress["erased"].copy()

    env.reset(seed=3)
    dots = env.episode.progress["dots"]
    low, high = dots[:, 1].min(), dots[:, 1].max()
    assert env.task_description == "erase the whiteboard"
    assert wipe(3, low - 0.02, high + 0.02).all() and env.task.success(env.robot, env.episode)
    half_way = wipe(3, low - 0.02, (low + high) / 2)
    assert 0 < half_way.sum() < len(dots) and not env.task.success(env.robot, env.episode)
    assert not wipe(3, low - 0.02, high + 0.02, above_board=0.02).any(), "held 2 cm above the board"
    env.close()


def test_the_scoop_pours_only_once_tilted_past_60_degrees_and_the_food_must_land_in_the_bowl():
    env = TabletopEnv("pour", observation_width=32, observation_height=32, distractors=0)
    tilt_down_45 = _primitive("tilt arm down 45 degrees")

    def pour_at(offset: np.ndarray, tilts: int) -> bool:
        env.reset(seed=5)
        over_the_bowl = next(env.task.plan(env)).target()  # the scripted operator's first sub-goal
        _go(env, over_the_bowl + np.array([*offset, 0]))
        for _ in range(tilts):
            env.step(tilt_down_45)
        return env.task.success(env.robot, env.episode)

    env.reset(seed=5)
    assert env.robot.attached == "scoop"
    assert env.task_description == "pour the dog food into the bowl"
    assert not pour_at(np.zeros(2), tilts=1) and not env.episode.progress["poured"], "45 degrees keeps it in"
    assert pour_at(np.zeros(2), tilts=2), "90 degrees over the bowl"
    assert not pour_at(np.array([0.0, 0.15]), tilts=2) and env.episode.progress["poured"], "poured beside it"
    env.close()


def test_the_cabinet_door_opens_only_when_its_handle_is_held_and_pulled():
    def pull(close_on_handle: bool) -> float:
        env.reset(seed=4)
        for _ in range(2):
            env.step(_primitive("tilt arm up 45 degrees"))
        assert abs(env.robot.tcp_pose()[1][:, 2] @ [1, 0, 0]) > 0.99, "the tool points at the door"
        handle = env.task.handle(env.robot)
        _go(env, handle - np.array([0.08, 0, 0]))
        _go(env, handle, gripper=GRIPPER_CLOSE if close_on_handle else GRIPPER_KEEP)
        assert (env.robot.held_handle == "cabinet_handle") == close_on_handle
        _go(env, handle - np.array([0.15, -0.05, 0]))
        return env.robot.joint_position("cabinet_door")

    env = TabletopEnv("open_cabinet", observation_width=32, observation_height=32, distractors=0)
    assert pull(close_on_handle=True) > np.radians(40) and env.task.success(env.robot, env.episode)
    assert env.task_description == "open the cabinet"
    env.step(np.array([0, 0, 0, 0, 0, 0, 0, GRIPPER_OPEN]))
    assert env.robot.held_handle is None
    assert pull(close_on_handle=False) < np.radians(5), "open fingers slide off the handle"
    assert not env.task.success(env.robot, env.episode)
    env.close()


def test_the_target_option_names_another_object_of_the_same_scene_where_any_would_do():
    env = TabletopEnv("pick", observation_width=32, observation_height=32, distractors=2)
    env.reset(seed=3)
    poses = {b: env.robot.body_pose(b)[0].round(6).tolist() for b in env.episode.colors}
    targets = set()
    for k in range(env.target_choices):
        env.reset(seed=3, options={"target": k})
        assert {b: env.robot.body_pose(b)[0].round(6).tolist() for b in env.episode.colors} == poses
        assert env.task_description == f"pick the {env.episode.describe(env.episode.target)}"
        targets.add(env.episode.target)
    assert targets == set(poses)
    knock_over = TabletopEnv("knock_over", observation_width=32, observation_height=32, distractors=2)
    with pytest.raises(ValueError, match="only the object it draws as its target"):
        knock_over.reset(seed=3, options={"target": 1})
