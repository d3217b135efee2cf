"""CLIP-RT (paper Section III-B): contrastive imitation learning over language motion primitives.

Training pulls the context ``c`` (``ClipBackbone.context``: the L2-normalised sum of the normalised
``f(image)`` and ``g(prompt(instruction))``) towards the embedding of the
frame's natural-language supervision and away from the other supervisions of the batch
(``lerobot_clip_rt.loss``). At inference the context is scored against every primitive of the
motion vocabulary; the best one is executed through its lookup action.
"""

from __future__ import annotations

import logging
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.loss import contrastive_imitation_loss, gather_batches, motion_keys_from, pairwise_logits
from lerobot_clip_rt.policies.clip_rt.configuration_clip_rt import ClipRTConfig
from lerobot_clip_rt.policies.common.modeling_clip_backbone import ClipBackbonePolicy
from lerobot_clip_rt.supervision import INDEX, VOCABULARY_FILE, SupervisionTable
from lerobot_clip_rt.vocabulary import (
    GRIPPER_KEEP,
    MATCH_TOLERANCE,
    NO_MOTION,
    MotionVocabulary,
    fold_gripper_rotation,
    is_hold,
    sample_paraphrase,
    supervision_for,
)


class ClipRTPolicy(ClipBackbonePolicy):
    """CLIP-RT as a LeRobot policy.

    ``select_action`` encodes only the image per step: the primitive embeddings and each
    instruction's embedding come from the backbone's cache.
    """

    config_class = ClipRTConfig
    name = "clip_rt"

    def __init__(
        self,
        config: ClipRTConfig,
        dataset_meta: Any | None = None,
        load_backbone_weights: bool = True,
        **kwargs: Any,
    ):
        super().__init__(config, load_backbone_weights, logit_bias_init=config.logit_bias_init)
        self.supervision = SupervisionTable.from_dataset_root(dataset_meta.root) if dataset_meta is not None else None
        own = self.supervision.vocabulary if self.supervision is not None else None
        if config.primitives_path is None and own is not None and own.texts != MotionVocabulary.default().texts:
            # A dataset whose motion ids index primitives of its own (a k-means vocabulary): score
            # those; the saved config names the file, as --policy.primitives_path would.
            config.primitives_path = str((Path(dataset_meta.root) / "meta" / VOCABULARY_FILE).resolve())
            logging.info("clip_rt: scoring the dataset's %d primitives (%s)", len(own), config.primitives_path)
        self.set_vocabulary(
            MotionVocabulary.from_json(config.primitives_path) if config.primitives_path else MotionVocabulary.default()
        )
        if self.supervision is not None:
            self._check_dataset_vocabulary(self.supervision.vocabulary, dataset_meta.root)
        self.reset()

    def _check_dataset_vocabulary(self, dataset_vocabulary: MotionVocabulary | None, root: Any) -> None:
        """Refuse to train when the dataset's motion ids index another vocabulary than the policy's."""
        if dataset_vocabulary is None or dataset_vocabulary.texts == self.vocabulary.texts:
            return
        file = Path(root) / "meta" / VOCABULARY_FILE
        chosen = self.config.primitives_path or "the paper's 58 primitives"
        raise ConfigError(
            f"the dataset's motion ids index the {len(dataset_vocabulary)} primitives of {file}, but the policy "
            f"scores {len(self.vocabulary)} from {chosen}: pass --policy.primitives_path={file}"
        )

    # ------------------------------------------------------------------------------ vocabulary

    def set_vocabulary(self, vocabulary: MotionVocabulary) -> None:
        """Score a new list of primitives from now on (actions are language: no retraining)."""
        action_dim = self.config.output_features[ACTION].shape[0]
        table = vocabulary.actions_for(action_dim)
        self.vocabulary = vocabulary
        self._has_paraphrases = vocabulary.texts == MotionVocabulary.default().texts
        # The texts the context is scored against: the primitives' language, or action tokens.
        self.scored_texts = (
            self.backbone.rare_token_texts(len(vocabulary))
            if self.config.action_representation == "tokens"
            else vocabulary.texts
        )
        # The gripper command of folded 8D primitives (-1 keep) is resolved against a running state.
        self._resolves_gripper = vocabulary.action_dim == 8 and action_dim == 7
        device = self.backbone.logit_scale.device
        self.register_buffer("action_table", torch.as_tensor(table, device=device), persistent=False)

    def reset(self) -> None:
        """Forget the per-episode gripper state (used when 8D primitives drive a 7D env)."""
        self._gripper_state: Tensor | None = None

    # ------------------------------------------------------------------------------ training

    def supervision_targets(self, batch: dict[str, Any]) -> tuple[list[str], Tensor]:
        """Supervision text and primitive id (NO_MOTION if none) of every frame in the batch.

        The dataset's own text is used where a frame has one; elsewhere a paraphrase of the
        frame's primitive is drawn anew each time the frame is seen.
        """
        actions = batch[ACTION]
        size = len(actions)
        texts, motion_ids = [""] * size, np.full(size, NO_MOTION, dtype=np.int64)
        if self.supervision is not None:
            if INDEX not in batch:
                raise KeyError("the batch has no 'index'; it is needed to look up the dataset's supervision")
            texts, motion_ids = self.supervision.lookup(batch[INDEX].cpu().numpy().reshape(-1))
            motion_ids = motion_ids.copy()
        unknown = motion_ids == NO_MOTION
        if unknown.any():
            motion_ids[unknown] = self.vocabulary.match_actions(actions[torch.from_numpy(unknown)].cpu().numpy())
        tokens = self.config.action_representation == "tokens"
        for i, text in enumerate(texts):
            if text and not tokens:
                continue
            if motion_ids[i] == NO_MOTION:
                texts[i] = self._describe_free_form(actions[i].cpu().numpy(), i, batch)
                continue
            pid = int(motion_ids[i])
            if tokens:
                texts[i] = self.scored_texts[pid]
            else:
                texts[i] = sample_paraphrase(pid, random) if self._has_paraphrases else self.vocabulary.texts[pid]
        return texts, torch.from_numpy(motion_ids).to(actions.device)

    def _contrasted_primitive_ids(self, motion_ids: Tensor) -> Tensor:
        """Ids of the primitives this step contrasts: all of them, or ``primitive_sample_size`` of
        them holding the global batch's own (``motion_ids``, the positives) and a uniform draw of
        the others (at least one, which stands for those left out in the loss)."""
        count, size = len(self.scored_texts), self.config.primitive_sample_size
        if size is None or size >= count:
            return torch.arange(count, device=motion_ids.device)
        own = motion_ids[(motion_ids >= 0) & (motion_ids < count)].unique()
        left_out = torch.ones(count, dtype=torch.bool, device=motion_ids.device)
        left_out[own] = False
        others = left_out.nonzero().squeeze(1)
        drawn = others[torch.randperm(len(others), device=others.device)[: max(size - len(own), 1)]]
        return torch.cat([own, drawn]).sort().values

    def _describe_free_form(self, action: np.ndarray, row: int, batch: dict[str, Any]) -> str:
        """Words for a frame with no text whose action is no primitive: a one-axis free-form amount
        ("move left 7 cm" recorded through lerobot-record) is described as the translator reads it."""
        if action.shape == (8,) and self.config.action_representation != "tokens":
            moving = np.abs(action[:7]) > MATCH_TOLERANCE
            if moving.sum() == 1 and action[7] < -0.5:
                return supervision_for(action)
        where = f"frame index {int(batch[INDEX][row])}" if INDEX in batch else f"batch row {row}"
        raise ValueError(f"{where}: no supervision text, and its action {action.tolist()} matches no primitive")

    def forward(self, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        batch = _without_holds(batch)
        if len(batch[ACTION]) == 0 and not _distributed():  # nobody spoke during any of these frames
            return self.backbone.logit_scale * 0.0, {"contrastive_batch": 0.0}
        texts, motion_ids = self.supervision_targets(batch)
        motion_ids, actions = gather_batches(motion_ids, batch[ACTION])  # every process's rows
        context = self.backbone.context(*self.embed(batch, for_loss=True))
        primitive_ids = self._contrasted_primitive_ids(motion_ids) if self.config.contrast_primitives else None
        scored = [self.scored_texts[i] for i in primitive_ids.tolist()] if primitive_ids is not None else []
        embeddings = F.normalize(self.backbone.encode_text(texts + scored), dim=-1)  # one text-tower pass
        supervision, primitives = embeddings[: len(texts)], (embeddings[len(texts) :] if scored else None)
        context, supervision = gather_batches(context, supervision)
        num_primitives = len(self.scored_texts)
        keys = motion_keys_from(motion_ids, actions, num_primitives=num_primitives)
        scale, bias = self.backbone.logit_scale, self.backbone.logit_bias
        vocabulary = (primitives, primitive_ids, num_primitives)
        loss = contrastive_imitation_loss(context, supervision, keys, scale, bias, *vocabulary)
        if primitives is not None and self.config.align_supervision:
            loss = loss + contrastive_imitation_loss(supervision, supervision, keys, scale, bias, *vocabulary)
        with torch.no_grad():
            best = (context @ supervision.T).argmax(dim=1)
            accuracy = (keys[best] == keys).float().mean().item()
            metrics = {"retrieval_accuracy": accuracy, "logit_scale": self.backbone.logit_scale.exp().item()}
            if primitives is not None:  # what inference does: the best of the primitives contrasted
                chosen = primitive_ids[(context @ primitives.T).argmax(dim=1)]
                metrics["primitive_accuracy"] = (chosen == keys).float().mean().item()
        # contrastive_batch: samples the loss compares (all processes' under accelerate launch)
        return loss, metrics | {"contrastive_batch": float(len(keys))}

    # ------------------------------------------------------------------------------ inference

    @torch.no_grad()
    def score_primitives(self, batch: dict[str, Any]) -> Tensor:
        """(B, P) probability of every primitive given the image and the instruction.

        ``sigmoid(scale * cos(c, z) + bias)``: the quantity the loss trains. Column order
        follows ``self.vocabulary.texts``; collaboration (LLM guidance) and plots consume it.
        """
        context = self.backbone.context(*self.embed(batch, for_loss=False))
        primitives = self.backbone.cached_text(self.scored_texts, normalized=True)
        return torch.sigmoid(pairwise_logits(context, primitives, self.backbone.logit_scale, self.backbone.logit_bias))

    def rank_primitives(self, batch: dict[str, Any]) -> list[list[tuple[str, float]]]:
        """Per batch row, every primitive text with its score, best first."""
        scores = self.score_primitives(batch).cpu()
        order = scores.argsort(dim=1, descending=True)
        return [
            [(self.vocabulary.texts[j], float(row[j])) for j in idx] for row, idx in zip(scores, order, strict=True)
        ]

    def actions_of(self, primitive_ids: Tensor) -> Tensor:
        """Lookup actions of chosen primitives, in the dataset's action space."""
        return self._resolve_gripper(self.action_table[primitive_ids])

    def command_actions(self, commands: np.ndarray) -> Tensor:
        """(N, 8) primitive-style commands (e.g. a translated correction) in the dataset's action space."""
        commands = np.asarray(commands, dtype=np.float32)
        if self.action_table.shape[1] == 7:
            commands = fold_gripper_rotation(commands)
        return self._resolve_gripper(torch.as_tensor(commands, device=self.action_table.device))

    def _resolve_gripper(self, actions: Tensor) -> Tensor:
        if self._resolves_gripper:
            if self._gripper_state is None or len(self._gripper_state) != len(actions):
                self._gripper_state = torch.ones(len(actions), device=actions.device)
            command = actions[:, 6]
            self._gripper_state = torch.where(command == GRIPPER_KEEP, self._gripper_state, (command > 0.5).float())
            actions = actions.clone()
            actions[:, 6] = self._gripper_state
        return actions

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Any], **kwargs: Any) -> Tensor:
        return self.select_action(batch)[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Any], **kwargs: Any) -> Tensor:
        """(B, action_dim): the lookup action of the best-scoring primitive."""
        return self.actions_of(self.score_primitives(batch).argmax(dim=1))


def _without_holds(batch: dict[str, Any]) -> dict[str, Any]:
    """The batch without its HOLD frames (lerobot-record's ticks while nobody spoke): they carry
    no supervision. Datasets from the project's converters have none."""
    actions = batch[ACTION]
    if actions.shape[-1] != 8:
        return batch
    keep = ~is_hold(actions.detach().cpu().numpy())
    if keep.all():
        return batch
    rows = torch.from_numpy(keep)
    size = len(actions)
    return {
        key: value[rows.to(value.device)] if isinstance(value, Tensor) and len(value) == size
        else [v for v, k in zip(value, keep, strict=True) if k] if isinstance(value, list) and len(value) == size
        else value
        for key, value in batch.items()
    }  # fmt: skip


def _distributed() -> bool:
    return torch.distributed.is_available() and torch.distributed.is_initialized()
