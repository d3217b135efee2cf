"""Stochastic trajectory augmentation: invariants of Algorithm 1 and execution in the sim."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lerobot_clip_rt.data.augmentation import (
    AugmentConfig,
    AugmentedStep,
    augment,
    augment_demos,
    execute_in_sim,
    fingers_open_and_low,
    is_gripper_event,
    replay_demo,
    segment_bounds,
    segment_sums,
)
from lerobot_clip_rt.data.episodes import EpisodeWriter, Step, episode_directories, episode_meta, read_episode
from lerobot_clip_rt.data.teleop import TeleopConfig, collect
from lerobot_clip_rt.envs.robot import WORKSPACE_LOW
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, PRIMITIVE_TEXTS, MotionVocabulary, supervision_for


def _a(text: str) -> np.ndarray:
    return LOOKUP_TABLE[PRIMITIVE_TEXTS.index(text)]


DEMO = np.stack(
    [
        _a("move arm forward by 10cm"),
        _a("move arm forward by 5cm"),
        _a("move arm to the left by 20cm"),
        _a("lower arm by 10cm"),
        _a("rotate gripper 45 degrees clockwise"),
        _a("move arm back by 1cm"),  # reversal of x progress: a waypoint
        _a("lower arm by 5cm"),
        _a("close the gripper"),  # gripper change: a waypoint
        _a("raise arm up by 20cm"),
        _a("yaw arm 15 degrees counterclockwise"),
    ]
)


def test_waypoints_at_gripper_changes_and_progress_reversals():
    assert segment_bounds(DEMO) == [(0, 5), (5, 7), (7, 8), (8, 10)]
    assert is_gripper_event(DEMO[7]) and not is_gripper_event(DEMO[0])


@pytest.mark.parametrize("seed", range(20))
def test_augmentation_preserves_segment_sums_and_hides_deviations(seed):
    steps = augment(DEMO, random.Random(seed))
    executed = segment_sums(steps)
    for segment, (start, end) in enumerate(segment_bounds(DEMO)):
        np.testing.assert_allclose(executed[segment], DEMO[start:end, :7].sum(axis=0), atol=1e-6)
    deviations = [s for s in steps if s.kind == "deviation"]
    recoveries = [s for s in steps if s.kind == "recovery"]
    assert len(deviations) == len(recoveries) >= 1
    assert all(not s.recorded for s in deviations) and all(s.recorded for s in steps if s.kind != "deviation")
    for deviation, recovery in zip(deviations, recoveries, strict=True):
        np.testing.assert_allclose(recovery.action[:7], -deviation.action[:7])
    # Every recorded step is one primitive (single axis, table magnitude), so it has a supervision.
    recorded = np.stack([s.action for s in steps if s.recorded])
    assert (MotionVocabulary.default().match_actions(recorded) >= 0).all()
    assert [s.kind for s in steps if s.segment == 2] == ["gripper"]


def test_augmentation_is_seeded_and_diverse():
    first = [s.action.tolist() for s in augment(DEMO, random.Random(1))]
    assert first == [s.action.tolist() for s in augment(DEMO, random.Random(1))]
    assert any(first != [s.action.tolist() for s in augment(DEMO, random.Random(k))] for k in range(2, 6))


def test_the_rewalk_takes_the_largest_steps_in_a_new_order_and_keeps_the_demo_near_waypoints():
    actions = np.stack([_a(t) for t in ["move arm forward by 10cm", "move arm to the left by 10cm",
                                        "move arm forward by 10cm", "move arm forward by 5cm",
                                        "move arm forward by 1cm", "move arm to the left by 1cm",
                                        "move arm forward by 1cm"]])  # fmt: skip
    orders = set()
    for seed in range(10):
        steps = augment(actions, random.Random(seed))
        rewalk = [s.action for s in steps if s.kind == "diversify"]
        # The first 4 steps (forward 25 cm, left 10 cm) in the fewest steps of S: 10 + 10 + 5 and 10.
        assert sorted(np.abs(a[:3]).sum().round(3) for a in rewalk) == [0.05, 0.1, 0.1, 0.1]
        orders.add(tuple(int(np.flatnonzero(a[:3])[0]) for a in rewalk))
        # The last FINE_ACTIONS steps are the demo's, each right after a recovery that is recorded.
        kinds = [s.kind for s in steps]
        assert kinds[-9:] == ["deviation", "recovery", "fine"] * 3
        np.testing.assert_array_equal(np.stack([s.action for s in steps if s.kind == "fine"]), actions[-3:])
    assert len(orders) > 1, "the re-walk's order should vary with the seed"


@pytest.mark.parametrize("turned_first", [True, False])
def test_the_rewalk_turns_the_tool_where_the_demo_did(turned_first):
    """A level side grasp rolls the tool at the safe height before coming down (rolled low, the
    gripper hits the table); a pour tilts the tool once it is over the bowl."""
    turns = ["roll arm 90 degrees clockwise", "rotate gripper 90 degrees clockwise"]
    moves = ["lower arm by 10cm", "move arm to the left by 10cm", "move arm to the left by 5cm"]
    texts = [*turns, *moves] if turned_first else [*moves, *turns]
    actions = np.stack([_a(t) for t in [*texts, *["move arm to the left by 1cm"] * 3]])
    for seed in range(5):
        rewalk = [s for s in augment(actions, random.Random(seed)) if s.kind in ("diversify", "rotation")]
        kinds = [s.kind for s in rewalk]
        assert kinds == (["rotation"] * 2 + ["diversify"] * 3 if turned_first else ["diversify"] * 3 + ["rotation"] * 2)
        assert [s.action[3:7].tolist() for s in rewalk if s.kind == "rotation"] == [
            a[3:7].tolist() for a in actions if a[3:7].any()
        ]


GRASP = ["move arm forward by 10cm", "lower arm by 10cm", "lower arm by 1cm", "lower arm by 1cm",
         "lower arm by 1cm", "close the gripper", "raise arm up by 10cm"]  # fmt: skip
GRASP_HEIGHTS = [0.15, 0.15, 0.05, 0.04, 0.03, 0.02, 0.02]
"""The tool's height before each step of GRASP, from 15 cm over the object down to it."""


def _recorded(texts: list[str], heights: list[float]) -> list[Step]:
    return [Step(name=str(i), image_path=Path(f"{i}.png"), instruction="pick the red dice", supervision=text,
                 action=_a(text), prev_eef_pose=np.array([0.5, 0.0, z, 0, 0, 0]), eef_pose=np.zeros(6),
                 source="teleop") for i, (text, z) in enumerate(zip(texts, heights, strict=True))]  # fmt: skip


def test_open_fingers_are_low_only_below_10cm_and_before_they_close():
    marks = fingers_open_and_low(_recorded(GRASP, GRASP_HEIGHTS), starts_open=True)
    assert marks.tolist() == [False, False, True, True, True, True, False]
    # A task that starts holding an object (place) has closed fingers until they open.
    held = fingers_open_and_low(_recorded(["lower arm by 1cm", "open the gripper", "lower arm by 1cm"],
                                          [0.05, 0.04, 0.04]), starts_open=False)  # fmt: skip
    assert held.tolist() == [False, False, True]


def test_deviations_near_the_table_with_open_fingers_go_upwards():
    actions = np.stack([_a(t) for t in GRASP])
    marks = fingers_open_and_low(_recorded(GRASP, GRASP_HEIGHTS), starts_open=True)
    sideways_elsewhere = 0
    for seed in range(20):
        steps = augment(actions, random.Random(seed), marks)
        np.testing.assert_allclose(segment_sums(steps)[0], actions[:5, :7].sum(axis=0), atol=1e-6)
        # The first segment's deviations come before its three 1 cm steps down onto the object.
        low = [s.action for s in steps if s.kind == "deviation" and s.segment == 0]
        assert len(low) == 3 and all(d[2] > 0 and not d[:2].any() for d in low), low
        # Without the marks the same steps deviate sideways too.
        free = [s.action for s in augment(actions, random.Random(seed)) if s.kind == "deviation" and s.segment == 0]
        sideways_elsewhere += sum(bool(d[:2].any()) for d in free)
    assert sideways_elsewhere > 0
    # Leaving the table (the waypoint 10 cm above) no upward step leads away: a sideways one is taken.
    lift = np.stack([_a("raise arm up by 10cm")])
    steps = augment(lift, random.Random(0), np.array([True]))
    assert [s.kind for s in steps] == ["deviation", "recovery", "fine"] and steps[0].action[:2].any()


def test_deviations_with_an_object_held_low_back_off_the_way_it_came_and_never_go_down():
    slide = np.stack([_a(t) for t in ["move arm to the right by 10cm", "move arm to the right by 5cm",
                                      "move arm to the right by 1cm", "move arm to the right by 1cm"]])  # fmt: skip
    lift = np.stack([_a("raise arm up by 10cm")])
    for seed in range(20):
        steps = augment(slide, random.Random(seed), held_and_low=np.ones(len(slide), dtype=bool))
        np.testing.assert_allclose(segment_sums(steps)[0], slide[:, :7].sum(axis=0), atol=1e-6)
        deviations = [s.action for s in steps if s.kind == "deviation"]
        assert len(deviations) == 3 and all(d[1] > 0 and not d[[0, 2]].any() for d in deviations), deviations
        # Lifting a held object off the table, backing off would be down: it deviates as usual instead.
        (deviation,) = [s.action for s in augment(lift, random.Random(seed), held_and_low=np.array([True]))
                        if s.kind == "deviation"]  # fmt: skip
        assert deviation[2] >= 0


def test_the_demo_is_replayed_to_find_where_an_object_is_held_low(tmp_path):
    collect(TeleopConfig(tasks=["slide"], episodes=1, operator="scripted", image_size=32, output=tmp_path))
    (directory,) = episode_directories(tmp_path)
    demo = read_episode(directory)
    env = TabletopEnv("slide", observation_width=32, observation_height=32, episode_length=10_000)
    marks = replay_demo(env, episode_meta(directory)["seed"], np.stack([s.action for s in demo])).held_and_low
    closes = [i for i, s in enumerate(demo) if is_gripper_event(s.action) and s.action[7] == 0]
    assert not marks[: closes[0] + 1].any(), "nothing is held until the fingers close on the object"
    assert marks[closes[0] + 1], "the slide starts with the object held at table height"
    env.close()


def test_deviations_before_a_waypoint_where_the_gripper_touches_an_object_go_upward():
    """Pressing a lid or pushing a die, a sideways deviation runs the fingers into the object and
    its recovery is blocked: deviations go up instead, while the segment touches something."""
    press = np.stack([_a(t) for t in ["lower arm by 10cm", "lower arm by 1cm", "lower arm by 1cm", "lower arm by 1cm"]])
    contact_at_the_waypoint = np.array([False, False, False, True])
    sideways = 0
    for seed in range(20):
        free = [s.action for s in augment(press, random.Random(seed)) if s.kind == "deviation"]
        sideways += sum(bool(d[:2].any()) for d in free)
        steps = augment(press, random.Random(seed), touching=contact_at_the_waypoint)
        np.testing.assert_allclose(segment_sums(steps)[0], press[:, :7].sum(axis=0), atol=1e-6)
        deviations = [s.action for s in steps if s.kind == "deviation"]
        assert len(deviations) == 3 and all(d[2] > 0 and not d[:2].any() for d in deviations), deviations
    assert sideways > 10, "without contacts most deviations are sideways"


def test_the_demo_is_replayed_to_find_where_the_gripper_touches_what_it_does_not_hold(tmp_path):
    for task in ("open_trashcan", "pick"):
        collect(TeleopConfig(tasks=[task], episodes=1, operator="scripted", image_size=32, output=tmp_path / task))
        (directory,) = episode_directories(tmp_path / task)
        actions = np.stack([s.action for s in read_episode(directory)])
        env = TabletopEnv(task, observation_width=32, observation_height=32, episode_length=10_000)
        touching = replay_demo(env, episode_meta(directory)["seed"], actions).touching
        env.close()
        assert not touching[0], f"{task}: the gripper starts clear of everything"
        if task == "open_trashcan":
            assert touching[-3:].any(), "the closed fingers press the lid at the end"
        else:
            closes = [i for i, a in enumerate(actions) if is_gripper_event(a) and a[7] == 0]
            assert not touching[closes[-1] + 1 :].any(), "the grasped cup is held, not touched"


def test_free_form_remainders_keep_sums_and_get_text():
    demo = np.array([[0.034, 0, 0, 0, 0, 0, 0, -1]] + [[0.01, 0, 0, 0, 0, 0, 0, -1]] * 3
                    + [[0, 0, 0, 0, 0, 1.0472, 0, -1]], dtype=np.float32)  # fmt: skip
    steps = augment(demo, random.Random(0))
    np.testing.assert_allclose(segment_sums(steps)[0], demo[:, :7].sum(axis=0), atol=1e-6)
    texts = [supervision_for(s.action, random.Random(0)) for s in steps if s.recorded]
    assert any("0.4cm" in t for t in texts), texts


@pytest.mark.parametrize(("overshoot_m", "kept"), [(0.001, True), (0.006, False)])
def test_a_step_onto_the_workspace_floor_is_kept_unless_the_box_cuts_it_by_more_than_3mm(tmp_path, overshoot_m, kept):
    """Push's closed fingers come down to the box's floor; replayed after a deviation's round trip
    the demo's last step down ends a millimetre lower than it did and is shortened by that much."""
    env = TabletopEnv("push", observation_width=32, observation_height=32, distractors=0)
    env.reset(seed=0)
    down_to_floor = WORKSPACE_LOW[2] - env.robot.tcp_pose()[0][2]
    steps = [AugmentedStep(np.array([0, 0, d, 0, 0, 0, 0, -1], dtype=np.float32), "fine", 0)
             for d in (down_to_floor + 0.02, -0.02 - overshoot_m)]  # fmt: skip
    writer = EpisodeWriter(tmp_path / "episode", {"task": "push", "seed": 0})
    report = execute_in_sim(env, 0, steps, writer, random.Random(0))
    assert (report.failure != "a fine step left the workspace") == kept, report
    assert report.recorded == (2 if kept else 1)
    env.close()


def test_deviations_come_no_nearer_the_arms_base_than_the_demo():
    """A demo along y at 40 cm from the base: without its positions some deviations end nearer the
    base (where the arm folds), with them none does."""
    along_y = np.array([[0, 0.05, 0, 0, 0, 0, 0, -1]] * 4, dtype=np.float32)
    positions = np.array([[0.4, 0.05 * t, 0.25] for t in range(4)])
    closest = np.linalg.norm(positions[:, :2], axis=1).min()

    def distances_to_base(steps: list[AugmentedStep]) -> list[float]:
        """Where each deviation ends: made where the demo's step that follows its recovery starts."""
        return [
            float(np.linalg.norm(positions[fine.demo_step][:2] + deviation.action[:2]))
            for deviation, fine in zip(steps, steps[2:], strict=False)
            if deviation.kind == "deviation"
        ]

    free = [d for seed in range(30) for d in distances_to_base(augment(along_y, random.Random(seed)))]
    limited = [d for seed in range(30)
               for d in distances_to_base(augment(along_y, random.Random(seed), positions=positions))]  # fmt: skip
    assert min(free) < closest - 0.005 and min(limited) >= closest - 1e-6 and len(limited) == len(free)


@pytest.mark.parametrize("with_the_demos_errors", [True, False])
def test_a_demo_step_may_end_as_far_off_as_it_did_in_the_demo(tmp_path, with_the_demos_errors):
    """With the tool turned level, the arm cannot bring it 20 cm nearer the base: the step ends
    7 cm short. Replayed by STA, the demo's own step is kept when it ends no farther off than it
    did in the demo (plus 1 cm), and counts as blocked without that record."""
    env = TabletopEnv("push", observation_width=32, observation_height=32, distractors=0)
    demo = np.array([[0, 0, 0, 0, -1.571, 0, 0, -1], [-0.2, 0, 0, 0, 0, 0, 0, -1]], dtype=np.float32)
    replay = replay_demo(env, 0, demo)
    assert replay.reached_errors[1] > 0.03 and replay.reached_errors[0] < 0.01
    steps = [AugmentedStep(action, "fine", 0, t) for t, action in enumerate(demo)]
    writer = EpisodeWriter(tmp_path / "episode", {"task": "push", "seed": 0})
    errors = replay.reached_errors if with_the_demos_errors else None
    report = execute_in_sim(env, 0, steps, writer, random.Random(0), errors)
    blocked = report.failure == "a fine step was blocked by a collision"
    assert blocked != with_the_demos_errors and report.recorded == (2 if with_the_demos_errors else 1), report
    env.close()


def test_augmented_episodes_were_executed_and_recorded(collected, assert_supervision_says_the_action):
    demos = episode_directories(collected / "teleop")
    augmented = episode_directories(collected / "sta")
    assert len(demos) == 4 and augmented, "STA should keep some trajectories"
    for directory in augmented:
        meta = episode_meta(directory)
        assert meta["complete"] and meta["source"] == "augmented" and meta["augments"]
        steps = read_episode(directory)
        assert len(steps) == meta["steps"] and all(s.source == "augmented" for s in steps)
        for step in steps:  # every recorded frame has its own rendered image
            assert step.image().shape == (128, 128, 3)
        assert_supervision_says_the_action([s.supervision for s in steps], [s.action for s in steps])


def test_a_rerun_reports_existing_trajectories_and_redoes_nothing(collected):
    counts = augment_demos(AugmentConfig(input=collected / "teleop", output=collected / "sta", per_demo=2))
    assert counts["kept"] == counts["existed"] == len(episode_directories(collected / "sta")) > 0
    assert counts["frames"] == 0


@pytest.mark.slow  # worker processes collect and augment again, end to end
def test_parallel_collection_and_sta_record_what_a_serial_run_does(collected, tmp_path):
    """The ``collected`` fixture ran serially; the same configs on two processes give the same episodes."""
    collect(TeleopConfig(tasks=["point", "pick"], episodes=2, operator="scripted", output=tmp_path / "teleop",
                         workers=2))  # fmt: skip
    counts = augment_demos(AugmentConfig(input=tmp_path / "teleop", output=tmp_path / "sta", per_demo=2, workers=2))
    assert counts["demos"] == 4 and counts["kept"] + counts["dropped"] == 8
    for stage in ("teleop", "sta"):
        serial, parallel = episode_directories(collected / stage), episode_directories(tmp_path / stage)
        assert [d.relative_to(collected) for d in serial] == [d.relative_to(tmp_path) for d in parallel]
        for a, b in zip(serial, parallel, strict=True):
            steps_a, steps_b = read_episode(a), read_episode(b)
            assert [s.supervision for s in steps_a] == [s.supervision for s in steps_b]
            np.testing.assert_array_equal([s.action for s in steps_a], [s.action for s in steps_b])


def test_targets_per_scene_records_one_scene_for_each_object_and_sta_replays_each(tmp_path):
    """Three point demos of one scene, each naming another of its objects and ending over it; STA
    replays each in its own scene and target, so every augmented trajectory still succeeds."""
    collect(TeleopConfig(tasks=["point"], episodes=3, operator="scripted", image_size=32, distractors=2,
                         targets_per_scene=3, output=tmp_path / "teleop"))  # fmt: skip
    demos = episode_directories(tmp_path / "teleop")
    metas = [episode_meta(d) for d in demos]
    assert [m["seed"] for m in metas] == [metas[0]["seed"]] * 3 and [m["target"] for m in metas] == [0, 1, 2]
    assert len({m["instruction"] for m in metas}) == 3
    first_frames = [np.asarray(Image.open(read_episode(d)[0].image_path)) for d in demos]
    assert all(np.array_equal(first_frames[0], frame) for frame in first_frames[1:])  # the same scene
    env = TabletopEnv("point", observation_width=32, observation_height=32, distractors=2)
    ends = []
    for meta, demo in zip(metas, demos, strict=True):
        env.reset(seed=meta["seed"], options={"target": meta["target"]})
        assert env.task_description == meta["instruction"]
        ends.append(read_episode(demo)[-1].eef_pose[:2])
    assert min(np.linalg.norm(a - b) for i, a in enumerate(ends) for b in ends[i + 1 :]) > 0.05
    counts = augment_demos(AugmentConfig(input=tmp_path / "teleop", output=tmp_path / "sta", per_demo=1,
                                         image_size=32))  # fmt: skip
    assert counts["kept"] == 3
