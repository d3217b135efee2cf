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


def pairwise_labels(motion_keys: Tensor, column_keys: Tensor | None = None) -> Tensor:
    """y_ij = 1 when row i and column j share the same low-level action (the diagonal included).

    Columns are the rows' own supervisions unless ``column_keys`` names other columns.
    """
    columns = motion_keys if column_keys is None else column_keys
    return (motion_keys[:, None] == columns[None, :]).float()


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
    primitives: Tensor | None = None,
    primitive_keys: Tensor | None = None,
    num_primitives: int | None = None,
) -> Tensor:
    """Sigmoid binary cross-entropy over all (context, supervision) pairs, mean-reduced.

    ``context`` and ``supervision`` are L2-normalised (M, D) embeddings; ``motion_keys`` (M,)
    identifies each sample's low-level action, so interchangeable phrasings ("move upwards",
    "raise the arm") of one action count as positives of each other. The cosine similarity is
    scaled by ``exp(logit_scale)`` (plus an optional bias) before the sigmoid; the paper's
    equation leaves the scale out, the authors' code has it.

    ``primitives`` (P, D), the embeddings of the texts scored at inference with keys 0..P-1,
    adds P columns to the M x M matrix of equation (3): every context is then also pushed
    towards its own primitive and away from every other one, not only from the few the batch
    happens to hold. Free-form keys must not fall in 0..P-1 (see ``motion_keys_from``).

    ``primitive_keys`` makes ``primitives`` a sample of a vocabulary of ``num_primitives``: the
    sample holds every row's own primitive, and its other columns stand in for all the
    primitives left out (weighted by how many each represents, the mean taken over the full
    matrix), so the loss is an unbiased estimate of contrasting the whole vocabulary.
    """
    columns, column_keys, weights = supervision, motion_keys, None
    full_width = len(supervision)
    if primitives is not None:
        if primitive_keys is None:
            primitive_keys = torch.arange(len(primitives), device=motion_keys.device)
        columns = torch.cat([supervision, primitives])
        column_keys = torch.cat([motion_keys, primitive_keys])
        full_width += num_primitives or len(primitives)
        drawn = ~torch.isin(primitive_keys, motion_keys)  # columns no row of the batch did
        if full_width > len(columns):
            if not drawn.any():
                raise ValueError(
                    "a sample of the primitives must hold one that no row did, to stand for those left out"
                )
            represented = (full_width - len(supervision) - int((~drawn).sum())) / int(drawn.sum())
            weights = torch.cat([torch.ones(len(supervision), device=drawn.device), 1 + drawn * (represented - 1)])
    logits = pairwise_logits(context, columns, logit_scale, logit_bias)
    losses = F.binary_cross_entropy_with_logits(logits, pairwise_labels(motion_keys, column_keys), reduction="none")
    if weights is not None:
        losses = losses * weights
    return losses.sum() / (len(context) * full_width)


def motion_keys_from(motion_ids: Tensor, actions: Tensor, num_primitives: int = 0) -> Tensor:
    """One key per low-level action: the primitive id where known, else one per distinct action.

    Actions that match no primitive (free-form teleop commands) are grouped by exact equality,
    which is the paper's rule ``a_i = a_j``; their keys never collide with primitive ids (those
    in the batch, and 0..num_primitives-1).
    """
    keys = motion_ids.clone()
    unknown = motion_ids < 0
    if unknown.any():
        _, inverse = torch.unique(actions[unknown], dim=0, return_inverse=True)
        keys[unknown] = max(int(motion_ids.max()) + 1, num_primitives) + inverse
    return keys


def gather_batches(*tensors: Tensor) -> tuple[Tensor, ...]:
    """Concatenate each tensor over data-parallel processes (rank order), as the authors do.

    With ``accelerate launch`` on N GPUs every process then scores the global batch, so the
    loss sees N x B in-batch negatives; float tensors keep their gradient through the gather.
    Processes may hold different numbers of rows (hold frames are dropped per process): rows are
    padded to the largest count for the collective and trimmed after it.
    Without torch.distributed (or with one process) the tensors come back unchanged.
    """
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return tensors
    rows = torch.tensor([len(tensors[0])], device=tensors[0].device)
    counts = [torch.empty_like(rows) for _ in range(dist.get_world_size())]
    dist.all_gather(counts, rows)
    counts = [int(c) for c in counts]
    longest = max(counts)
    gathered = []
    for tensor in tensors:
        padded = F.pad(tensor, (0, 0) * (tensor.dim() - 1) + (0, longest - len(tensor)))
        if tensor.requires_grad:
            parts = dist_nn.all_gather(padded)
        else:
            parts = [torch.empty_like(padded) for _ in counts]
            dist.all_gather(parts, padded.contiguous())
        gathered.append(torch.cat([part[:count] for part, count in zip(parts, counts, strict=True)], dim=0))
    return tuple(gathered)
