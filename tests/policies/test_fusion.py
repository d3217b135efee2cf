"""``fusion="film"``: the instruction conditions the vision tower, so the context can bind an
instruction to one of several objects, which the paper's sum cannot; it starts as the paper's model
and travels with its checkpoints."""

from __future__ import annotations

import numpy as np
import open_clip
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_clip_rt import ClipRTConfig, ClipRTPlusConfig
from lerobot_clip_rt.backbone import InstructionFilm
from lerobot_clip_rt.errors import ConfigError
from lerobot_clip_rt.policies.clip_rt.modeling_clip_rt import ClipRTPolicy
from lerobot_clip_rt.policies.clip_rt_plus.modeling_clip_rt_plus import ClipRTPlusPolicy
from lerobot_clip_rt.supervision import IMAGE_KEY, SupervisionTable
from lerobot_clip_rt.vocabulary import LOOKUP_TABLE, PRIMITIVE_TEXTS

LEFT = PRIMITIVE_TEXTS.index("move arm to the left by 5cm")
RIGHT = PRIMITIVE_TEXTS.index("move arm to the right by 5cm")
RED, BLUE = torch.tensor([1.0, -1.0, -1.0]), torch.tensor([-1.0, -1.0, 1.0])
INSTRUCTIONS = {"red": "point at the red cup", "blue": "point at the blue cup"}


def _config(config_class=ClipRTConfig, **kwargs) -> ClipRTConfig:
    return config_class(
        clip_model="clip-rt-tiny", device="cpu",
        input_features={IMAGE_KEY: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(8,))}, **kwargs,
    )  # fmt: skip


def _scene(red_on_left: bool, noise: torch.Generator | None = None) -> torch.Tensor:
    """A red and a blue object side by side on a grey table (CLIP-normalised-like values)."""
    image = torch.zeros(3, 64, 64)
    left, right = (RED, BLUE) if red_on_left else (BLUE, RED)
    image[:, 24:40, 8:24] = left[:, None, None]
    image[:, 24:40, 40:56] = right[:, None, None]
    if noise is not None:
        image += 0.2 * torch.randn(image.shape, generator=noise)
    return image


def _cases() -> list[tuple[bool, str, int]]:
    """The four scenes x instructions and the primitive each asks for: towards the named colour."""
    return [
        (red_on_left, colour, LEFT if red_on_left == (colour == "red") else RIGHT)
        for red_on_left in (True, False)
        for colour in ("red", "blue")
    ]


def _train_on_the_binding_task(fusion: str, steps: int = 150) -> ClipRTPolicy:
    torch.manual_seed(0)
    policy = ClipRTPolicy(_config(fusion=fusion, optimizer_lr=1e-3, scheduler_warmup_steps=10,
                                  scheduler_decay_steps=steps, scheduler_decay_lr=1e-4))  # fmt: skip
    cases = _cases()
    targets = np.asarray([target for *_, target in cases])
    policy.supervision = SupervisionTable(np.asarray([PRIMITIVE_TEXTS[t] for t in targets], dtype=object), targets)
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = policy.config.get_scheduler_preset().build(optimizer, steps)
    noise = torch.Generator().manual_seed(0)
    policy.train()
    for _ in range(steps):
        rows = torch.randint(0, len(cases), (16,), generator=noise)
        batch = {
            IMAGE_KEY: torch.stack([_scene(cases[i][0], noise) for i in rows]),
            "task": [INSTRUCTIONS[cases[i][1]] for i in rows],
            "action": torch.as_tensor(LOOKUP_TABLE[[cases[i][2] for i in rows]]),
            "index": rows,
        }
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        scheduler.step()
    return policy.eval()


def _solved(policy: ClipRTPolicy) -> int:
    cases = _cases()
    batch = {IMAGE_KEY: torch.stack([_scene(red_on_left) for red_on_left, *_ in cases]),
             "task": [INSTRUCTIONS[colour] for _, colour, _ in cases]}  # fmt: skip
    chosen = policy.score_primitives(batch).argmax(dim=1)
    return int((chosen == torch.tensor([target for *_, target in cases])).sum())


@pytest.mark.slow
def test_film_binds_the_instruction_to_one_of_two_objects_where_the_sum_cannot():
    """Which way to move depends on the scene and the instruction together (an XOR of the two).
    The sum's choice is argmax_z f(image).z + g(instruction).z, which solves at most 3 of the 4."""
    assert _solved(_train_on_the_binding_task("film")) == 4
    assert _solved(_train_on_the_binding_task("sum")) <= 3


def test_film_starts_as_the_papers_model_and_then_conditions_the_image_on_the_instruction():
    torch.manual_seed(0)
    paper, film = ClipRTPolicy(_config()).eval(), ClipRTPolicy(_config(fusion="film")).eval()
    film.backbone.clip.load_state_dict(paper.backbone.clip.state_dict())
    scene = _scene(red_on_left=True)[None].repeat(2, 1, 1, 1)
    batch = {IMAGE_KEY: scene, "task": [INSTRUCTIONS["red"], INSTRUCTIONS["blue"]]}
    assert torch.allclose(film.score_primitives(batch), paper.score_primitives(batch))

    with torch.no_grad():
        film.backbone.film.generator.weight.normal_(std=0.5)
    film.backbone.invalidate_cache()
    instructions = film.backbone.cached_instructions(batch["task"])
    red, blue = film.backbone.infer_image(scene, instructions)
    assert (red - blue).abs().max() > 1e-3  # the same image, told two different objects
    same = paper.backbone.infer_image(scene, instructions)
    assert (same[0] - same[1]).abs().max() < 1e-6  # the paper's image embedding ignores the instruction


def test_film_stages_of_a_vision_transformer_and_towers_it_refuses():
    visual = open_clip.create_model("ViT-B-32").visual
    film = InstructionFilm(visual, embed_dim=512)
    assert film.stages == [f"transformer.resblocks.{i}" for i in (2, 5, 8, 11)]
    scale, shift = film(torch.randn(2, 512))[0]
    assert scale.shape == shift.shape == (2, 768) and torch.equal(scale, torch.ones(2, 768))
    with pytest.raises(ConfigError, match="ModifiedResNet and VisionTransformer"):
        InstructionFilm(torch.nn.Linear(2, 2), embed_dim=512)
    with pytest.raises(ConfigError, match="fusion must be one of sum, film"):
        _config(fusion="concat")


def test_a_film_backbone_travels_with_its_checkpoint_and_refuses_a_config_that_would_drop_it(tmp_path):
    torch.manual_seed(0)
    trained = ClipRTPolicy(_config(fusion="film"))
    with torch.no_grad():
        trained.backbone.film.generator.bias.normal_()
    trained.save_pretrained(tmp_path)

    plus = ClipRTPlusPolicy(_config(ClipRTPlusConfig, fusion="film", clip_pretrained=str(tmp_path)))
    assert torch.equal(plus.backbone.film.generator.bias, trained.backbone.film.generator.bias)
    with pytest.raises(ConfigError, match=r"trained with fusion=film: pass --policy\.fusion=film"):
        ClipRTPlusPolicy(_config(ClipRTPlusConfig, clip_pretrained=str(tmp_path)))
