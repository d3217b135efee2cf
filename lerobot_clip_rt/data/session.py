"""One language-teleoperation episode: say, translate, validate, execute, record."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lerobot_clip_rt.data.episodes import DONE, HELP
from lerobot_clip_rt.data.translate import Translation, TranslationError
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.vocabulary import GRIPPER_KEEP, MotionVocabulary, supervision_for


class Translator(Protocol):
    def translate(self, text: str) -> Translation: ...


class StepRecorder(Protocol):
    """Where executed steps go: an ``EpisodeWriter`` on disk, or frames kept in memory."""

    def write_step(self, *, image: np.ndarray, instruction: str, supervision: str, action: np.ndarray,
                   **poses_and_source: object) -> object: ...  # fmt: skip


@dataclass
class EpisodeOutcome:
    success: bool
    steps: int
    refused: int
    clipped: int


def step_and_record(
    env: TabletopEnv,
    action: np.ndarray,
    image: np.ndarray,
    writer: StepRecorder,
    supervision: str | None,
    source: str = "teleop",
) -> tuple[dict, bool, bool, dict]:
    """Execute ``action``; record it with ``image`` (the view before it) unless ``supervision`` is None.

    The executed action (after workspace clipping) is what gets recorded, with a supervision
    that says it: when the workspace shortened the motion ("move forward 20 cm" executed as
    10 cm), the text describes what was executed and the operator's words are kept as the
    step's ``utterance``, so no frame pairs an image with a text that names another action. A
    step the workspace cut to nothing is not recorded.
    Returns ``(observation, terminated, truncated, info)``.
    """
    prev_pose, prev_joint = env.state()[:6], env.joints()
    observation, _, terminated, truncated, info = env.step(action)
    executed, utterance = info["executed_action"], None
    if supervision is not None and info["clipped"]:
        moved = np.abs(executed[:7]).max() > 1e-4 or executed[7] != GRIPPER_KEEP
        utterance, supervision = supervision, (supervision_for(executed) if moved else None)
    if supervision is not None:
        writer.write_step(
            image=image,
            instruction=env.task_description,
            supervision=supervision,
            utterance=utterance,
            action=executed,
            prev_eef_pose=prev_pose,
            eef_pose=env.state()[:6],
            prev_joint=prev_joint,
            joint=env.joints(),
            source=source,
        )
    return observation, terminated, truncated, info


def run_episode(
    env: TabletopEnv,
    say: Callable[[np.ndarray], str],
    translator: Translator,
    writer: StepRecorder,
    tell: Callable[[str], None],
    max_utterances: int,
) -> EpisodeOutcome:
    """Run one episode from the env's current state until ``done`` or the utterance budget.

    ``say(image)`` returns the operator's next supervision; ``tell`` reports back to them.
    Refused translations execute nothing and are not recorded; ``help`` lists the primitives.
    Every executed step is echoed, and the end says whether the task succeeded.
    """
    image = env.camera_image()
    steps = refused = clipped = 0
    for _ in range(max_utterances):
        text = say(image).strip()
        if text.lower() == DONE:
            break
        if text.lower() == HELP:
            texts = MotionVocabulary.default().texts
            rows = ("; ".join(texts[i : i + 8]) for i in range(0, len(texts), 8))
            tell("say a motion in your own words, such as (or 'done' to end):\n  " + "\n  ".join(rows))
            continue
        try:
            translation = translator.translate(text)
        except TranslationError as err:
            refused += 1
            tell(f"not executed: {err}")
            continue
        observation, terminated, truncated, info = step_and_record(env, translation.action, image, writer, text)
        if info["clipped"]:
            clipped += 1
            tell("the workspace limit shortened that motion")
        tell(f"executed: {supervision_for(info['executed_action'])}")
        steps += 1
        image = observation["pixels"]["image"]
        if truncated and not terminated:
            tell("the step budget of this task is used up")
    success = bool(env.task.success(env.robot, env.episode))
    tell(f"the task {'succeeded' if success else 'is not solved'}: {env.task_description}")
    return EpisodeOutcome(success=success, steps=steps, refused=refused, clipped=clipped)
