"""Collaboration at rollout (paper Section IV-E, Appendix G): human corrections and LLM guidance.

``clip-rt-rollout`` runs a trained CLIP-RT policy in a LeRobot env, step by step, with LeRobot's
own observation and processor pipeline, and lets two partners act on its language-level choice:

* **Corrections.** Before each step the corrector may say a correction in natural language
  ("move left a tiny bit"); a teleop translator turns it into the action executed instead of
  the policy's. ``--corrector=human`` asks a person (Enter accepts the policy's choice);
  ``--corrector=scripted`` is the sim's non-expert operator, who intervenes when the policy's
  choice moves away from its current sub-goal. ``--max_corrections`` caps them per episode.
* **LLM guidance.** Each step the image, the instruction and the candidate actions go to an
  OpenAI-compatible endpoint with a prompt adapted from Appendix G; CLIP-RT's score of every
  primitive in a direction the reply calls Appropriate is multiplied by ``1 + alpha^t`` and by
  ``1 - alpha^t`` for Inappropriate ones (t = steps since the episode began). A timeout or a
  malformed reply never stops the rollout: CLIP-RT's own scores are used and the log says so.

``--corrector=scripted --budgets='[0,2,4]'`` runs the paper's intervention experiment and
prints success per budget. ``--record_to=DIR`` saves tabletop rollouts as language-teleop
episodes, ready for ``clip-rt-convert teleop``; ``--record`` chooses which steps become
supervision: ``corrections`` (default: only the steps a person or the scripted operator
corrected, each labelled with its correction, so a failing policy's own choices never become
training data), ``successful`` (every step of the episodes that succeeded: policy steps carry
the chosen primitive) or ``all``. Only ``successful`` and ``all`` episodes are whole
trajectories that STA can replay.
"""

from __future__ import annotations

import ast
import base64
import io
import json
import logging
import random
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs import make_env, make_env_pre_post_processors, preprocess_observation
from lerobot.envs.configs import EnvConfig
from lerobot.policies import make_pre_post_processors
from PIL import Image
from tqdm import tqdm

import lerobot_policy_clip_rt  # noqa: F401  (registers the policies, their processor steps and the tabletop env)
from lerobot_clip_rt.data.episodes import DONE, EpisodeWriter, claim_task_folder, next_free_episode
from lerobot_clip_rt.data.operator import ScriptedOperator
from lerobot_clip_rt.data.session import step_and_record
from lerobot_clip_rt.data.translate import TRANSLATORS, OfflineTranslator, TranslationError, make_translator
from lerobot_clip_rt.envs.configuration_tabletop import ClipRTTabletopEnv
from lerobot_clip_rt.envs.tabletop import TabletopEnv
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.llm import ChatClient, LLMConfig, LLMError
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.supervision import TASK_KEY
from lerobot_clip_rt.vocabulary import GRIPPER_KEEP, MotionVocabulary

PAPER_CANDIDATES = ("move arm back", "move arm forward", "move arm to the right", "move arm to the left")

GUIDANCE_PROMPT = """TASK DESCRIPTION:
You are a generalist agent controlling a physical robot arm with a two-finger gripper, under natural \
language supervision from humans. Return a Python dictionary with two keys, "Appropriate" and \
"Inappropriate", each mapping to a Python list: the most appropriate action the robot should take right \
now given its current position and orientation, and the most inappropriate actions it should avoid.

ACTION CANDIDATES:
{candidates}

ENVIRONMENT SETUP:
The 3D Cartesian coordinate system of the environment is defined as follows:
1. The x-axis is in the depth direction, increasing away from the robot.
2. The y-axis is in the horizontal direction, increasing to the left.

RULES:
1. Output a single action for "Appropriate" and one or more actions for "Inappropriate".
2. Align the robot arm horizontally (right and left) first.
3. Use only the action candidates, written exactly as above.

OUTPUT FORMAT:
A Python dictionary with the keys "Appropriate" and "Inappropriate", and nothing else."""


class GuidanceError(ValueError):
    """The LLM gave no usable guidance this step (timeout, transport error, malformed reply)."""


@dataclass
class GuidanceConfig:
    enable: bool = False
    llm: LLMConfig = field(default_factory=LLMConfig)
    alpha: float = 0.7
    # Each candidate names the primitives whose text starts with it ("move arm to the left" ->
    # its 1 / 5 / 10 / 20 cm versions).
    candidates: list[str] = field(default_factory=lambda: list(PAPER_CANDIDATES))


class LLMGuide:
    """Asks an OpenAI-compatible endpoint which candidates fit, and reweights CLIP-RT's scores."""

    def __init__(self, config: GuidanceConfig, primitive_texts: tuple[str, ...]):
        if not 0 <= config.alpha <= 1:
            raise ValueError(f"--guidance.alpha must be in [0, 1], got {config.alpha}")
        self.config = config
        self.chat = ChatClient(config.llm)
        self.members = {}
        for candidate in config.candidates:
            ids = [i for i, t in enumerate(primitive_texts) if t == candidate or t.startswith(candidate + " ")]
            if not ids:
                raise ValueError(f"guidance candidate {candidate!r} names no primitive of the policy's vocabulary")
            self.members[candidate.lower()] = ids

    def ask(self, image: np.ndarray, instruction: str) -> tuple[list[str], list[str]]:
        """(appropriate, inappropriate) candidates for this view; raises GuidanceError."""
        system = GUIDANCE_PROMPT.format(candidates=json.dumps(self.config.candidates, indent=1))
        buffer = io.BytesIO()
        Image.fromarray(image).save(buffer, format="PNG")
        url = "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()
        user = [
            {"type": "text", "text": f"Instruction: {instruction}.\nWhich way should the robot move?"},
            {"type": "image_url", "image_url": {"url": url}},
        ]
        try:
            reply = self.chat.complete(system, user)
        except LLMError as err:
            raise GuidanceError(str(err)) from err
        return self.parse(reply)

    def parse(self, reply: str) -> tuple[list[str], list[str]]:
        match = re.search(r"\{.*\}", reply, flags=re.DOTALL)
        if not match:
            raise GuidanceError(f"no dictionary in the reply {reply[:120]!r}")
        try:
            answer = ast.literal_eval(match.group(0))
        except (ValueError, SyntaxError) as err:
            raise GuidanceError(f"unreadable dictionary {match.group(0)[:120]!r}") from err
        lists = []
        for key in ("Appropriate", "Inappropriate"):
            value = answer.get(key) if isinstance(answer, dict) else None
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise GuidanceError(f"{key!r} is not a list of strings in {match.group(0)[:120]!r}")
            unknown = [v for v in value if v.strip().lower() not in self.members]
            if unknown:
                raise GuidanceError(f"{key!r} names actions that are not candidates: {unknown}")
            lists.append([v.strip().lower() for v in value])
        return lists[0], lists[1]

    def reweight(self, scores: torch.Tensor, appropriate: list[str], inappropriate: list[str], t: int) -> torch.Tensor:
        """Scores (P,) times 1 + alpha^t for appropriate primitives and 1 - alpha^t for inappropriate ones."""
        factor = torch.ones_like(scores)
        weight = self.config.alpha**t
        for candidate in inappropriate:
            factor[self.members[candidate]] = 1 - weight
        for candidate in appropriate:
            factor[self.members[candidate]] = 1 + weight
        return scores * factor


class HumanCorrector:
    """A person at the terminal: Enter accepts the policy's choice, text replaces it."""

    def reset(self, env: Any) -> None:
        """A person needs no per-episode set-up."""

    def correction(self, env: Any, vocabulary: MotionVocabulary, scores: torch.Tensor) -> str | None:
        top = scores.argsort(descending=True)[:3]
        shown = ", ".join(f"{vocabulary.texts[i]} ({float(scores[i]):.2f})" for i in top)
        choice = vocabulary.texts[int(top[0])]
        text = input(f"CLIP-RT: {choice!r}  [top: {shown}]  Enter = accept, or type a correction> ").strip()
        return text or None


class ScriptedCorrector:
    """The sim's non-expert operator: corrects a choice that does not move towards its sub-goal."""

    def __init__(self, seed: int):
        self.operator = ScriptedOperator(random.Random(seed), misjudge_probability=0.0)
        self.translator = OfflineTranslator()

    def reset(self, env: TabletopEnv) -> None:
        self.operator.reset(env)

    def correction(self, env: TabletopEnv, vocabulary: MotionVocabulary, scores: torch.Tensor) -> str | None:
        choice_action = vocabulary.actions[int(scores.argmax())]
        text = self.operator.next_supervision(env)
        if text == DONE:
            return None
        wanted = self.translator.translate(text).action
        if wanted[7] != GRIPPER_KEEP:  # the operator wants the gripper opened or closed
            return None if choice_action[7] == wanted[7] else text
        axis = int(np.argmax(np.abs(wanted[:6])))
        along = choice_action[axis] * np.sign(wanted[axis])
        others = np.delete(np.abs(choice_action[:6]), axis).max(initial=0.0)
        helps = along > 0 and others < 1e-9 and choice_action[7] == GRIPPER_KEEP
        return None if helps else text


RECORD_CHOICES = ("corrections", "successful", "all")


@dataclass
class RolloutConfig:
    # A trained CLIP-RT checkpoint (.../checkpoints/<step>/pretrained_model).
    policy_path: Path = Path("outputs/train/checkpoints/last/pretrained_model")
    env: EnvConfig = field(default_factory=ClipRTTabletopEnv)
    # Episodes per correction budget.
    episodes: int = 10
    # Scene seed of the first episode (then +1 per episode).
    seed: int = 1000
    # none | human | scripted (the scripted operator; clip_rt_tabletop only).
    corrector: str = "none"
    # Corrections allowed per episode (the paper: 2 and 4); None is unlimited.
    max_corrections: int | None = None
    # Run the intervention experiment over these budgets instead (e.g. [0,2,4]).
    budgets: list[int] = field(default_factory=list)
    translator: str = "offline"  # offline | llm (translates corrections)
    llm: LLMConfig = field(default_factory=LLMConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    # Save tabletop rollouts as language-teleop episodes here (raw/task_0/episode_<i>).
    record_to: Path | None = None
    # Which steps --record_to keeps as supervision: corrections | successful | all (see above).
    record: str = "corrections"
    # Torch device of the policy (cpu, cuda, mps).
    device: str = "cpu"

    def __post_init__(self) -> None:
        if self.corrector not in ("none", "human", "scripted"):
            raise ConfigError("--corrector must be none, human or scripted")
        if self.translator not in TRANSLATORS:
            raise ConfigError(f"--translator must be one of {', '.join(TRANSLATORS)}")
        if self.record not in RECORD_CHOICES:
            raise ConfigError(f"--record must be one of {', '.join(RECORD_CHOICES)}, got '{self.record}'")
        if self.budgets and self.corrector == "none":
            raise ConfigError("--budgets needs a corrector (--corrector=scripted for the experiment)")


@dataclass
class EpisodeLog:
    success: bool
    steps: int
    corrections: int
    guidance_failures: int
    events: list[dict]


class Rollout:
    """One policy, one single-env LeRobot vector env and its processors; episodes on demand."""

    def __init__(self, config: RolloutConfig):
        self.config = config
        saved_type = PreTrainedConfig.from_pretrained(config.policy_path).type
        if saved_type != ClipRTPolicy.name:
            raise ValueError(
                f"{config.policy_path} is a {saved_type} policy; collaboration needs clip_rt's language actions"
            )
        self.policy = ClipRTPolicy.from_pretrained(config.policy_path)
        self.policy.config.device = config.device
        self.policy.to(config.device).eval()
        overrides = {"device_processor": {"device": config.device}}
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            self.policy.config, pretrained_path=str(config.policy_path), preprocessor_overrides=overrides
        )
        self.env_preprocessor, self.env_postprocessor = make_env_pre_post_processors(
            env_cfg=config.env, policy_cfg=self.policy.config
        )
        suites = make_env(config.env, n_envs=1, use_async_envs=False)
        self.vector_env = next(iter(next(iter(suites.values())).values()))
        # Stepped directly (not through the vector env's autoreset) so the last step's info and
        # state are the episode's own; observations get the batch axis LeRobot's pipeline expects.
        self.single_env = self.vector_env.envs[0]
        self.env = self.single_env.unwrapped
        if (config.corrector == "scripted" or config.record_to) and not isinstance(self.env, TabletopEnv):
            raise ValueError("--corrector=scripted and --record_to need --env.type=clip_rt_tabletop")
        self.translator = make_translator(config.translator, config.llm)
        self.guide = LLMGuide(config.guidance, self.policy.vocabulary.texts) if config.guidance.enable else None

    def _batch(self, observation: dict) -> tuple[dict, np.ndarray]:
        observation = preprocess_observation(_batched(observation))
        observation[TASK_KEY] = [self.env.task_description]
        observation = self.env_preprocessor(observation)
        image = observation[self.policy.config.camera_key][0]
        view = (image.permute(1, 2, 0).clamp(0, 1).cpu().numpy() * 255).round().astype(np.uint8)
        return self.preprocessor(observation), view

    def _to_env(self, action: torch.Tensor) -> np.ndarray:
        transition = self.env_postprocessor({"action": self.postprocessor(action)})
        return transition["action"].cpu().numpy()

    def _correction_action(self, text: str) -> torch.Tensor:
        return self.policy.command_actions(self.translator.translate(text).action[None])

    def episode(self, seed: int, corrector: Any, max_corrections: int | None) -> EpisodeLog:
        observation, _ = self.single_env.reset(seed=seed)
        self.policy.reset()
        if corrector is not None:
            corrector.reset(self.env)
        writer = self._writer(seed) if self.config.record_to else None
        corrections = failures = 0
        events: list[dict] = []
        success = False
        for t in range(self.env.episode_length):
            batch, view = self._batch(observation)
            scores = self.policy.score_primitives(batch)[0]
            event: dict[str, Any] = {"step": t}
            if self.guide is not None:
                try:
                    appropriate, inappropriate = self.guide.ask(view, self.env.task_description)
                    scores = self.guide.reweight(scores, appropriate, inappropriate, t)
                    event["guidance"] = {"appropriate": appropriate, "inappropriate": inappropriate}
                except GuidanceError as err:
                    failures += 1
                    event["guidance"] = f"unavailable ({err}); CLIP-RT's own scores used"
                    logging.warning("step %d: LLM guidance unavailable (%s); CLIP-RT's own scores used", t, err)
            choice = int(scores.argmax())
            choice_text = self.policy.vocabulary.texts[choice]
            supervision, action = choice_text, None
            if corrector is not None and (max_corrections is None or corrections < max_corrections):
                text = corrector.correction(self.env, self.policy.vocabulary, scores)
                if text is not None:
                    try:
                        action = self._correction_action(text)
                        corrections += 1
                        supervision = text
                        event["correction"] = text
                        logging.info("step %d: correction %r replaces %r", t, text, choice_text)
                    except TranslationError as err:
                        event["refused_correction"] = f"{text!r}: {err}"
            if action is None:
                action = self.policy.actions_of(torch.tensor([choice], device=scores.device))
            event["executed"] = supervision
            events.append(event)
            env_action = self._to_env(action)
            if writer is None:
                observation, _, terminated, truncated, info = self.single_env.step(env_action[0])
            else:
                source = "correction" if "correction" in event else "policy"
                keep = self.config.record != "corrections" or source == "correction"
                observation, terminated, truncated, info = step_and_record(
                    self.env, env_action[0], view, writer, supervision if keep else None, source
                )
            success = bool(info.get("is_success", False))
            if terminated or truncated:
                break
        if writer is not None:
            self._finish(writer, success, len(events), corrections)
        return EpisodeLog(success, len(events), corrections, failures, events)

    def _finish(self, writer: EpisodeWriter, success: bool, steps: int, corrections: int) -> None:
        """Keep the episode if ``--record`` wants any of it; an episode with nothing to keep is removed."""
        if writer.steps_written == 0 or (self.config.record == "successful" and not success):
            shutil.rmtree(writer.directory)
            return
        writer.finish(success=success, steps=steps, corrections=corrections, recorded=self.config.record)

    def _writer(self, seed: int) -> EpisodeWriter:
        directory = next_free_episode(claim_task_folder(self.config.record_to, 0, self.env.task.name))
        meta = {"task": self.env.task.name, "seed": seed, "instruction": self.env.task_description}
        return EpisodeWriter(directory, meta)

    def close(self) -> None:
        self.vector_env.close()


def _batched(tree: Any) -> Any:
    """A single env's observation with a leading batch axis of 1, as a 1-env vector env gives it."""
    if isinstance(tree, dict):
        return {key: _batched(value) for key, value in tree.items()}
    return np.asarray(tree)[None]


def _corrector(config: RolloutConfig, episode: int) -> HumanCorrector | ScriptedCorrector | None:
    if config.corrector == "human":
        return HumanCorrector()
    return ScriptedCorrector(config.seed + episode) if config.corrector == "scripted" else None


def run(config: RolloutConfig) -> dict[str, Any]:
    """Roll out; with ``budgets``, once per budget on the same seeds. Returns the results."""
    rollout = Rollout(config)
    try:
        budgets = config.budgets or [config.max_corrections]
        results = {}
        for budget in budgets:
            logs = []
            for episode in tqdm(range(config.episodes), desc=f"rollout (corrections <= {budget})", unit="episode"):
                logs.append(rollout.episode(config.seed + episode, _corrector(config, episode), budget))
            results[str(budget)] = {
                "success_rate": float(np.mean([log.success for log in logs])),
                "mean_corrections": float(np.mean([log.corrections for log in logs])),
                "guidance_failures": int(sum(log.guidance_failures for log in logs)),
                "episodes": [log.__dict__ for log in logs],
            }
        return results
    finally:
        rollout.close()
