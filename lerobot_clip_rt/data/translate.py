"""Natural-language supervision -> 8D end-effector action (language-based teleoperation).

Two translators share one contract: ``translate(text) -> Translation`` or ``TranslationError``
(the operator is asked again and nothing is executed):

* ``OfflineTranslator``: a grammar over the vocabulary's phrasings (directions, magnitudes,
  synonyms, vague words), no network;
* ``LLMTranslator``: any OpenAI-compatible chat endpoint with a prompt adapted from the
  paper's Appendix C.

Every translation is validated the same way (``validate_action``): finite, one controlled
quantity at a time as in the lookup table, within 20 cm / 90 degrees, and not empty.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

import numpy as np

from lerobot_clip_rt.llm import ChatClient, LLMConfig, LLMError
from lerobot_clip_rt.vocabulary import (
    GRIPPER_CLOSE,
    GRIPPER_KEEP,
    GRIPPER_OPEN,
    LOOKUP_TABLE,
    POSITION_STEPS_M,
    ROTATION_STEPS_DEG,
    MotionVocabulary,
)

MAX_TRANSLATION_M = max(POSITION_STEPS_M)
MAX_ROTATION_RAD = math.radians(max(ROTATION_STEPS_DEG)) + 1e-3


class TranslationError(ValueError):
    """The supervision could not be turned into a safe action; nothing should be executed."""


@dataclass(frozen=True)
class Translation:
    text: str
    action: np.ndarray
    """8D command ``[x, y, z, roll, pitch, yaw, gripper_rotation, gripper]``."""
    primitive_id: int
    """Index of the lookup-table primitive the action equals, or -1 (a free-form amount)."""


def validate_action(action: np.ndarray, text: str) -> Translation:
    action = np.asarray(action, dtype=np.float32)
    if action.shape != (8,) or not np.isfinite(action).all():
        raise TranslationError(f"'{text}': not a finite 8D action: {action.tolist()}")
    if action[7] not in (GRIPPER_KEEP, GRIPPER_CLOSE, GRIPPER_OPEN):
        raise TranslationError(f"'{text}': gripper command must be -1 (keep), 0 (close) or 1 (open)")
    moving = np.flatnonzero(np.abs(action[:7]) > 1e-6)
    if len(moving) == 0 and action[7] == GRIPPER_KEEP:
        raise TranslationError(f"'{text}' does not describe a robot motion; please rephrase")
    if len(moving) > 1 or (len(moving) == 1 and action[7] != GRIPPER_KEEP):
        raise TranslationError(f"'{text}': one motion at a time, please (e.g. 'move left 5 cm')")
    if np.abs(action[:3]).max() > MAX_TRANSLATION_M + 1e-6:
        raise TranslationError(f"'{text}': at most {MAX_TRANSLATION_M * 100:.0f} cm per step")
    if np.abs(action[3:7]).max() > MAX_ROTATION_RAD:
        raise TranslationError(f"'{text}': at most {max(ROTATION_STEPS_DEG)} degrees per step")
    primitive = int(MotionVocabulary.default().match_actions(action[None])[0])
    return Translation(text=text, action=action, primitive_id=primitive)


# ------------------------------------------------------------------------------------ offline

_NUMBERS = {
    "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10,
    "fifteen": 15, "twenty": 20, "thirty": 30, "forty-five": 45, "forty five": 45, "forty": 40, "sixty": 60,
    "ninety": 90, "a couple of": 2, "a few": 3,
}  # fmt: skip
_VAGUE = (
    (0, ("a tiny bit", "tiny bit", "slightly", "just a touch", "a touch", "a hair", "barely", "a smidge")),
    (1, ("a little bit", "a little", "a bit", "somewhat")),
    (3, ("a lot", "far", "a long way", "all the way", "much more", "a great deal")),
)
_GRIPPER = (
    (GRIPPER_CLOSE, r"\b(close|shut|grasp|grab|grip|squeeze|clamp|pinch|catch)\b"),
    (GRIPPER_OPEN, r"\b(open|release|let go|drop it|ungrip|unclamp|let it go)\b"),
)
_POSITION = (  # (dim, sign, pattern)
    (0, 1, r"\b(forward|forwards|ahead|away from (you|me)|further out|farther out)\b|\bextend\b"),
    (0, -1, r"\b(back|backward|backwards|toward (you|me)|towards (you|me)|closer to (you|me)|retract)\b"),
    (1, 1, r"\bleft\b"),
    (1, -1, r"\bright\b"),
    (2, 1, r"\b(up|upward|upwards|raise|lift|higher)\b"),
    (2, -1, r"\b(down|downward|downwards|lower|descend)\b"),
)
_ROTATION_AXIS = (
    (6, r"\b(rotate|twist|turn) (the )?(gripper|wrist|hand)\b"),
    (3, r"\broll\b"),
    (4, r"\b(tilt|pitch)\b"),
    (5, r"\b(yaw|rotate|turn|twist)\b"),
)
_UNIT_CM = {"mm": 0.1, "millimeter": 0.1, "millimeters": 0.1, "cm": 1.0, "centimeter": 1.0, "centimeters": 1.0,
            "m": 100.0, "meter": 100.0, "meters": 100.0, "inch": 2.54, "inches": 2.54}  # fmt: skip
_AMOUNT = re.compile(
    r"(?P<number>\d+(?:\.\d+)?)\s*(?P<unit>mm|millimeters?|cm|centimeters?|m|meters?|inch(?:es)?|deg(?:rees?)?|°)\b"
)


def _words_to_digits(text: str) -> str:
    for word, value in sorted(_NUMBERS.items(), key=lambda kv: -len(kv[0])):
        text = re.sub(rf"\b{word}\b", str(value), text)
    return text


def _granularity(text: str) -> int:
    for index, words in _VAGUE:
        if any(re.search(rf"\b{re.escape(w)}\b", text) for w in words):
            return index
    return 2


@dataclass
class OfflineTranslator:
    """A grammar translator: one direction or rotation plus an optional amount, or a gripper command.

    Amounts can be exact ("5 cm", "twenty centimeters", "15 degrees") or vague, mapped to the
    paper's granularities: "a tiny bit" 1 cm / 5 deg, "a bit"/"a little" 5 cm / 15 deg, no
    amount 10 cm / 45 deg, "a lot" 20 cm / 90 deg (Appendix C's examples).
    """

    def translate(self, text: str) -> Translation:
        clean = " ".join(re.sub(r"[^a-z0-9.°\- ]", " ", text.lower()).split())
        if not clean:
            raise TranslationError("empty supervision; please say how the robot should move")
        clean = _words_to_digits(clean)
        action = np.zeros(8, dtype=np.float32)
        action[7] = GRIPPER_KEEP
        rotation_dims = [dim for dim, pattern in _ROTATION_AXIS if re.search(pattern, clean)]
        gripper = [value for value, pattern in _GRIPPER if re.search(pattern, clean)]
        if gripper and not rotation_dims:
            if len(gripper) > 1:
                raise TranslationError(f"'{text}': open or close? please say one")
            action[7] = gripper[0]
            return validate_action(action, text)
        if rotation_dims:
            action[rotation_dims[0]] = self._rotation(clean, rotation_dims[0], text)
            return validate_action(action, text)
        directions = {(dim, sign) for dim, sign, pattern in _POSITION if re.search(pattern, clean)}
        if not directions:
            raise TranslationError(f"'{text}' does not describe a robot motion; please rephrase")
        if len(directions) > 1:
            raise TranslationError(f"'{text}': one direction at a time, please")
        ((dim, sign),) = directions
        action[dim] = sign * self._distance_m(clean, text)
        return validate_action(action, text)

    @staticmethod
    def _distance_m(clean: str, text: str) -> float:
        match = _AMOUNT.search(clean)
        if match is None:
            return POSITION_STEPS_M[_granularity(clean)]
        unit = match["unit"]
        if unit.startswith("deg") or unit == "°":
            raise TranslationError(f"'{text}': degrees are for rotations; say a distance such as 5 cm")
        return float(match["number"]) * _UNIT_CM[unit] / 100.0

    @staticmethod
    def _rotation(clean: str, dim: int, text: str) -> float:
        if dim == 4:  # tilt/pitch: up is negative
            if re.search(r"\bup\b|\bupward", clean):
                sign = -1
            elif re.search(r"\bdown\b|\bdownward", clean):
                sign = 1
            else:
                raise TranslationError(f"'{text}': tilt up or down?")
        elif re.search(r"counter[- ]?clockwise|anti[- ]?clockwise", clean):
            sign = -1
        elif re.search(r"\bclockwise\b", clean):
            sign = 1
        elif re.search(r"\bleft\b", clean):
            sign = 1 if dim == 3 else -1  # Appendix C: roll left is +, yaw left is -
        elif re.search(r"\bright\b", clean):
            sign = -1 if dim == 3 else 1
        else:
            raise TranslationError(f"'{text}': which way? say clockwise or counterclockwise")
        match = _AMOUNT.search(clean)
        if match is None:
            degrees = ROTATION_STEPS_DEG[_granularity(clean)]
        elif match["unit"].startswith("deg") or match["unit"] == "°":
            degrees = float(match["number"])
        else:
            raise TranslationError(f"'{text}': rotations are in degrees")
        return sign * _table_angle(degrees)


def _table_angle(degrees: float) -> float:
    """Radians, snapped to the lookup table's printed value for its four angles (5 -> 0.0872)."""
    for index, table_degrees in enumerate(ROTATION_STEPS_DEG):
        if abs(degrees - table_degrees) < 1e-9:
            return float(LOOKUP_TABLE[28 + index, 3])
    return math.radians(degrees)


# ------------------------------------------------------------------------------------ LLM

LLM_PROMPT = """You control a physical robot arm with a two-finger gripper, following natural language \
supervision from a person. Translate the supervision into one end-effector command.

OUTPUT FORMAT: a JSON list of eight numbers and nothing else:
[dx, dy, dz, droll, dpitch, dyaw, gripper_rotation, gripper]
- dx, dy, dz: change of the end effector's position, in meters.
- droll, dpitch, dyaw: change of its orientation, in degrees, from -90 to 90.
- gripper_rotation: rotation of the last joint to turn the gripper, in degrees, from -90 to 90.
- gripper: -1 to leave the gripper as it is, 0 to close it, 1 to open it.

ENVIRONMENT: the arm stands on a table. The x-axis points in the depth direction, increasing away \
from you; the y-axis is horizontal, increasing to the left; the z-axis is vertical, increasing upwards. \
The fingers point down at the start.

RULES:
1. Positive rotations are clockwise, negative rotations counterclockwise.
2. Change one quantity per command.
3. Without an amount, move 0.1 m or turn 45 degrees; "a bit" is 0.05 m or 15 degrees, "a tiny bit" \
0.01 m or 5 degrees, "a lot" 0.2 m or 90 degrees.
4. If the supervision is not about moving the robot, output [0, 0, 0, 0, 0, 0, 0, -1].

EXAMPLES:
move to the right: [0.0, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -1]
move forward a bit: [0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1]
lower arm a tiny bit: [0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 0.0, -1]
raise arm up a lot: [0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, -1]
roll arm to the left a bit: [0.0, 0.0, 0.0, 15.0, 0.0, 0.0, 0.0, -1]
tilt end effector up a lot: [0.0, 0.0, 0.0, 0.0, -90.0, 0.0, 0.0, -1]
yaw arm to the left a tiny bit: [0.0, 0.0, 0.0, 0.0, 0.0, -5.0, 0.0, -1]
rotate gripper 45 degrees clockwise: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 45.0, -1]
close the gripper: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0]
"""

_LIST = re.compile(r"\[[^\[\]]*\]")


class LLMTranslator:
    """Asks an OpenAI-compatible chat endpoint for the command, then validates it like any other."""

    def __init__(self, config: LLMConfig):
        self.chat = ChatClient(config)

    def translate(self, text: str) -> Translation:
        try:
            content = self.chat.complete(LLM_PROMPT, f"Supervision: {text}")
        except LLMError as err:
            raise TranslationError(str(err)) from err
        match = _LIST.search(content)
        try:
            values = json.loads(match.group(0)) if match else None
        except json.JSONDecodeError:
            values = None
        if not isinstance(values, list) or len(values) != 8 or not all(isinstance(v, int | float) for v in values):
            raise TranslationError(f"'{text}': the LLM reply is not an 8-number command: {content[:120]!r}")
        action = np.array(values, dtype=np.float64)
        action[3:7] = np.radians(action[3:7])
        for dim in range(3, 7):
            if action[dim] != 0:
                action[dim] = math.copysign(_table_angle(abs(math.degrees(action[dim]))), action[dim])
        return validate_action(action, text)


TRANSLATORS = ("offline", "llm")


def make_translator(kind: str, llm: LLMConfig) -> OfflineTranslator | LLMTranslator:
    """The translator named ``kind``: ``offline`` (the grammar) or ``llm`` (the endpoint ``llm``)."""
    if kind not in TRANSLATORS:
        raise ValueError(f"unknown translator '{kind}'; choose one of {', '.join(TRANSLATORS)}")
    return LLMTranslator(llm) if kind == "llm" else OfflineTranslator()
