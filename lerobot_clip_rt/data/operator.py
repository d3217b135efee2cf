"""A scripted non-expert operator for the tabletop sim: it watches the scene and talks.

It follows the task's plan (``Task.plan``: a few sub-goals such as a point to reach or a gripper
command, computed from the sim state) and each step says one natural-language supervision towards
the current sub-goal, drawn from the vocabulary's phrasings (exact, vague, synonyms). Now and then
it misjudges the distance by one granularity and corrects itself on a later step, like a person
would. It says ``done`` when the task succeeds.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from lerobot_clip_rt.data.episodes import DONE
from lerobot_clip_rt.data.session import run_episode
from lerobot_clip_rt.data.translate import OfflineTranslator
from lerobot_clip_rt.envs.skills import Gripper, Reach, SubGoal, Turn
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.vocabulary import (
    CLOSE_PRIMITIVE,
    OPEN_PRIMITIVE,
    POSITION_STEPS_M,
    ROTATION_STEPS_DEG,
    MotionVocabulary,
    sample_paraphrase,
)

TOLERANCE_M = 0.006
TURN_TOLERANCE_RAD = np.radians(10)


class ScriptedOperator:
    """Issues supervision text for ``env`` until its task succeeds, then ``done``."""

    def __init__(self, rng: random.Random, misjudge_probability: float = 0.15):
        self.rng = rng
        self.misjudge_probability = misjudge_probability
        self._plan: Iterator[SubGoal] | None = None
        self._goal: SubGoal | None = None
        self._target: np.ndarray | None = None

    def reset(self, env: TabletopEnv) -> None:
        self._plan = env.task.plan(env)
        self._goal = None

    def feedback(self, message: str) -> None:
        """What the system told the operator (clipping, refused text); the script needs none."""

    def next_supervision(self, env: TabletopEnv) -> str:
        if env.task.success(env.robot, env.episode):
            return DONE
        while True:
            if self._goal is None:
                self._goal = next(self._plan, None)
                if self._goal is None:
                    return DONE
                self._target = self._goal.target() if isinstance(self._goal, Reach) else None
            if isinstance(self._goal, Gripper):
                goal, self._goal = self._goal, None
                if goal.open != env.robot.gripper_open:
                    return sample_paraphrase(OPEN_PRIMITIVE if goal.open else CLOSE_PRIMITIVE, self.rng)
                continue
            if isinstance(self._goal, Turn):
                remaining = self._goal.remaining()
                if abs(remaining) < TURN_TOLERANCE_RAD:
                    self._goal = None
                    continue
                return self._say_turn(remaining, self._goal.dim)
            error = self._target - env.robot.tcp_pose()[0]
            if np.abs(error).max() < TOLERANCE_M:
                self._goal = None
                continue
            return self._say_move(error, self._goal.careful)

    def _say_turn(self, remaining: float, dim: int) -> str:
        """The largest rotation of the table about ``dim`` that does not overshoot by more than 2.5 degrees."""
        degrees = np.degrees(abs(remaining))
        granularity = max([i for i, step in enumerate(ROTATION_STEPS_DEG) if step <= degrees + 2.5] or [0])
        offset = 4 + granularity if remaining > 0 else 3 - granularity
        return sample_paraphrase(dim * 8 + offset, self.rng)

    def _say_move(self, error: np.ndarray, careful: bool) -> str:
        axis = int(np.argmax(np.abs(error)))
        distance = abs(error[axis])
        granularity = max([i for i, step in enumerate(POSITION_STEPS_M) if step <= distance + 0.004] or [0])
        if self.rng.random() < self.misjudge_probability:
            # Misjudged by one granularity, but never overshooting downwards onto the table.
            wrong = granularity + self.rng.choice([-1, 1])
            short_only = careful or (axis == 2 and error[axis] < 0)
            granularity = min(3, max(0, min(wrong, granularity) if short_only else wrong))
        offset = 4 + granularity if error[axis] > 0 else 3 - granularity
        return sample_paraphrase(axis * 8 + offset, self.rng)


@dataclass
class ScriptedFrames:
    """In-memory scripted demos: per frame the image before the step, instruction, words, primitive."""

    images: list[np.ndarray] = field(default_factory=list)
    instructions: list[str] = field(default_factory=list)
    supervisions: list[str] = field(default_factory=list)
    motion_ids: list[int] = field(default_factory=list)
    demos: list[int] = field(default_factory=list)
    """Index of the demo each frame belongs to (demos are collected in seed order)."""

    def first(self, demos: int) -> ScriptedFrames:
        """The frames of the first ``demos`` demos."""
        count = sum(1 for demo in self.demos if demo < demos)
        return ScriptedFrames(*(getattr(self, name)[:count] for name in self.__dataclass_fields__))


@dataclass
class _FrameRecorder:
    """A ``StepRecorder`` that appends each executed step of one demo to ``frames``."""

    frames: ScriptedFrames
    demo: int
    vocabulary: MotionVocabulary

    def write_step(self, *, image: np.ndarray, instruction: str, supervision: str, action: np.ndarray,
                   **_: object) -> None:  # fmt: skip
        self.frames.images.append(image)
        self.frames.instructions.append(instruction)
        self.frames.supervisions.append(supervision)
        self.frames.motion_ids.append(int(self.vocabulary.match_actions(action[None])[0]))
        self.frames.demos.append(self.demo)


def scripted_frames(env: TabletopEnv, demos: int, first_seed: int) -> ScriptedFrames:
    """The scripted operator's demos on seeds ``first_seed + i``, without writing anything.

    The episodes run through ``run_episode`` as in ``clip-rt-teleop``; each frame's primitive is
    that of the executed step (after workspace clipping). For studies and tests that need
    frames in memory rather than a recorded dataset.
    """
    translator, vocabulary, frames = OfflineTranslator(), MotionVocabulary.default(), ScriptedFrames()
    for demo in range(demos):
        env.reset(seed=first_seed + demo)
        operator = ScriptedOperator(random.Random(first_seed + demo))
        operator.reset(env)
        recorder = _FrameRecorder(frames, demo, vocabulary)
        run_episode(env, lambda _, operator=operator: operator.next_supervision(env), translator, recorder,
                    operator.feedback, env.episode_length)  # fmt: skip
    return frames
