"""The motion vocabulary of CLIP-RT: supervision types, primitives, lookup table and paraphrases.

Everything that turns language into motion, or motion into language, lives here.

Layouts and conventions (paper, Appendices A and B):

* 8D action ``[x, y, z, roll, pitch, yaw, gripper_rotation, gripper]``: deltas in metres and
  radians; ``gripper`` is a command: ``-1`` keep the gripper as it is, ``0`` close, ``1`` open.
* 7D action ``[x, y, z, roll, pitch, yaw, gripper]`` (standardised Open X-Embodiment, as OpenVLA):
  deltas in metres and radians; ``gripper`` is the absolute state, ``1`` open and ``0`` closed.
* The 50 *supervision types* (Appendix A) label 7D data; the 58 *primitives* (Appendix B) are
  the 50 types plus 8 gripper rotations, in the paper's order: ids 0-47 are types 0-47,
  48-55 rotate the gripper, 56 closes and 57 opens (types 48 and 49).

8D -> 7D folds the gripper rotation into yaw: the gripper points down at the home pose, so
turning the last joint turns the tool about the vertical axis. This is exact at the home
orientation only (the authors folded it into roll, pitch or yaw depending on the running
orientation and dropped 5 and 15 degree rotations; this project keeps every rotation).
The ``keep`` gripper command becomes the running absolute gripper state.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import torch

# --------------------------------------------------------------------------------------------
# Supervision types and primitives
# --------------------------------------------------------------------------------------------

POSITION_STEPS_M = (0.01, 0.05, 0.1, 0.2)
ROTATION_STEPS_DEG = (5, 15, 45, 90)
# Appendix B writes 5 degrees as 0.0872 rad (not 0.08727); the table is kept exactly as printed.
ROTATION_STEPS_RAD = (0.0872, 0.2618, 0.7854, 1.5708)

NUM_TYPES = 50
NUM_PRIMITIVES = 58
CLOSE_PRIMITIVE = 56
OPEN_PRIMITIVE = 57
CLOSE_TYPE = 48
OPEN_TYPE = 49
NO_MOTION = -1
"""Label of a step with no dominant motion and no gripper event (dropped for training)."""
MATCH_TOLERANCE = 2e-4
"""An action equals a primitive when every component is within this (metres or radians): tight
enough that a motion the workspace shortened (9.5 cm) is not labelled as the 10 cm primitive, loose
enough for float32 round trips and the LLM's degrees (radians(5) against the table's 0.0872)."""

GRIPPER_KEEP, GRIPPER_CLOSE, GRIPPER_OPEN = -1.0, 0.0, 1.0
HOLD = np.array([0, 0, 0, 0, 0, 0, 0, GRIPPER_KEEP], dtype=np.float32)
"""The 8D action that moves nothing: what a language teleoperator sends while nobody speaks."""


def is_hold(actions: np.ndarray) -> np.ndarray:
    """(N,) True for 8D rows that move nothing and keep the gripper: frames without supervision."""
    actions = np.asarray(actions, dtype=np.float32)
    return (np.abs(actions[:, :7]).max(axis=1) <= MATCH_TOLERANCE) & (actions[:, 7] < -0.5)


def _signed_steps(steps: tuple) -> list:
    """Steps in ascending signed order: -20, -10, -5, -1, 1, 5, 10, 20 (the paper's order)."""
    return [-s for s in reversed(steps)] + list(steps)


def _position_texts(negative: str, positive: str) -> list[str]:
    return [negative.format(round(s * 100)) for s in reversed(POSITION_STEPS_M)] + [
        positive.format(round(s * 100)) for s in POSITION_STEPS_M
    ]


def _rotation_texts(negative: str, positive: str) -> list[str]:
    return [negative.format(d) for d in reversed(ROTATION_STEPS_DEG)] + [positive.format(d) for d in ROTATION_STEPS_DEG]


# One entry per controlled 8D dimension, in the paper's order, with the canonical texts of its
# eight primitives (negative direction first, largest magnitude first).
_AXES: tuple[tuple[int, list[str]], ...] = (
    (0, _position_texts("move arm back by {}cm", "move arm forward by {}cm")),
    (1, _position_texts("move arm to the right by {}cm", "move arm to the left by {}cm")),
    (2, _position_texts("lower arm by {}cm", "raise arm up by {}cm")),
    (3, _rotation_texts("roll arm {} degrees counterclockwise", "roll arm {} degrees clockwise")),
    (4, _rotation_texts("tilt arm up {} degrees", "tilt arm down {} degrees")),
    (5, _rotation_texts("yaw arm {} degrees counterclockwise", "yaw arm {} degrees clockwise")),
    (6, _rotation_texts("rotate gripper {} degrees counterclockwise", "rotate gripper {} degrees clockwise")),
)


def _build_lookup_table() -> tuple[tuple[str, ...], np.ndarray]:
    texts: list[str] = []
    rows: list[list[float]] = []
    for dim, axis_texts in _AXES:
        values = _signed_steps(POSITION_STEPS_M if dim < 3 else ROTATION_STEPS_RAD)
        for text, value in zip(axis_texts, values, strict=True):
            row = [0.0] * 8
            row[dim] = float(value)
            row[7] = GRIPPER_KEEP
            texts.append(text)
            rows.append(row)
    texts += ["close the gripper", "open the gripper"]
    rows += [[0.0] * 7 + [GRIPPER_CLOSE], [0.0] * 7 + [GRIPPER_OPEN]]
    return tuple(texts), np.asarray(rows, dtype=np.float32)


PRIMITIVE_TEXTS, LOOKUP_TABLE = _build_lookup_table()
"""The 58 canonical primitive texts and their 8D lookup vectors (Appendix B, same order)."""

SUPERVISION_TYPES: tuple[str, ...] = PRIMITIVE_TEXTS[:48] + PRIMITIVE_TEXTS[CLOSE_PRIMITIVE:]
"""The 50 supervision types of Appendix A, in order (type 48 closes, 49 opens)."""


def type_to_primitive(type_id: int) -> int:
    """Primitive id of a supervision type (the 50 types are a subset of the 58 primitives)."""
    if not 0 <= type_id < NUM_TYPES:
        raise ValueError(f"supervision type id must be in [0, {NUM_TYPES}), got {type_id}")
    return type_id if type_id < 48 else type_id + 8


def primitive_to_type(primitive_id: int) -> int:
    """Supervision type of a primitive, or NO_MOTION for the 8 gripper rotations (no type)."""
    if not 0 <= primitive_id < NUM_PRIMITIVES:
        raise ValueError(f"primitive id must be in [0, {NUM_PRIMITIVES}), got {primitive_id}")
    if primitive_id < 48:
        return primitive_id
    return NO_MOTION if primitive_id < CLOSE_PRIMITIVE else primitive_id - 8


# --------------------------------------------------------------------------------------------
# Paraphrases
# --------------------------------------------------------------------------------------------

_NUMBER_WORDS = {1: "one", 5: "five", 10: "ten", 15: "fifteen", 20: "twenty", 45: "forty-five", 90: "ninety"}

# Vague magnitude words a non-expert uses, by granularity index (smallest step first). The
# unqualified phrase ("move to the right") is the third granularity, as in Appendix C's examples.
_VAGUE_WORDS = (
    ("a tiny bit", "slightly", "just a touch"),
    ("a bit", "a little", "a little bit"),
    ("",),
    ("a lot", "far", "a long way"),
)

# Phrasings of each direction. Position and rotation use "{amount}" for the magnitude phrase.
_POSITION_VERBS: dict[tuple[int, int], tuple[str, ...]] = {
    (0, -1): (
        "move arm back",
        "move the arm backward",
        "pull the arm back",
        "move the gripper back",
        "shift the arm backward",
        "bring the arm back toward you",
        "retract the arm",
        "move back",
    ),
    (0, 1): (
        "move arm forward",
        "move the arm forward",
        "push the arm forward",
        "move the gripper forward",
        "shift the arm forward",
        "move the arm away from you",
        "extend the arm",
        "move forward",
    ),
    (1, -1): (
        "move arm to the right",
        "move the arm right",
        "shift the arm to the right",
        "move the gripper to the right",
        "slide the arm right",
        "go to the right",
        "move right",
        "shift right",
    ),
    (1, 1): (
        "move arm to the left",
        "move the arm left",
        "shift the arm to the left",
        "move the gripper to the left",
        "slide the arm left",
        "go to the left",
        "move left",
        "shift left",
    ),
    (2, -1): (
        "lower arm",
        "lower the arm",
        "move the arm down",
        "move the gripper down",
        "bring the arm down",
        "lower the gripper",
        "move down",
        "go down",
    ),
    (2, 1): (
        "raise arm up",
        "raise the arm",
        "move the arm up",
        "move the gripper up",
        "lift the arm",
        "lift the gripper",
        "move up",
        "go up",
    ),
}

# Rotation phrasings. Appendix C's examples read "roll ... to the left" as clockwise (+) and
# "yaw ... to the left" as counterclockwise (-); both readings are kept as printed.
_ROTATION_VERBS: dict[tuple[int, int], tuple[str, ...]] = {
    (3, -1): (
        "roll arm {deg} degrees counterclockwise",
        "roll arm {deg} degrees anticlockwise",
        "roll the arm {deg} degrees counterclockwise",
        "roll the arm to the right{amount}",
    ),
    (3, 1): (
        "roll arm {deg} degrees clockwise",
        "roll the arm {deg} degrees clockwise",
        "roll the arm to the left{amount}",
    ),
    (4, -1): ("tilt arm up {deg} degrees", "pitch the arm up by {deg} degrees", "tilt end effector up{amount}"),
    (4, 1): ("tilt arm down {deg} degrees", "pitch the arm down by {deg} degrees", "tilt end effector down{amount}"),
    (5, -1): (
        "yaw arm {deg} degrees counterclockwise",
        "yaw arm {deg} degrees anticlockwise",
        "turn the arm {deg} degrees counterclockwise",
        "yaw arm to the left{amount}",
    ),
    (5, 1): (
        "yaw arm {deg} degrees clockwise",
        "turn the arm {deg} degrees clockwise",
        "yaw arm to the right{amount}",
    ),
    (6, -1): (
        "rotate gripper {deg} degrees counterclockwise",
        "rotate gripper {deg} degrees anticlockwise",
        "twist the gripper {deg} degrees counterclockwise",
        "turn the gripper to the left{amount}",
    ),
    (6, 1): (
        "rotate gripper {deg} degrees clockwise",
        "twist the gripper {deg} degrees clockwise",
        "turn the gripper to the right{amount}",
    ),
}

_GRIPPER_PHRASES = {
    CLOSE_PRIMITIVE: (
        "close the gripper",
        "close gripper",
        "grasp the object",
        "grab it",
        "shut the gripper",
        "close the fingers",
        "squeeze the gripper shut",
        "grip it",
    ),
    OPEN_PRIMITIVE: (
        "open the gripper",
        "open gripper",
        "release the object",
        "let go",
        "open the fingers",
        "release it",
        "drop it",
        "open the hand",
    ),
}


def _position_amounts(granularity: int) -> list[str]:
    cm = round(POSITION_STEPS_M[granularity] * 100)
    unit = "centimeter" if cm == 1 else "centimeters"
    exact = [f" by {cm}cm", f" {cm} cm", f" {cm} {unit}", f" by {_NUMBER_WORDS[cm]} {unit}"]
    return exact + [f" {w}" if w else "" for w in _VAGUE_WORDS[granularity]]


def _unique(items: list[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(" ".join(s.split()) for s in items))


@cache
def paraphrases(primitive_id: int) -> tuple[str, ...]:
    """All phrasings of a primitive, canonical text first. Deterministic."""
    if not 0 <= primitive_id < NUM_PRIMITIVES:
        raise ValueError(f"primitive id must be in [0, {NUM_PRIMITIVES}), got {primitive_id}")
    canonical = PRIMITIVE_TEXTS[primitive_id]
    if primitive_id >= CLOSE_PRIMITIVE:
        return _unique([canonical, *_GRIPPER_PHRASES[primitive_id]])
    dim, offset = divmod(primitive_id, 8)
    sign = -1 if offset < 4 else 1
    granularity = 3 - offset if offset < 4 else offset - 4
    if dim < 3:
        phrases = [verb + amount for verb in _POSITION_VERBS[(dim, sign)] for amount in _position_amounts(granularity)]
    else:
        deg = ROTATION_STEPS_DEG[granularity]
        phrases = []
        for template in _ROTATION_VERBS[(dim, sign)]:
            if "{amount}" in template:
                phrases += [template.format(amount=f" {w}" if w else "") for w in _VAGUE_WORDS[granularity]]
            else:
                phrases += [template.format(deg=deg), template.format(deg=_NUMBER_WORDS[deg])]
    return _unique([canonical, *phrases])


def sample_paraphrase(primitive_id: int, rng: random.Random) -> str:
    """A phrasing of ``primitive_id`` drawn uniformly with ``rng``."""
    return rng.choice(paraphrases(primitive_id))


def supervision_for(action: np.ndarray, rng: random.Random | None = None) -> str:
    """The language supervision of a single-axis 8D action (STA's steps, a clipped teleop step).

    A primitive's action gets a paraphrase drawn with ``rng`` (its canonical text when ``rng``
    is None); a free-form amount, such as a sub-centimetre remainder or a motion the workspace
    shortened, gets a plain description that the offline translator reads back to the action.
    """
    primitive = int(MotionVocabulary.default().match_actions(action[None])[0])
    if primitive != NO_MOTION:
        return PRIMITIVE_TEXTS[primitive] if rng is None else sample_paraphrase(primitive, rng)
    dim = int(np.argmax(np.abs(action[:7])))
    value = float(action[dim])
    if dim < 3:
        direction = [("back", "forward"), ("to the right", "to the left"), ("down", "up")][dim][value > 0]
        return f"move arm {direction} by {abs(value) * 100:.1f}cm"
    degrees = f"{np.degrees(abs(value)):.0f} degrees"
    if dim == 4:
        return f"tilt arm {'down' if value > 0 else 'up'} {degrees}"
    verb, noun = PRIMITIVE_TEXTS[dim * 8].split()[:2]  # roll arm / yaw arm / rotate gripper
    return f"{verb} {noun} {degrees} {'clockwise' if value > 0 else 'counterclockwise'}"


@cache
def phrase_to_primitive() -> dict[str, int]:
    """Every generated phrasing (lower case) -> its primitive id."""
    return {p.lower(): pid for pid in range(NUM_PRIMITIVES) for p in paraphrases(pid)}


# --------------------------------------------------------------------------------------------
# 7D action -> supervision type (labels Open X-Embodiment for pretraining)
# --------------------------------------------------------------------------------------------

POSITION_WEIGHT = 7.854
"""Position dims are multiplied by this before taking the dominant axis (0.01 m ~ 0.0785 rad)."""
POSITION_THRESHOLD_M = 0.01
ROTATION_THRESHOLD_RAD = 0.08727
GRIPPER_EVENT_THRESHOLD = 0.5
POSITION_BIN_EDGES = np.array([-0.15, -0.075, -0.03, 0.0, 0.03, 0.075, 0.15])
ROTATION_BIN_EDGES = np.array([-1.1781, -0.5236, -0.1746, 0.0, 0.1746, 0.5236, 1.1781])


def label_actions_7d(actions: np.ndarray) -> np.ndarray:
    """Supervision type per step of one episode of standardised 7D actions, NO_MOTION if none.

    ``actions`` is (T, 7) with the gripper absolute, 1 open / 0 closed. The rule:

    1. the dominant axis is the argmax of ``|a[:6]|`` with the position dims weighted by
       POSITION_WEIGHT; its sign is the sign of the value;
    2. the step counts only if that value exceeds 0.01 m (position) or 0.08727 rad (rotation);
    3. the value is binned with right-closed intervals into one of 8 granularities;
    4. a gripper change ``g[t+1] - g[t]`` (0 at the last step) beyond 0.5 makes the step
       "open the gripper" (positive) or "close the gripper" (negative), overriding 1-3.

    The thresholds are strict, so a step of exactly 1 cm (or the table's 0.0872 rad) is not a
    motion: the 1 cm / 5 degree types come from values in (0.01, 0.03] m / (0.08727, 0.1746] rad.
    """
    actions = np.asarray(actions, dtype=np.float64)
    if actions.ndim != 2 or actions.shape[1] != 7:
        raise ValueError(f"expected (T, 7) actions, got shape {actions.shape}")
    if not np.isfinite(actions).all():
        raise ValueError("actions contain NaN or inf")
    motion = actions[:, :6]
    weighted = np.abs(motion) * np.array([POSITION_WEIGHT] * 3 + [1.0] * 3)
    axis = weighted.argmax(axis=1)
    value = motion[np.arange(len(motion)), axis]
    is_position = axis < 3
    threshold = np.where(is_position, POSITION_THRESHOLD_M, ROTATION_THRESHOLD_RAD)
    bins = np.where(
        is_position,
        np.digitize(value, POSITION_BIN_EDGES, right=True),
        np.digitize(value, ROTATION_BIN_EDGES, right=True),
    )
    types = np.where(np.abs(value) > threshold, axis * 8 + bins, NO_MOTION)

    gripper_delta = np.zeros(len(actions))
    gripper_delta[:-1] = np.diff(actions[:, 6])
    types = np.where(gripper_delta > GRIPPER_EVENT_THRESHOLD, OPEN_TYPE, types)
    types = np.where(gripper_delta < -GRIPPER_EVENT_THRESHOLD, CLOSE_TYPE, types)
    return types.astype(np.int64)


# --------------------------------------------------------------------------------------------
# 8D <-> 7D and the primitive list as data
# --------------------------------------------------------------------------------------------


def fold_gripper_rotation(actions8: np.ndarray) -> np.ndarray:
    """(N, 8) -> (N, 7): gripper rotation added to yaw, the gripper *command* kept last."""
    actions8 = np.asarray(actions8, dtype=np.float32)
    if actions8.ndim != 2 or actions8.shape[1] != 8:
        raise ValueError(f"expected (N, 8) actions, got shape {actions8.shape}")
    folded = np.concatenate([actions8[:, :6], actions8[:, 7:]], axis=1)
    folded[:, 5] += actions8[:, 6]
    return folded


def gripper_commands_to_states(commands: np.ndarray, initial: float = GRIPPER_OPEN) -> np.ndarray:
    """Absolute gripper state (1 open, 0 closed) after each command (-1 keep, 0 close, 1 open)."""
    commands = torch.from_numpy(np.asarray(commands, dtype=np.float32))
    return gripper_states_after(commands, torch.tensor(initial)).numpy()


def gripper_states_before(commands: np.ndarray, initial: float = GRIPPER_OPEN) -> np.ndarray:
    """Absolute gripper state (1 open, 0 closed) before each command: what a recorded frame shows."""
    return np.concatenate([[initial], gripper_commands_to_states(commands, initial)[:-1]]).astype(np.float32)


def gripper_states_after(commands: torch.Tensor, before: torch.Tensor) -> torch.Tensor:
    """(..., T) gripper commands -> the absolute state (1 open, 0 closed) after each of them,
    starting from the state ``before`` (shape ``...``)."""
    states = torch.empty_like(commands)
    state = before.to(commands.dtype)
    for t in range(commands.shape[-1]):
        command = commands[..., t]
        state = torch.where(command == GRIPPER_KEEP, state, (command > 0.5).to(commands.dtype))
        states[..., t] = state
    return states


def actions8_to_actions7(actions8: np.ndarray, initial_gripper: float = GRIPPER_OPEN) -> np.ndarray:
    """Convert a sequence of 8D commands to 7D actions (rule in the module docstring).

    ``initial_gripper`` is the absolute gripper state before the first command (1 open).
    """
    actions7 = fold_gripper_rotation(actions8)
    actions7[:, 6] = gripper_commands_to_states(actions7[:, 6], initial_gripper)
    return actions7


@dataclass(frozen=True, eq=False)
class MotionVocabulary:
    """An ordered list of language motion primitives with their lookup actions.

    The default is the paper's 58 primitives. Because actions are language, a user can swap in
    their own list at inference (``from_json``) without retraining. The JSON file is an object
    mapping each primitive's text to its action vector, in order, as Appendix B prints it.
    """

    texts: tuple[str, ...]
    actions: np.ndarray

    def __post_init__(self) -> None:
        if len(self.texts) != len(self.actions) or self.actions.ndim != 2 or not self.texts:
            raise ValueError("a vocabulary needs one action vector per primitive text")
        if len(set(self.texts)) != len(self.texts):
            raise ValueError("primitive texts must be unique")

    @classmethod
    def default(cls) -> MotionVocabulary:
        return cls(PRIMITIVE_TEXTS, LOOKUP_TABLE)

    @classmethod
    def from_json(cls, path: str | Path) -> MotionVocabulary:
        path = Path(path)
        try:
            table = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"cannot read primitives from {path}: {err}") from err
        if not isinstance(table, dict) or not table:
            raise ValueError(f"{path}: expected a JSON object mapping primitive text to action vector")
        lengths = {len(v) if isinstance(v, list) else -1 for v in table.values()}
        if len(lengths) != 1 or -1 in lengths:
            raise ValueError(f"{path}: every action must be a list of numbers of the same length")
        return cls(tuple(table), np.asarray(list(table.values()), dtype=np.float32))

    def to_json(self, path: str | Path) -> None:
        table = {t: [float(x) for x in a] for t, a in zip(self.texts, self.actions, strict=True)}
        Path(path).write_text(json.dumps(table, indent=1))

    @property
    def action_dim(self) -> int:
        return self.actions.shape[1]

    def __len__(self) -> int:
        return len(self.texts)

    def match_actions(self, actions: np.ndarray) -> np.ndarray:
        """Index of the primitive each action row equals (within MATCH_TOLERANCE), or NO_MOTION.

        The one place a frame's ``motion_id`` is derived: converters, translation, STA's
        supervision and the policy at training time all call it.

        For 8D actions the gripper column of a recorded step may hold the absolute gripper
        state instead of the ``keep`` command, so it is ignored for arm motions; an action with
        no arm motion is "close" when its gripper value is <= 0.5 and "open" when it is 1.
        This is how the authors labelled their in-domain data.
        """
        actions = np.asarray(actions, dtype=np.float32)
        if actions.ndim != 2 or actions.shape[1] != self.action_dim:
            raise ValueError(f"expected (N, {self.action_dim}) actions, got shape {actions.shape}")
        compare = slice(0, 7) if self.action_dim == 8 else slice(None)
        close = np.isclose(actions[:, None, compare], self.actions[None, :, compare], atol=MATCH_TOLERANCE).all(-1)
        if self.action_dim == 8:
            arm_still = np.abs(actions[:, :7]).max(axis=1) <= MATCH_TOLERANCE
            table_still = np.abs(self.actions[:, :7]).max(axis=1) <= MATCH_TOLERANCE
            close[:, table_still] = False
            gripper = actions[:, 7]
            for idx in np.flatnonzero(table_still):
                want_open = self.actions[idx, 7] > 0.5
                hit = arm_still & ((gripper > 0.5) if want_open else ((gripper >= 0) & (gripper <= 0.5)))
                close[hit, idx] = True
        found = close.any(axis=1)
        return np.where(found, close.argmax(axis=1), NO_MOTION).astype(np.int64)

    def actions_for(self, action_dim: int) -> np.ndarray:
        """The lookup actions in ``action_dim`` dims: the table itself, or 8D folded to 7D.

        For 7D the gripper column holds the 8D command (-1 keep, 0 close, 1 open); the
        policy resolves ``keep`` against its running gripper state.
        """
        if action_dim == self.action_dim:
            return self.actions
        if self.action_dim == 8 and action_dim == 7:
            return fold_gripper_rotation(self.actions)
        raise ValueError(f"cannot turn {self.action_dim}D primitives into {action_dim}D actions")
