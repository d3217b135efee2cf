"""The CIL loss on a hand-computed case, and gradients into both CLIP towers."""

from __future__ import annotations

import math

import torch

from lerobot_clip_rt.backbone import DEFAULT_INSTRUCTION_PROMPT, ClipBackbone
from lerobot_clip_rt.loss import contrastive_imitation_loss, motion_keys_from, pairwise_labels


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


def test_logit_scale_is_clamped_to_ln_100():
    context = supervision = torch.eye(2)
    keys = torch.tensor([0, 1])
    at_cap = contrastive_imitation_loss(context, supervision, keys, torch.tensor(math.log(100.0)))
    beyond = contrastive_imitation_loss(context, supervision, keys, torch.tensor(10.0))
    assert math.isclose(at_cap.item(), beyond.item(), rel_tol=1e-6)


def test_gradients_reach_both_towers():
    backbone = ClipBackbone("clip-rt-tiny", None, DEFAULT_INSTRUCTION_PROMPT)
    images = torch.randn(4, 3, 96, 96)
    context = backbone.context(backbone.encode_image(images), backbone.encode_instructions(["pick the cup"] * 4))
    supervision = torch.nn.functional.normalize(
        backbone.encode_text(["move left", "raise the arm", "move left", "lower arm"]), dim=-1
    )
    loss = contrastive_imitation_loss(context, supervision, torch.tensor([0, 1, 0, 2]), backbone.logit_scale)
    loss.backward()
    for name in ("visual.conv1.weight", "token_embedding.weight", "text_projection", "logit_scale"):
        grad = dict(backbone.clip.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name
