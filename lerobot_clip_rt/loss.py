"""Contrastive imitation learning (CIL), equation (3) of the paper."""

from __future__ import annotations

import math

import torch
import torch.distributed as dist
import torch.distributed.nn.functional as dist_nn
import torch.nn.functional as F
from torch import Tensor

MAX_LOGIT_SCALE = math.log(100.0)
"""The learnable log-scale is clamped to [0, ln 100], as in CLIP and the authors' code."""


def pairwise_labels(motion_keys: Tensor) -> Tensor:
    """y_ij = 1 when samples i and j share the same low-level action (the diagonal included)."""
    return (motion_keys[:, None] == motion_keys[None, :]).float()


def pairwise_logits(
    context: Tensor, supervision: Tensor, logit_scale: Tensor, logit_bias: Tensor | None = None
) -> Tensor:
    """``exp(clamped logit_scale) * cos + bias`` for every (context, supervision) pair."""
    logits = logit_scale.clamp(0, MAX_LOGIT_SCALE).exp() * context @ supervision.T
    return logits if logit_bias is None else logits + logit_bias


def contrastive_imitation_loss(
    context: Tensor,
    supervision: Tensor,
    motion_keys: Tensor,
    logit_scale: Tensor,
    logit_bias: Tensor | None = None,
) -> Tensor:
    """Sigmoid binary cross-entropy over all M x M (context, supervision) pairs, mean-reduced.

    ``context`` and ``supervision`` are L2-normalised (M, D) embeddings; ``motion_keys`` (M,)
    identifies each sample's low-level action, so interchangeable phrasings ("move upwards",
    "raise the arm") of one action count as positives of each other. The cosine similarity is
    scaled by ``exp(logit_scale)`` (plus an optional bias) before the sigmoid; the paper's
    equation leaves the scale out, the authors' code has it.
    """
    logits = pairwise_logits(context, supervision, logit_scale, logit_bias)
    return F.binary_cross_entropy_with_logits(logits, pairwise_labels(motion_keys))


def motion_keys_from(motion_ids: Tensor, actions: Tensor) -> Tensor:
    """One key per low-level action: the primitive id where known, else one per distinct action.

    Actions that match no primitive (free-form teleop commands) are grouped by exact equality,
    which is the paper's rule ``a_i = a_j``; their keys never collide with primitive ids.
    """
    keys = motion_ids.clone()
    unknown = motion_ids < 0
    if unknown.any():
        _, inverse = torch.unique(actions[unknown], dim=0, return_inverse=True)
        keys[unknown] = int(motion_ids.max().clamp(min=0)) + 1 + inverse
    return keys


def gather_batches(*tensors: Tensor) -> tuple[Tensor, ...]:
    """Concatenate each tensor over data-parallel processes (rank order), as the authors do.

    With ``accelerate launch`` on N GPUs every process then scores the global batch, so the
    loss sees N x B in-batch negatives; float tensors keep their gradient through the gather.
    Without torch.distributed (or with one process) the tensors come back unchanged.
    """
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return tensors
    gathered = []
    for tensor in tensors:
        if tensor.requires_grad:
            gathered.append(torch.cat(dist_nn.all_gather(tensor), dim=0))
        else:
            parts = [torch.empty_like(tensor) for _ in range(dist.get_world_size())]
            dist.all_gather(parts, tensor.contiguous())
            gathered.append(torch.cat(parts, dim=0))
    return tuple(gathered)
