"""CLIP-RT+ (paper Section V): CLIP-RT's backbone with an action decoder, trained with L1 on chunks."""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Any

import torch
import torch.nn.functional as F
from lerobot.policies.act.modeling_act import ACTTemporalEnsembler
from lerobot.processor import NormalizerProcessorStep, TransitionKey, create_transition
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_clip_rt.decoder import ActionDecoder, text_tower_shape
from lerobot_clip_rt.policies.clip_rt_plus.configuration_clip_rt_plus import ClipRTPlusConfig
from lerobot_clip_rt.policies.common.modeling_clip_backbone import ClipBackbonePolicy
from lerobot_clip_rt.supervision import INDEX, ActionChunkTable
from lerobot_clip_rt.vocabulary import gripper_states_after

ACTION_IS_PAD = "action_is_pad"


class ClipRTPlusPolicy(ClipBackbonePolicy):
    """Predicts ``chunk_size`` actions per query; ``select_action`` serves them from a queue."""

    config_class = ClipRTPlusConfig
    name = "clip_rt_plus"

    def __init__(
        self,
        config: ClipRTPlusConfig,
        dataset_meta: Any | None = None,
        load_backbone_weights: bool = True,
        **kwargs: Any,
    ):
        super().__init__(config, load_backbone_weights)
        width, layers, heads, quick_gelu = text_tower_shape(config.clip_model)
        self.decoder = ActionDecoder(
            embed_dim=self.backbone.embed_dim,
            chunk_size=config.chunk_size,
            action_dim=config.output_features[ACTION].shape[0],
            width=config.decoder_width or width,
            layers=layers if config.decoder_layers is None else config.decoder_layers,
            heads=config.decoder_heads or heads,
            quick_gelu=quick_gelu,
            head_hidden_dim=config.head_hidden_dim or self.backbone.embed_dim,
        )
        if config.freeze_backbone:
            self.backbone.requires_grad_(False)
        self.chunks = self._chunk_table(dataset_meta) if dataset_meta is not None else None
        self.reset()

    def _chunk_table(self, dataset_meta: Any) -> ActionChunkTable:
        """The dataset's chunks, normalised as the preprocessor normalises ``action``."""
        table = ActionChunkTable.from_dataset_root(dataset_meta.root, self.config.chunk_size)
        normalize = NormalizerProcessorStep(
            features={ACTION: self.config.output_features[ACTION]},
            norm_map=self.config.normalization_mapping,
            stats=dataset_meta.stats,
        )
        actions = normalize(create_transition(action=table.actions))[TransitionKey.ACTION]
        return replace(table, actions=actions.float())

    def train(self, mode: bool = True) -> ClipRTPlusPolicy:
        """A frozen backbone stays in eval mode (its batch norms keep their statistics)."""
        super().train(mode)
        if self.config.freeze_backbone:
            self.backbone.eval()
        return self

    def reset(self) -> None:
        self._queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)
        coeff = self.config.temporal_ensemble_coeff
        self._ensembler = None if coeff is None else ACTTemporalEnsembler(coeff, self.config.chunk_size)

    def _chunk(self, batch: dict[str, Any], for_loss: bool) -> Tensor:
        image, instruction = self.embed(batch, for_loss=for_loss)
        return self.decoder(F.normalize(image, dim=-1), F.normalize(instruction, dim=-1))

    def forward(self, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """L1 between the predicted and the dataset's chunk, steps past the episode end masked
        (the gripper entry as the state it leaves with ``regress_gripper_state``).

        A batch whose ``action`` holds one action per frame, as ``lerobot-train`` loads it, gets
        its chunks from the dataset's table by ``index``; a batch of chunks is used as it is.
        """
        if batch[ACTION].ndim == 2:
            batch = {**batch, **self._chunks_of(batch)}
        predicted = self._chunk(batch, for_loss=True)
        target = self.regression_target(batch)
        valid = ~batch[ACTION_IS_PAD] if ACTION_IS_PAD in batch else torch.ones(target.shape[:2], dtype=torch.bool)
        valid = valid.to(target.device)[..., None].expand_as(target)
        loss = (predicted - target).abs()[valid].mean()
        return loss, {"l1_first_step": (predicted[:, 0] - target[:, 0]).abs().mean().item()}

    def regression_target(self, batch: dict[str, Any]) -> Tensor:
        """The batch's action chunks, the gripper entry as the state it leaves with ``regress_gripper_state``."""
        target = batch[ACTION]
        if self.config.regress_gripper_state:
            target = target.clone()
            target[..., -1] = gripper_states_after(target[..., -1], batch[OBS_STATE][:, -1])
        return target

    def _chunks_of(self, batch: dict[str, Any]) -> dict[str, Tensor]:
        if self.chunks is None or INDEX not in batch:
            raise KeyError(
                "CLIP-RT+ regresses action chunks: this batch holds one action per frame, and its chunks are "
                "looked up by 'index' in the dataset the policy was made with (dataset_meta)"
            )
        chunks, is_pad = self.chunks.lookup(batch[INDEX])
        device = batch[ACTION].device
        return {ACTION: chunks.to(device), ACTION_IS_PAD: is_pad.to(device)}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Any], **kwargs: Any) -> Tensor:
        """(B, chunk_size, action_dim) in one decoder pass."""
        return self._chunk(batch, for_loss=False)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Any], **kwargs: Any) -> Tensor:
        """The next queued action; a new chunk is predicted when the queue is empty.

        With ``temporal_ensemble_coeff`` every call predicts a chunk and returns the ensemble's
        action for this step.
        """
        if self._ensembler is not None:
            return self._ensembler.update(self.predict_action_chunk(batch))
        if not self._queue:
            chunk = self.predict_action_chunk(batch)[:, : self.config.n_action_steps]
            self._queue.extend(chunk.transpose(0, 1))
        return self._queue.popleft()
