"""The motion vocabulary against the paper's Appendices A and B, and the 7D labelling rule."""

from __future__ import annotations

import random

import numpy as np
import pytest

from lerobot_clip_rt import vocabulary as v

# Appendix B of the paper, as printed (text: 8D lookup vector).
APPENDIX_B = [
    ("move arm back by 20cm", [-0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm back by 10cm", [-0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm back by 5cm", [-0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm back by 1cm", [-0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm forward by 1cm", [0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm forward by 5cm", [0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm forward by 10cm", [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm forward by 20cm", [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the right by 20cm", [0.0, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the right by 10cm", [0.0, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the right by 5cm", [0.0, -0.05, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the right by 1cm", [0.0, -0.01, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the left by 1cm", [0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the left by 5cm", [0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the left by 10cm", [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("move arm to the left by 20cm", [0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("lower arm by 20cm", [0.0, 0.0, -0.2, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("lower arm by 10cm", [0.0, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("lower arm by 5cm", [0.0, 0.0, -0.05, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("lower arm by 1cm", [0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("raise arm up by 1cm", [0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("raise arm up by 5cm", [0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("raise arm up by 10cm", [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("raise arm up by 20cm", [0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 90 degrees counterclockwise", [0.0, 0.0, 0.0, -1.5708, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 45 degrees counterclockwise", [0.0, 0.0, 0.0, -0.7854, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 15 degrees counterclockwise", [0.0, 0.0, 0.0, -0.2618, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 5 degrees counterclockwise", [0.0, 0.0, 0.0, -0.0872, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 5 degrees clockwise", [0.0, 0.0, 0.0, 0.0872, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 15 degrees clockwise", [0.0, 0.0, 0.0, 0.2618, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 45 degrees clockwise", [0.0, 0.0, 0.0, 0.7854, 0.0, 0.0, 0.0, -1.0]),
    ("roll arm 90 degrees clockwise", [0.0, 0.0, 0.0, 1.5708, 0.0, 0.0, 0.0, -1.0]),
    ("tilt arm up 90 degrees", [0.0, 0.0, 0.0, 0.0, -1.5708, 0.0, 0.0, -1.0]),
    ("tilt arm up 45 degrees", [0.0, 0.0, 0.0, 0.0, -0.7854, 0.0, 0.0, -1.0]),
    ("tilt arm up 15 degrees", [0.0, 0.0, 0.0, 0.0, -0.2618, 0.0, 0.0, -1.0]),
    ("tilt arm up 5 degrees", [0.0, 0.0, 0.0, 0.0, -0.0872, 0.0, 0.0, -1.0]),
    ("tilt arm down 5 degrees", [0.0, 0.0, 0.0, 0.0, 0.0872, 0.0, 0.0, -1.0]),
    ("tilt arm down 15 degrees", [0.0, 0.0, 0.0, 0.0, 0.2618, 0.0, 0.0, -1.0]),
    ("tilt arm down 45 degrees", [0.0, 0.0, 0.0, 0.0, 0.7854, 0.0, 0.0, -1.0]),
    ("tilt arm down 90 degrees", [0.0, 0.0, 0.0, 0.0, 1.5708, 0.0, 0.0, -1.0]),
    ("yaw arm 90 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, -1.5708, 0.0, -1.0]),
    ("yaw arm 45 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, -0.7854, 0.0, -1.0]),
    ("yaw arm 15 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, -0.2618, 0.0, -1.0]),
    ("yaw arm 5 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, -0.0872, 0.0, -1.0]),
    ("yaw arm 5 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0872, 0.0, -1.0]),
    ("yaw arm 15 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.2618, 0.0, -1.0]),
    ("yaw arm 45 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.7854, 0.0, -1.0]),
    ("yaw arm 90 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 1.5708, 0.0, -1.0]),
    ("rotate gripper 90 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.5708, -1.0]),
    ("rotate gripper 45 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.7854, -1.0]),
    ("rotate gripper 15 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.2618, -1.0]),
    ("rotate gripper 5 degrees counterclockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.0872, -1.0]),
    ("rotate gripper 5 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0872, -1.0]),
    ("rotate gripper 15 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2618, -1.0]),
    ("rotate gripper 45 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.7854, -1.0]),
    ("rotate gripper 90 degrees clockwise", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5708, -1.0]),
    ("close the gripper", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    ("open the gripper", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
]

# Appendix A of the paper: the 50 supervision types, in order.
APPENDIX_A = [
    "move arm back by 20cm",
    "move arm back by 10cm",
    "move arm back by 5cm",
    "move arm back by 1cm",
    "move arm forward by 1cm",
    "move arm forward by 5cm",
    "move arm forward by 10cm",
    "move arm forward by 20cm",
    "move arm to the right by 20cm",
    "move arm to the right by 10cm",
    "move arm to the right by 5cm",
    "move arm to the right by 1cm",
    "move arm to the left by 1cm",
    "move arm to the left by 5cm",
    "move arm to the left by 10cm",
    "move arm to the left by 20cm",
    "lower arm by 20cm",
    "lower arm by 10cm",
    "lower arm by 5cm",
    "lower arm by 1cm",
    "raise arm up by 1cm",
    "raise arm up by 5cm",
    "raise arm up by 10cm",
    "raise arm up by 20cm",
    "roll arm 90 degrees counterclockwise",
    "roll arm 45 degrees counterclockwise",
    "roll arm 15 degrees counterclockwise",
    "roll arm 5 degrees counterclockwise",
    "roll arm 5 degrees clockwise",
    "roll arm 15 degrees clockwise",
    "roll arm 45 degrees clockwise",
    "roll arm 90 degrees clockwise",
    "tilt arm up 90 degrees",
    "tilt arm up 45 degrees",
    "tilt arm up 15 degrees",
    "tilt arm up 5 degrees",
    "tilt arm down 5 degrees",
    "tilt arm down 15 degrees",
    "tilt arm down 45 degrees",
    "tilt arm down 90 degrees",
    "yaw arm 90 degrees counterclockwise",
    "yaw arm 45 degrees counterclockwise",
    "yaw arm 15 degrees counterclockwise",
    "yaw arm 5 degrees counterclockwise",
    "yaw arm 5 degrees clockwise",
    "yaw arm 15 degrees clockwise",
    "yaw arm 45 degrees clockwise",
    "yaw arm 90 degrees clockwise",
    "close the gripper",
    "open the gripper",
]


def test_lookup_table_matches_appendix_b_exactly():
    assert tuple(text for text, _ in APPENDIX_B) == v.PRIMITIVE_TEXTS
    expected = np.array([vector for _, vector in APPENDIX_B], dtype=np.float32)
    np.testing.assert_array_equal(v.LOOKUP_TABLE, expected)
    assert v.LOOKUP_TABLE.shape == (v.NUM_PRIMITIVES, 8)


def test_supervision_types_match_appendix_a():
    assert tuple(APPENDIX_A) == v.SUPERVISION_TYPES
    for type_id, text in enumerate(v.SUPERVISION_TYPES):
        primitive = v.type_to_primitive(type_id)
        assert v.PRIMITIVE_TEXTS[primitive] == text
        assert v.primitive_to_type(primitive) == type_id
    assert [v.primitive_to_type(p) for p in range(48, 56)] == [v.NO_MOTION] * 8
    with pytest.raises(ValueError):
        v.type_to_primitive(50)


def test_paraphrase_counts_and_determinism():
    counts = [len(v.paraphrases(p)) for p in range(v.NUM_PRIMITIVES)]
    assert min(counts[:24]) >= 8, "every position type needs >= 8 phrasings"
    assert min(counts[24:48]) >= 3, "every rotation type needs >= 3 phrasings"
    assert min(counts[56:]) >= 3
    everything = [p for pid in range(v.NUM_PRIMITIVES) for p in v.paraphrases(pid)]
    assert len(set(everything)) == len(everything) >= 800, "phrasings must be unique across primitives"
    for pid in range(v.NUM_PRIMITIVES):
        assert v.paraphrases(pid)[0] == v.PRIMITIVE_TEXTS[pid]
    v.paraphrases.cache_clear()
    assert [p for pid in range(v.NUM_PRIMITIVES) for p in v.paraphrases(pid)] == everything
    first = [v.sample_paraphrase(5, random.Random(3)) for _ in range(5)]
    assert first == [v.sample_paraphrase(5, random.Random(3)) for _ in range(5)]


@pytest.mark.parametrize(
    ("phrase", "canonical"),
    [
        # Appendix C's examples: vague words pick the granularity.
        ("move arm to the right", "move arm to the right by 10cm"),
        ("move forward a bit", "move arm forward by 5cm"),
        ("lower arm a tiny bit", "lower arm by 1cm"),
        ("raise arm up a lot", "raise arm up by 20cm"),
        ("move arm to the left a little", "move arm to the left by 5cm"),
        ("roll the arm to the left a bit", "roll arm 15 degrees clockwise"),
        ("tilt end effector up a lot", "tilt arm up 90 degrees"),
        ("yaw arm to the left a tiny bit", "yaw arm 5 degrees counterclockwise"),
        ("rotate gripper 45 degrees clockwise", "rotate gripper 45 degrees clockwise"),
        ("close the gripper", "close the gripper"),
        ("move the arm backward by twenty centimeters", "move arm back by 20cm"),
    ],
)
def test_vague_magnitudes_map_to_matching_granularity(phrase, canonical):
    assert v.PRIMITIVE_TEXTS[v.phrase_to_primitive()[phrase]] == canonical


def _type(text: str) -> int:
    return v.SUPERVISION_TYPES.index(text)


@pytest.mark.parametrize(
    ("action", "expected"),
    [
        # The paper's example: 6.5 cm back -> "move arm back by 5cm".
        ([-0.065, 0, 0, 0, 0, 0, 1], "move arm back by 5cm"),
        # Right-closed bins: an edge value falls in the lower-magnitude bin on the positive side.
        ([0.03, 0, 0, 0, 0, 0, 1], "move arm forward by 1cm"),
        ([0.0301, 0, 0, 0, 0, 0, 1], "move arm forward by 5cm"),
        ([0.15, 0, 0, 0, 0, 0, 1], "move arm forward by 10cm"),
        ([0.1501, 0, 0, 0, 0, 0, 1], "move arm forward by 20cm"),
        ([-0.03, 0, 0, 0, 0, 0, 1], "move arm back by 5cm"),
        ([-0.0299, 0, 0, 0, 0, 0, 1], "move arm back by 1cm"),
        ([0, -0.075, 0, 0, 0, 0, 1], "move arm to the right by 10cm"),
        ([0, 0, 0.5, 0, 0, 0, 1], "raise arm up by 20cm"),
        # Thresholds are strict: exactly 1 cm / 0.08727 rad is not a motion.
        ([0.0101, 0, 0, 0, 0, 0, 1], "move arm forward by 1cm"),
        ([0, 0, 0, 0.0873, 0, 0, 1], "roll arm 5 degrees clockwise"),
        ([0, 0, 0, 0.1747, 0, 0, 1], "roll arm 15 degrees clockwise"),
        ([0, 0, 0, 0, -1.2, 0, 1], "tilt arm up 90 degrees"),
        ([0, 0, 0, 0, 0, -0.5236, 1], "yaw arm 45 degrees counterclockwise"),
        ([0, 0, 0, 0, 0, -0.5235, 1], "yaw arm 15 degrees counterclockwise"),
        # Position is weighted by 7.854: 2 cm (0.157) beats 0.15 rad, loses to 0.16 rad.
        ([0.02, 0, 0, 0, 0, 0.15, 1], "move arm forward by 1cm"),
        ([0.02, 0, 0, 0, 0, 0.16, 1], "yaw arm 5 degrees clockwise"),
    ],
)
def test_label_actions_7d_hand_checked(action, expected):
    assert v.label_actions_7d(np.array([action]))[0] == _type(expected)


def test_label_actions_7d_thresholds_and_gripper_events():
    actions = np.array(
        [
            [0.01, 0, 0, 0, 0, 0, 1],  # exactly at the threshold: no motion
            [0, 0, 0, 0.08727, 0, 0, 1],  # exactly at the rotation threshold: no motion
            [0.05, 0, 0, 0, 0, 0, 1],  # gripper closes next step: the close overrides the motion
            [0, 0, 0.02, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0],  # opens next step
            [0, 0, 0, 0, 0, 0, 1],  # last step: gripper delta is 0
        ]
    )
    assert v.label_actions_7d(actions).tolist() == [
        v.NO_MOTION,
        v.NO_MOTION,
        v.CLOSE_TYPE,
        _type("raise arm up by 1cm"),
        v.OPEN_TYPE,
        v.NO_MOTION,
    ]
    with pytest.raises(ValueError, match="NaN"):
        v.label_actions_7d(np.array([[np.nan, 0, 0, 0, 0, 0, 1]]))
    with pytest.raises(ValueError, match=r"\(T, 7\)"):
        v.label_actions_7d(np.zeros((3, 8)))


def test_eight_to_seven_dims_folds_gripper_rotation_and_tracks_gripper():
    seq = v.LOOKUP_TABLE[
        [
            v.PRIMITIVE_TEXTS.index(t)
            for t in (
                "rotate gripper 45 degrees clockwise",
                "close the gripper",
                "move arm forward by 5cm",
                "open the gripper",
            )
        ]
    ]
    out = v.actions8_to_actions7(seq, initial_gripper=1.0)
    np.testing.assert_allclose(out[0], [0, 0, 0, 0, 0, 0.7854, 1], atol=1e-6)
    assert out[:, 6].tolist() == [1.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(out[2, :6], [0.05, 0, 0, 0, 0, 0], atol=1e-6)
    # Primitive -> 7D -> type round trip. The smallest steps (1 cm, 0.0872 rad) sit at or below
    # the strict thresholds of the labelling rule, so they label as no motion.
    for pid in range(48):
        smallest = pid % 8 in (3, 4)
        expected = v.NO_MOTION if smallest else v.primitive_to_type(pid)
        assert v.label_actions_7d(v.actions8_to_actions7(v.LOOKUP_TABLE[[pid]]))[0] == expected


def test_match_actions_recorded_gripper_state_and_free_form():
    vocab = v.MotionVocabulary.default()
    recorded = v.LOOKUP_TABLE[[3, 20, 56, 57]].copy()
    recorded[:2, 7] = [0.0, 1.0]  # recorded data stores the gripper state, not "keep"
    free_form = np.array([[0.03, 0, 0, 0, 0, 0, 0, -1.0], [0, 0, 0, 0, 0, 0, 0, -1.0]], dtype=np.float32)
    assert vocab.match_actions(np.concatenate([recorded, free_form])).tolist() == [3, 20, 56, 57, -1, -1]


def test_custom_vocabulary_json_round_trip(tmp_path):
    path = tmp_path / "mine.json"
    path.write_text('{"wave hello": [0, 0.1, 0, 0, 0, 0, 0], "stop": [0, 0, 0, 0, 0, 0, 0]}')
    vocab = v.MotionVocabulary.from_json(path)
    assert vocab.texts == ("wave hello", "stop") and vocab.action_dim == 7
    vocab.to_json(tmp_path / "again.json")
    again = v.MotionVocabulary.from_json(tmp_path / "again.json")
    assert again.texts == vocab.texts
    np.testing.assert_array_equal(again.actions, vocab.actions)
    (tmp_path / "bad.json").write_text('{"a": [1, 2], "b": [1]}')
    with pytest.raises(ValueError, match=r"bad\.json"):
        v.MotionVocabulary.from_json(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="cannot read"):
        v.MotionVocabulary.from_json(tmp_path / "missing.json")
