"""CLIP-RT policy on real LeRobot machinery: processors, supervision lookup, caching, checkpoints."""

from __future__ import annotations

import pickle
import random
import shutil
from dataclasses import replace

import numpy as np
import open_clip
import pytest
import torch
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_clip_rt import ClipRTConfig, ClipRTPlusConfig
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.supervision import IMAGE_KEY, VOCABULARY_FILE, ActionChunkTable
from lerobot_clip_rt.vocabulary import HOLD, LOOKUP_TABLE, PRIMITIVE_TEXTS, MotionVocabulary, phrase_to_primitive


def _features(action_dim: int = 8) -> dict:
    return {
        "input_features": {IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 32, 32))},
        "output_features": {"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))},
    }


@pytest.fixture(scope="module")
def trained(tiny_dataset):
    dataset = LeRobotDataset("local/clip_rt_tiny", root=tiny_dataset)
    config = ClipRTConfig(clip_model="clip-rt-tiny", device="cpu")
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    return dataset, policy, preprocessor, postprocessor


def _batch(dataset, indices, preprocessor):
    items = [dataset[i] for i in indices]
    batch = torch.utils.data.default_collate(items)
    return preprocessor(batch)


def test_processor_applies_open_clip_preprocessing(trained):
    dataset, _, preprocessor, _ = trained
    batch = _batch(dataset, [0, 1], preprocessor)
    image = batch[IMAGE_KEY]
    assert image.shape == (2, 3, 64, 64)
    # CLIP mean/std, not ImageNet's: recover the raw pixel mean through CLIP's statistics.
    raw = dataset[0][IMAGE_KEY]
    mean = torch.tensor(open_clip.OPENAI_DATASET_MEAN).view(3, 1, 1)
    std = torch.tensor(open_clip.OPENAI_DATASET_STD).view(3, 1, 1)
    restored = image[0] * std + mean
    assert torch.allclose(restored.mean(dim=(1, 2)), raw.mean(dim=(1, 2)), atol=0.02)
    names = [step.__class__.__name__ for step in preprocessor.steps]
    assert names.index("ClipImageProcessorStep") < names.index("NormalizerProcessorStep")


@pytest.mark.parametrize("config_class", [ClipRTConfig, ClipRTPlusConfig])
def test_processors_build_from_a_config_without_features(config_class):
    """LeRobot's own policy tests build processors before make_policy sets the features."""
    config = config_class(clip_model="clip-rt-tiny", device="cpu")
    preprocessor, _ = make_pre_post_processors(config)
    image = torch.rand(3, 48, 40)
    batch = preprocessor({"observation.images.front": image, "observation.state": torch.zeros(8)})
    assert batch["observation.images.front"].shape == (1, 3, 64, 64)  # the first camera it holds
    mean = torch.tensor(open_clip.OPENAI_DATASET_MEAN).view(3, 1, 1)
    std = torch.tensor(open_clip.OPENAI_DATASET_STD).view(3, 1, 1)
    restored = batch["observation.images.front"][0] * std + mean
    assert torch.allclose(restored.mean(dim=(1, 2)), image.mean(dim=(1, 2)), atol=0.02)
    with pytest.raises(KeyError, match=r"observation\.images\.\*"):
        preprocessor({"observation.state": torch.zeros(8)})


def test_supervision_comes_from_the_dataset_or_fresh_paraphrases(trained):
    dataset, policy, preprocessor, _ = trained
    batch = _batch(dataset, list(range(10)), preprocessor)
    texts, motion_ids = policy.supervision_targets(batch)
    for i, (text, pid) in enumerate(zip(texts, motion_ids.tolist(), strict=True)):
        stored = dataset[i]["supervision"]
        assert pid == int(dataset[i]["motion_id"])
        if stored:
            assert text == stored
        else:
            assert phrase_to_primitive()[text.lower()] == pid
    # Paraphrases are redrawn on every visit.
    draws = {policy.supervision_targets(batch)[0][1] for _ in range(20)}
    assert len(draws) > 1


def test_training_forward_and_cache_invalidation(trained):
    dataset, policy, preprocessor, _ = trained
    batch = _batch(dataset, list(range(8)), preprocessor)
    policy.eval()
    policy.select_action(batch)
    assert policy.backbone._text_cache
    policy.train()
    loss, info = policy.forward(batch)
    assert loss.ndim == 0 and loss.item() > 0 and info["contrastive_batch"] == 8
    for name in ("retrieval_accuracy", "primitive_accuracy"):  # the share of the batch's 8 frames
        assert info[name] * 8 == pytest.approx(round(info[name] * 8)), info
    assert not policy.backbone._text_cache, "a training forward must drop cached text embeddings"
    policy.eval()
    policy.select_action(batch)
    policy.load_state_dict(policy.state_dict())
    assert not policy.backbone._text_cache, "loading weights must drop cached text embeddings"


def test_a_primitive_sample_holds_the_batchs_own_primitives_and_a_draw_of_the_others(trained):
    dataset, policy, preprocessor, _ = trained
    batch = _batch(dataset, list(range(8)), preprocessor)
    _, motion_ids = policy.supervision_targets(batch)
    sampled = replace(policy.config, primitive_sample_size=20)
    policy.config, config = sampled, policy.config
    try:
        draws = [policy._contrasted_primitive_ids(motion_ids) for _ in range(2)]
        policy.train()
        loss, info = policy.forward(batch)
    finally:
        policy.config = config
    for ids in draws:
        assert len(ids) == 20 == len(set(ids.tolist())) and set(motion_ids.tolist()) <= set(ids.tolist())
    assert not torch.equal(*draws), "the other primitives are drawn anew each step"
    assert loss.item() > 0 and info["contrastive_batch"] == 8
    with pytest.raises(ConfigError, match="primitive_sample_size"):
        ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", contrast_primitives=False, primitive_sample_size=20)


def test_select_action_returns_lookup_vectors_and_ranks(trained):
    dataset, policy, preprocessor, postprocessor = trained
    policy.eval()
    batch = _batch(dataset, [0, 5], preprocessor)
    action = postprocessor(policy.select_action(batch))
    assert action.shape == (2, 8)
    for row in action.numpy():
        assert np.isclose(LOOKUP_TABLE, row, atol=1e-6).all(axis=1).any()
    ranked = policy.rank_primitives(batch)
    assert len(ranked) == 2 and len(ranked[0]) == len(PRIMITIVE_TEXTS)
    scores = [s for _, s in ranked[0]]
    assert scores == sorted(scores, reverse=True)
    best = PRIMITIVE_TEXTS.index(ranked[0][0][0])
    np.testing.assert_allclose(action[0].numpy(), LOOKUP_TABLE[best])


def test_bfloat16_inference_runs_a_copy_of_the_image_tower_and_leaves_training_in_float32(trained):
    dataset, policy, preprocessor, _ = trained
    bf16 = make_policy(replace(policy.config, inference_dtype="bfloat16"), ds_meta=dataset.meta)
    bf16.load_state_dict(policy.state_dict())
    batch = _batch(dataset, list(range(8)), preprocessor)
    policy.eval(), bf16.eval()
    scores, bf16_scores = policy.score_primitives(batch), bf16.score_primitives(batch)
    assert bf16_scores.dtype == torch.float32 and not torch.equal(scores, bf16_scores)  # it ran in bfloat16
    torch.testing.assert_close(bf16_scores, scores, atol=0.02, rtol=0)
    tower = bf16.backbone._inference_tower[0]
    assert next(tower.parameters()).dtype == torch.bfloat16
    assert set(bf16.state_dict()) == set(policy.state_dict())  # the copy is not saved with the policy
    assert all(v.dtype == torch.float32 for v in bf16.state_dict().values() if v.is_floating_point())
    # Training runs the float32 tower and drops the copy: the weights are about to change.
    policy.train(), bf16.train()
    losses = []
    for model in (policy, bf16):  # the same crops and paraphrases for both
        torch.manual_seed(0), random.seed(0)
        losses.append(model.forward(batch)[0].item())
    assert losses[1] == pytest.approx(losses[0], abs=1e-6)
    assert not bf16.backbone._inference_tower
    with pytest.raises(ConfigError, match="inference_dtype"):
        ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", inference_dtype="float16")


def test_custom_primitives_at_inference_without_retraining(trained, tmp_path):
    dataset, policy, preprocessor, _ = trained
    policy.eval()
    subset = MotionVocabulary(("move arm to the left by 5cm", "wiggle"), np.array([LOOKUP_TABLE[13], LOOKUP_TABLE[0]]))
    policy.set_vocabulary(subset)
    try:
        actions = policy.select_action(_batch(dataset, [0, 1, 2], preprocessor))
        for row in actions.numpy():
            assert any(np.allclose(row, a) for a in subset.actions)
        assert policy.score_primitives(_batch(dataset, [0], preprocessor)).shape == (1, 2)
    finally:
        policy.set_vocabulary(MotionVocabulary.default())


def test_scores_the_primitives_the_dataset_ids_index_and_refuses_others(tiny_dataset, tmp_path):
    root = shutil.copytree(tiny_dataset, tmp_path / "tiny")
    own_file = root / "meta" / VOCABULARY_FILE
    MotionVocabulary(("push it", "pull it"), np.eye(2, 8, dtype=np.float32)).to_json(own_file)
    meta = LeRobotDataset("local/clip_rt_tiny", root=root).meta
    adopting = ClipRTConfig(clip_model="clip-rt-tiny", device="cpu")
    policy = make_policy(adopting, ds_meta=meta)
    assert policy.vocabulary.texts == ("push it", "pull it")
    assert adopting.primitives_path == str(own_file.resolve())  # saved with the checkpoint's config
    other = tmp_path / "other.json"
    MotionVocabulary(("lift it",), np.eye(1, 8, dtype=np.float32)).to_json(other)
    with pytest.raises(ConfigError, match=f"--policy.primitives_path={own_file}"):
        make_policy(ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", primitives_path=str(other)), ds_meta=meta)


def test_seven_dim_env_gets_folded_actions_with_tracked_gripper():
    policy = ClipRTPolicy(ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", **_features(action_dim=7)))
    close, rotate = (
        PRIMITIVE_TEXTS.index("close the gripper"),
        PRIMITIVE_TEXTS.index("rotate gripper 45 degrees clockwise"),
    )
    out = policy.actions_of(torch.tensor([rotate, close]))
    np.testing.assert_allclose(out[0].numpy(), [0, 0, 0, 0, 0, 0.7854, 1.0], atol=1e-6)
    assert out[1, 6] == 0.0
    assert policy.actions_of(torch.tensor([rotate, rotate]))[1, 6] == 0.0, "the gripper stays closed on 'keep'"
    policy.reset()
    assert policy.actions_of(torch.tensor([rotate]))[0, 6] == 1.0


class _Payload:
    """Any non-tensor object: unpickling it would run arbitrary code paths."""


@pytest.mark.parametrize("prefix", ["", "module."])
def test_loads_authors_open_clip_checkpoints(tmp_path, prefix):
    reference = open_clip.create_model("clip-rt-tiny")
    state = {prefix + k: v for k, v in reference.state_dict().items()}
    path = tmp_path / "epoch_10.pt"
    torch.save({"epoch": 10, "name": "clip-rt", "state_dict": state}, path)
    policy = ClipRTPolicy(
        ClipRTConfig(clip_model="clip-rt-tiny", clip_pretrained=str(path), device="cpu", **_features())
    )
    for name, tensor in reference.state_dict().items():
        torch.testing.assert_close(policy.backbone.clip.state_dict()[name], tensor)


def test_refuses_checkpoints_that_need_arbitrary_unpickling(tmp_path):
    reference = open_clip.create_model("clip-rt-tiny")
    path = tmp_path / "evil.pt"
    torch.save({"state_dict": reference.state_dict(), "extra": _Payload()}, path)
    with pytest.raises(pickle.UnpicklingError):
        ClipRTPolicy(ClipRTConfig(clip_model="clip-rt-tiny", clip_pretrained=str(path), device="cpu", **_features()))


def test_config_errors_are_clear():
    with pytest.raises(ConfigError, match="unknown open_clip model"):
        ClipRTConfig(clip_model="no-such-model", device="cpu")
    with pytest.raises(ValueError, match="image input"):
        ClipRTConfig(
            clip_model="clip-rt-tiny", device="cpu", input_features={}, output_features=_features()["output_features"]
        ).validate_features()
    assert ClipRTConfig(clip_model="clip-rt-tiny", device="cpu").clip_pretrained is None
    assert ClipRTConfig(device="cpu").clip_pretrained == "dfn5b"


def test_action_token_ablation_scores_rare_tokens_instead_of_language(trained):
    dataset, _, preprocessor, _ = trained
    config = ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", action_representation="tokens")
    policy = make_policy(config, ds_meta=dataset.meta)
    assert len(set(policy.scored_texts)) == len(PRIMITIVE_TEXTS)
    assert not set(policy.scored_texts) & set(PRIMITIVE_TEXTS)
    batch = _batch(dataset, list(range(6)), preprocessor)
    texts, motion_ids = policy.supervision_targets(batch)
    assert texts == [policy.scored_texts[i] for i in motion_ids.tolist()], "language supervision is ignored"
    for text in texts:
        assert len(policy.backbone.tokenizer.encode(text)) == 1
    policy.eval()
    assert policy.select_action(batch).shape == (6, 8)
    with pytest.raises(ConfigError, match="action_representation"):
        ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", action_representation="emoji")


def test_text_embeddings_skip_padding_exactly():
    policy = ClipRTPolicy(ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", **_features()))
    backbone = policy.backbone
    texts = ["move left", PRIMITIVE_TEXTS[5], backbone.prompt("pick up the red cup"), "left " * 40]
    assert backbone._trims_padding
    with torch.no_grad():
        reference = backbone.clip.encode_text(backbone.tokenizer(texts))  # all 32 positions
        torch.testing.assert_close(backbone.encode_text(texts), reference, rtol=1e-5, atol=1e-5)
        repeated = backbone.encode_text(texts[:1] * 3)
        torch.testing.assert_close(repeated, reference[:1].expand(3, -1), rtol=1e-5, atol=1e-5)


def test_hold_frames_are_left_out_of_the_loss(trained):
    """lerobot-record stores a HOLD frame at every tick nobody spoke; they carry no supervision."""
    dataset, policy, preprocessor, _ = trained
    batch = _batch(dataset, list(range(6)), preprocessor)
    batch["action"][:4] = torch.from_numpy(HOLD)
    loss, metrics = policy.forward(batch)
    assert metrics["contrastive_batch"] == 2 and loss.item() > 0
    batch["action"][:] = torch.from_numpy(HOLD)
    loss, metrics = policy.forward(batch)
    assert metrics["contrastive_batch"] == 0 and loss.item() == 0 and loss.requires_grad


def test_a_free_form_amount_without_text_is_described_in_words():
    """A typed "move left 7 cm" recorded by lerobot-record is no primitive and has no text column."""
    policy = ClipRTPolicy(ClipRTConfig(clip_model="clip-rt-tiny", device="cpu", **_features()))
    actions = np.array([[0, 0.07, 0, 0, 0, 0, 0, -1], LOOKUP_TABLE[3]], dtype=np.float32)
    texts, motion_ids = policy.supervision_targets({"action": torch.from_numpy(actions)})
    assert texts[0] == "move arm to the left by 7.0cm" and motion_ids.tolist()[0] == -1
    assert phrase_to_primitive()[texts[1].lower()] == 3
    two_axes = np.array([[0.03, 0.07, 0, 0, 0, 0, 0, -1]], dtype=np.float32)
    with pytest.raises(ValueError, match="matches no primitive"):
        policy.supervision_targets({"action": torch.from_numpy(two_axes)})


@pytest.mark.parametrize("mode", [NormalizationMode.IDENTITY, NormalizationMode.MEAN_STD])
def test_clip_rt_plus_looks_up_the_chunks_lerobots_delta_timestamps_would_load(tiny_dataset, mode):
    config = ClipRTPlusConfig(clip_model="clip-rt-tiny", device="cpu")
    config.normalization_mapping = {**config.normalization_mapping, "ACTION": mode}
    plain = LeRobotDataset("local/clip_rt_tiny", root=tiny_dataset)  # as lerobot-train loads it for the policy
    assert config.action_delta_indices is None
    policy = make_policy(config, ds_meta=plain.meta)
    preprocessor, _ = make_pre_post_processors(config, dataset_stats=plain.meta.stats)
    chunked = LeRobotDataset(
        "local/clip_rt_tiny", root=tiny_dataset, delta_timestamps={"action": [i / plain.fps for i in range(8)]}
    )
    frames = [0, 3, 9, 10, 16, 19]  # two episodes of 10: chunks that run past either end are padded
    expected = preprocessor(torch.utils.data.default_collate([chunked[i] for i in frames]))
    batch = preprocessor(torch.utils.data.default_collate([plain[i] for i in frames]))
    looked_up = policy._chunks_of(batch)
    torch.testing.assert_close(looked_up["action"], expected["action"])
    torch.testing.assert_close(looked_up["action_is_pad"], expected["action_is_pad"])
    assert looked_up["action_is_pad"][[2, 5]].sum() == 2 * 7 and not looked_up["action_is_pad"][[0, 3]].any()
    assert policy(batch)[0].isfinite()
    with pytest.raises(KeyError, match="index"):
        policy({k: v for k, v in batch.items() if k != "index"})


def test_action_chunks_of_a_partly_downloaded_dataset_keep_to_the_frames_it_holds():
    """A hub download of some episodes holds some of the frame indices (here episodes 0 and 2 of 3)."""
    index = np.r_[0:4, 7:10]
    episodes = np.r_[[0] * 4, [2] * 3]
    table = ActionChunkTable.from_columns(index, index[:, None].astype(np.float32), episodes, chunk_size=3)
    chunks, is_pad = table.lookup(torch.tensor([2, 7, 9]))
    assert chunks[..., 0].tolist() == [[2, 3, 3], [7, 8, 9], [9, 9, 9]]
    assert is_pad.tolist() == [[False, False, True], [False, False, False], [False, True, True]]
    with pytest.raises(IndexError, match="frame index 5"):
        table.lookup(torch.tensor([1, 5]))
    with pytest.raises(IndexError, match="frame index 12"):
        table.lookup(torch.tensor([12]))
