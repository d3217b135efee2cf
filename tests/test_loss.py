"""The CIL loss on a hand-computed case, and gradients into both CLIP towers."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from lerobot_clip_rt.backbone import DEFAULT_INSTRUCTION_PROMPT, ClipBackbone
from lerobot_clip_rt.loss import contrastive_imitation_loss, gather_batches, motion_keys_from, pairwise_labels


def _softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_hand_computed_loss_with_duplicate_actions():
    context = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    supervision = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    keys = torch.tensor([0, 1, 0])  # samples 0 and 2 share one low-level action
    # cos = [[1,0,0],[0,1,1],[1,0,0]], scale 2; y = [[1,0,1],[0,1,0],[1,0,1]].
    # -log sigmoid(x) = softplus(-x); -log(1 - sigmoid(x)) = softplus(x).
    expected = (3 * _softplus(-2) + 5 * _softplus(0) + _softplus(2)) / 9
    loss = contrastive_imitation_loss(context, supervision, keys, torch.tensor(math.log(2.0)))
    assert math.isclose(loss.item(), expected, rel_tol=1e-6)
    assert math.isclose(expected, 0.663716, rel_tol=1e-5)

    # With a bias b every logit shifts by b.
    b = -1.0
    expected_bias = (3 * _softplus(-(2 + b)) + 2 * _softplus(-b) + 3 * _softplus(b) + _softplus(2 + b)) / 9
    loss_bias = contrastive_imitation_loss(context, supervision, keys, torch.tensor(math.log(2.0)), torch.tensor(b))
    assert math.isclose(loss_bias.item(), expected_bias, rel_tol=1e-6)


def test_pairwise_labels_and_keys_for_free_form_actions():
    assert pairwise_labels(torch.tensor([4, 4, 7])).tolist() == [[1, 1, 0], [1, 1, 0], [0, 0, 1]]
    actions = torch.tensor([[0.03, 0.0], [0.1, 0.0], [0.03, 0.0], [0.02, 0.0]])
    keys = motion_keys_from(torch.tensor([-1, 6, -1, -1]), actions)
    assert keys[0] == keys[2] and len({int(k) for k in keys}) == 3 and 6 not in (keys[0], keys[3])


def test_primitive_columns_score_every_frame_against_the_whole_vocabulary():
    context = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    supervision = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    primitives = torch.tensor([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]], requires_grad=True)  # ids 0, 1, 2
    keys = torch.tensor([1, 0])  # frame 0 did primitive 1, frame 1 primitive 0
    # Columns: the 2 supervisions (keys 1, 0), then the 3 primitives (keys 0, 1, 2); scale 1.
    # Row 0 cos [1, 0, 0, 1, -1], labels [1, 0, 0, 1, 0]; row 1 cos [0, 1, 1, 0, 0], labels [0, 1, 1, 0, 0].
    expected = (2 * _softplus(-1) + 2 * _softplus(0) + _softplus(-1)) / 10  # row 0
    expected += (2 * _softplus(-1) + 3 * _softplus(0)) / 10  # row 1
    loss = contrastive_imitation_loss(context, supervision, keys, torch.tensor(0.0), primitives=primitives)
    assert math.isclose(loss.item(), expected, rel_tol=1e-6)
    loss.backward()
    assert primitives.grad.abs().sum() > 0  # the primitive texts are trained too


def test_a_sample_of_the_primitives_estimates_the_whole_vocabularys_loss_without_bias():
    torch.manual_seed(0)
    context, supervision = F.normalize(torch.randn(4, 8), dim=-1), F.normalize(torch.randn(4, 8), dim=-1)
    primitives = F.normalize(torch.randn(20, 8), dim=-1)
    keys = torch.tensor([1, 1, 5, 7])
    scale = torch.tensor(math.log(10.0))
    full = contrastive_imitation_loss(context, supervision, keys, scale, primitives=primitives).item()
    every = torch.arange(20)
    assert contrastive_imitation_loss(context, supervision, keys, scale, None, primitives, every, 20).item() == (
        pytest.approx(full, rel=1e-6)
    )
    others = torch.tensor([i for i in range(20) if i not in (1, 5, 7)])
    estimates = []
    for _ in range(3000):  # the batch's own 3 primitives and 5 of the other 17
        sample = torch.cat([torch.tensor([1, 5, 7]), others[torch.randperm(17)[:5]]])
        estimate = contrastive_imitation_loss(context, supervision, keys, scale, None, primitives[sample], sample, 20)
        estimates.append(estimate)
    assert torch.stack(estimates).mean().item() == pytest.approx(full, rel=0.01)
    unweighted = contrastive_imitation_loss(context, supervision, keys, scale, None, primitives[sample], sample)
    assert unweighted.item() != pytest.approx(full, rel=0.05), "the test must tell a weighted sample from a plain one"
    with pytest.raises(ValueError, match="no row did"):  # nothing would stand for the 17 left out
        contrastive_imitation_loss(
            context, supervision, keys, scale, None, primitives[[1, 5, 7]], torch.tensor([1, 5, 7]), 20
        )


def test_free_form_keys_never_name_a_primitive_column():
    keys = motion_keys_from(torch.tensor([-1, 3]), torch.tensor([[0.03, 0.0], [0.1, 0.0]]), num_primitives=58)
    assert keys[1] == 3 and keys[0] >= 58


def test_logit_scale_is_clamped_to_ln_100():
    context = supervision = torch.eye(2)
    keys = torch.tensor([0, 1])
    at_cap = contrastive_imitation_loss(context, supervision, keys, torch.tensor(math.log(100.0)))
    beyond = contrastive_imitation_loss(context, supervision, keys, torch.tensor(10.0))
    assert math.isclose(at_cap.item(), beyond.item(), rel_tol=1e-6)


def test_gradients_reach_both_towers():
    backbone = ClipBackbone("clip-rt-tiny", None, DEFAULT_INSTRUCTION_PROMPT)
    images = torch.randn(4, 3, 64, 64)
    context = backbone.context(backbone.encode_image(images), backbone.encode_instructions(["pick the cup"] * 4))
    supervision = torch.nn.functional.normalize(
        backbone.encode_text(["move left", "raise the arm", "move left", "lower arm"]), dim=-1
    )
    loss = contrastive_imitation_loss(context, supervision, torch.tensor([0, 1, 0, 2]), backbone.logit_scale)
    loss.backward()
    for name in ("visual.conv1.weight", "token_embedding.weight", "text_projection", "logit_scale"):
        grad = dict(backbone.clip.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name


def _gathered_loss_worker(rank: int, world: int, port: int, first_rows: int, results) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
    try:
        context, supervision, keys, scale = _global_batch()
        local = slice(0, first_rows) if rank == 0 else slice(first_rows, 6)
        mine_c = context[local].clone().requires_grad_(True)
        mine_s = supervision[local].clone().requires_grad_(True)
        all_c, all_s, all_keys = gather_batches(mine_c, mine_s, keys[local])
        loss = contrastive_imitation_loss(all_c, all_s, all_keys, scale)
        loss.backward()
        results[rank] = (loss.item(), mine_c.grad.clone(), all_keys.clone())
    finally:
        dist.destroy_process_group()


def _global_batch():
    generator = torch.Generator().manual_seed(0)
    context = F.normalize(torch.randn(6, 8, generator=generator), dim=-1)
    supervision = F.normalize(torch.randn(6, 8, generator=generator), dim=-1)
    return context, supervision, torch.tensor([0, 1, 0, 2, 1, 3]), torch.tensor(2.0)


@pytest.mark.parametrize("first_rows", [3, 4], ids=["equal shares", "unequal shares"])
def test_gathered_loss_over_two_processes_equals_the_loss_on_the_global_batch(first_rows):
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    results = mp.Manager().dict()
    mp.spawn(_gathered_loss_worker, args=(2, port, first_rows, results), nprocs=2, join=True)
    context, supervision, keys, scale = _global_batch()
    context.requires_grad_(True)
    expected = contrastive_imitation_loss(context, supervision, keys, scale)
    expected.backward()
    for rank in (0, 1):
        loss, grad, gathered_keys = results[rank]
        assert loss == pytest.approx(expected.item(), rel=1e-6)
        assert torch.equal(gathered_keys, keys)
        # each process holds the global loss; DDP averages, so the local gradient is world x the share
        local = slice(0, first_rows) if rank == 0 else slice(first_rows, 6)
        torch.testing.assert_close(grad, 2 * context.grad[local], rtol=1e-5, atol=1e-6)
