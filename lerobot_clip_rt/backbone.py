"""The open_clip backbone shared by CLIP-RT and CLIP-RT+: loading, text cache and context.

Models come from open_clip's own factory and configs: a model name plus a pretrained tag
(``ViT-H-14-378-quickgelu`` / ``dfn5b`` in the paper), or a model name plus a local checkpoint
file, such as the authors' open_clip-format ``.pt`` files (read with ``weights_only=True``,
so no arbitrary object is unpickled; a DDP ``module.`` prefix is stripped by open_clip), or a
CLIP-RT / CLIP-RT+ ``pretrained_model`` folder saved by LeRobot, whose backbone is taken (how
CLIP-RT+ starts from a trained CLIP-RT, as in the paper).
This package registers one extra architecture with open_clip, ``clip-rt-tiny``, which has no
pretrained weights and trains on a CPU in minutes.
"""

from __future__ import annotations

import copy
import difflib
import logging
from collections.abc import Callable
from pathlib import Path

import open_clip
import torch
import torch.nn.functional as F
from huggingface_hub.constants import SAFETENSORS_SINGLE_FILE
from open_clip.modified_resnet import ModifiedResNet
from open_clip.transform import PreprocessCfg, merge_preprocess_dict
from open_clip.transformer import VisionTransformer
from safetensors.torch import load_file
from torch import Tensor, nn

from lerobot_clip_rt.errors import ConfigError

DEFAULT_INSTRUCTION_PROMPT = "what motion should the robot arm perform to complete the instruction '{instruction}'?"

open_clip.add_model_config(Path(__file__).parent / "model_configs")

BACKBONE_PREFIX = "backbone.clip."
"""Prefix of the open_clip model's weights in a CLIP-RT / CLIP-RT+ policy's model.safetensors."""
FILM_PREFIX = "backbone.film."
"""Prefix of the instruction FiLM's weights (``fusion="film"``) in the same file."""

FUSIONS = ("sum", "film")
"""How the context combines image and instruction: the paper's sum, or the sum over an image
embedding that the instruction also conditions (FiLM on the vision tower's stages)."""


def _is_policy_folder(pretrained: str) -> bool:
    return (Path(pretrained) / SAFETENSORS_SINGLE_FILE).is_file()


def _is_local(pretrained: str) -> bool:
    return Path(pretrained).is_file() or _is_policy_folder(pretrained)


def resolve_pretrained(model_name: str, pretrained: str | None) -> str | None:
    """Normalise the ``pretrained`` setting: None for random init.

    A model open_clip knows no weights for (such as ``clip-rt-tiny``) starts from random init
    whatever tag is given, with a warning, unless ``pretrained`` is an existing checkpoint file
    or policy folder.
    Tags and paths are otherwise checked by open_clip when the weights are loaded, so a saved
    config stays loadable on a machine that lacks the original checkpoint.
    """
    if open_clip.get_model_config(model_name) is None:
        close = difflib.get_close_matches(model_name, open_clip.list_models(), n=3)
        hint = f"did you mean {' or '.join(close)}?" if close else "open_clip.list_models() lists the known ones"
        raise ConfigError(f"unknown open_clip model '{model_name}' (--policy.clip_model); {hint}")
    if not pretrained or pretrained.lower() == "none":
        return None
    if not open_clip.list_pretrained_tags_by_model(model_name) and not _is_local(pretrained):
        logging.warning(
            "open_clip model '%s' has no pretrained weights; ignoring '%s' (random init)", model_name, pretrained
        )
        return None
    return pretrained


def image_preprocess_config(model_name: str, pretrained: str | None) -> PreprocessCfg:
    """open_clip's image preprocessing for this model and weights (size, mean, std, resize)."""
    size = open_clip.get_model_config(model_name)["vision_cfg"]["image_size"]
    cfg = {"size": size}
    if pretrained and not _is_local(pretrained):
        cfg.update(open_clip.get_pretrained_cfg(model_name, pretrained))
    return PreprocessCfg(**merge_preprocess_dict(PreprocessCfg(), cfg))


class ClipBackbone(nn.Module):
    """An open_clip model that encodes images, instructions and motion texts.

    Text embeddings used at inference (primitives, instructions) are cached; the cache is
    dropped whenever the weights may have changed: a training forward, ``load_state_dict``,
    and moves between devices or dtypes. So is the image tower's copy in ``inference_dtype``
    (bfloat16 inference), which ``infer_image`` runs.
    """

    def __init__(
        self,
        model_name: str,
        pretrained: str | None,
        instruction_prompt: str,
        load_weights: bool = True,
        logit_bias_init: float | None = None,
        inference_dtype: torch.dtype = torch.float32,
        fusion: str = "sum",
    ):
        super().__init__()
        # Only an explicit bias overrides the model config's (clip-rt-tiny's JSON sets one).
        bias = {} if logit_bias_init is None else {"init_logit_bias": logit_bias_init}
        from_policy = load_weights and pretrained is not None and _is_policy_folder(pretrained)
        weights_follow = not load_weights or from_policy
        # open_clip says "Model initialized randomly" when given no weights, wrong where they follow.
        factory_log = logging.getLogger("open_clip.factory")
        level = factory_log.level
        factory_log.setLevel(logging.ERROR if weights_follow else level)
        try:
            self.clip = open_clip.create_model(model_name, pretrained=None if weights_follow else pretrained, **bias)
        finally:
            factory_log.setLevel(level)
        self.film = InstructionFilm(self.clip.visual, self.embed_dim) if fusion == "film" else None
        if from_policy:
            self._load_policy_backbone(Path(pretrained))
        if logit_bias_init is not None:  # open_clip zero-fills a bias a CLIP checkpoint lacks
            with torch.no_grad():
                self.clip.logit_bias.fill_(logit_bias_init)
        self.tokenizer = open_clip.get_tokenizer(model_name)
        self.instruction_prompt = instruction_prompt
        self._text_cache: dict[tuple[bool, tuple[str, ...]], Tensor] = {}
        self._token_cache: dict[str, Tensor] = {}
        self.inference_dtype = inference_dtype
        self._inference_tower: list[nn.Module] = []
        """A copy of the image tower in ``inference_dtype`` (held in a list: not a submodule, so not
        in checkpoints), made at the first inference step and dropped with the text cache."""
        # open_clip's CLIP text tower with a causal mask, argmax (end-of-text) pooling and
        # SimpleTokenizer's zero padding: the case where trailing padding can be skipped exactly.
        self._trims_padding = (
            isinstance(self.clip, open_clip.CLIP)
            and isinstance(self.tokenizer, open_clip.tokenizer.SimpleTokenizer)
            and self.clip.text_pool_type == "argmax"
            and self.clip.attn_mask is not None
        )
        self.register_load_state_dict_post_hook(lambda module, _keys: module.invalidate_cache())

    def _load_policy_backbone(self, folder: Path) -> None:
        """The open_clip weights of a saved CLIP-RT / CLIP-RT+ policy (its ``backbone.clip.*``
        entries), and its instruction FiLM where both that policy and this one have one."""
        file = folder / SAFETENSORS_SINGLE_FILE
        weights = load_file(file)
        clip = {k.removeprefix(BACKBONE_PREFIX): v for k, v in weights.items() if k.startswith(BACKBONE_PREFIX)}
        film = {k.removeprefix(FILM_PREFIX): v for k, v in weights.items() if k.startswith(FILM_PREFIX)}
        if not clip:
            raise ConfigError(f"{file} holds no '{BACKBONE_PREFIX}*' weights: not a CLIP-RT or CLIP-RT+ checkpoint")
        if film and self.film is None:
            raise ConfigError(f"the backbone in {folder} was trained with fusion=film: pass --policy.fusion=film, "
                              "or its image embeddings lose the instruction they were trained with")  # fmt: skip
        try:
            self.clip.load_state_dict(clip)
            if film:
                self.film.load_state_dict(film)
        except RuntimeError as error:
            raise ConfigError(f"the backbone in {folder} does not fit this clip_model: {error}") from error

    @property
    def embed_dim(self) -> int:
        return self.clip.text_projection.shape[1]

    @property
    def logit_scale(self) -> Tensor:
        return self.clip.logit_scale

    @property
    def logit_bias(self) -> Tensor | None:
        return self.clip.logit_bias

    def rare_token_texts(self, count: int) -> tuple[str, ...]:
        """``count`` strings that are each one rarely used BPE token (the CLIP-RT-Action ablation).

        BPE merges are learned in frequency order, so the end of the vocabulary holds the
        rarest tokens; those that round-trip through the tokenizer as one token are taken.
        """
        if not isinstance(self.tokenizer, open_clip.tokenizer.SimpleTokenizer):
            raise NotImplementedError("action tokens need open_clip's BPE tokenizer (SimpleTokenizer)")
        texts: list[str] = []
        special = {self.tokenizer.sot_token_id, self.tokenizer.eot_token_id}
        for token in range(len(self.tokenizer.encoder) - 1, 0, -1):
            text = self.tokenizer.decode([token]).strip()
            if token not in special and self.tokenizer.encode(text) == [token] and text not in texts:
                texts.append(text)
                if len(texts) == count:
                    return tuple(texts)
        raise ValueError(f"the tokenizer has fewer than {count} usable rare tokens")

    def invalidate_cache(self) -> None:
        self._text_cache.clear()
        self._inference_tower.clear()

    def _apply(self, fn: Callable, recurse: bool = True) -> ClipBackbone:
        self.invalidate_cache()
        return super()._apply(fn, recurse)

    def prompt(self, instruction: str) -> str:
        """The paper's instruction prompt around a lower-cased instruction."""
        return self.instruction_prompt.format(instruction=instruction.strip().lower())

    def encode_image(self, images: Tensor, instruction_embedding: Tensor | None = None) -> Tensor:
        """Raw (unnormalised) image embeddings of CLIP-preprocessed images (B, 3, S, S).

        With ``fusion="film"`` the instruction embeddings (B, D) condition the vision tower.
        The images go in channels-last: on a CPU oneDNN's convolutions then run clip-rt-tiny's
        tower's forward and backward pass about a fifth faster. The weights stay in the default
        layout, which is as fast and which LeRobot's checkpoints (safetensors) require.
        """
        images = images.contiguous(memory_format=torch.channels_last)
        return self._run_tower(self.clip.visual, images, instruction_embedding)

    @torch.no_grad()
    def infer_image(self, images: Tensor, instruction_embedding: Tensor | None = None) -> Tensor:
        """``encode_image`` for inference, with the image tower in ``inference_dtype``; float32 out.

        On a CPU with AVX512-BF16 (and on a GPU) a bfloat16 tower takes about a third of the
        float32 time (``benchmarks/bench_inference.py``); training never runs it.
        """
        if self.inference_dtype == torch.float32:
            return self.encode_image(images, instruction_embedding)
        if not self._inference_tower:
            self._inference_tower.append(copy.deepcopy(self.clip.visual).to(self.inference_dtype).eval())
        images = images.to(self.inference_dtype).contiguous(memory_format=torch.channels_last)
        return self._run_tower(self._inference_tower[0], images, instruction_embedding).float()

    def _run_tower(self, tower: nn.Module, images: Tensor, instruction_embedding: Tensor | None) -> Tensor:
        if self.film is None:
            return tower(images)
        if instruction_embedding is None:
            raise ValueError("fusion=film encodes an image together with its instruction: pass its embedding")
        handles = [
            tower.get_submodule(name).register_forward_hook(_modulate(scale, shift))
            for name, (scale, shift) in zip(self.film.stages, self.film(instruction_embedding), strict=True)
        ]
        try:
            return tower(images)
        finally:
            for handle in handles:
                handle.remove()

    def encode_text(self, texts: list[str]) -> Tensor:
        """Raw text embeddings; each distinct string is encoded once."""
        unique = list(dict.fromkeys(texts))
        device = self.clip.logit_scale.device
        tokens = self._tokenize(unique).to(device)
        embeddings = self._encode_tokens_trimmed(tokens) if self._trims_padding else self.clip.encode_text(tokens)
        if len(unique) == len(texts):
            return embeddings
        position = {text: i for i, text in enumerate(unique)}
        return embeddings[torch.tensor([position[t] for t in texts], device=device)]

    def _tokenize(self, texts: list[str]) -> Tensor:
        """Token ids, (N, context_length); each string goes through the BPE tokenizer once.

        Training sees the same few hundred texts every step, and tokenizing them anew cost
        about as much as a tenth of a CPU training step.
        """
        new = [text for text in texts if text not in self._token_cache]
        if new:
            self._token_cache.update(zip(new, self.tokenizer(new), strict=True))
        return torch.stack([self._token_cache[text] for text in texts])

    def _encode_tokens_trimmed(self, tokens: Tensor) -> Tensor:
        """open_clip's ``CLIP.encode_text`` on the token columns before the batch's common padding.

        The text tower's attention is causal and it pools at the end-of-text token, so padding
        after the longest text changes nothing; the motion texts use 12 of clip-rt-tiny's 32
        positions, and skipping the rest halves the text tower's training cost.
        """
        clip = self.clip
        length = int(tokens.ne(0).any(dim=0).nonzero().max()) + 1
        tokens = tokens[:, :length]
        cast_dtype = clip.transformer.get_cast_dtype()
        x = clip.token_embedding(tokens).to(cast_dtype) + clip.positional_embedding[:length].to(cast_dtype)
        x = clip.ln_final(clip.transformer(x, attn_mask=clip.attn_mask[:length, :length]))
        x = x[torch.arange(len(x), device=x.device), tokens.argmax(dim=-1)]
        return clip.text_projection(x) if isinstance(clip.text_projection, nn.Linear) else x @ clip.text_projection

    def encode_instructions(self, instructions: list[str]) -> Tensor:
        return self.encode_text([self.prompt(i) for i in instructions])

    @torch.no_grad()
    def cached_text(self, texts: tuple[str, ...], normalized: bool = False) -> Tensor:
        """Embeddings of ``texts`` for inference (raw or L2-normalised), computed once per tuple."""
        key = (normalized, texts)
        if key not in self._text_cache:
            embeddings = self.encode_text(list(texts))
            self._text_cache[key] = F.normalize(embeddings, dim=-1) if normalized else embeddings
        return self._text_cache[key]

    def cached_instructions(self, instructions: list[str]) -> Tensor:
        return self.cached_text(tuple(self.prompt(i) for i in instructions))

    @staticmethod
    def context(image_embedding: Tensor, instruction_embedding: Tensor) -> Tensor:
        """c = f(v) + g(l) with both terms L2-normalised first, and the sum L2-normalised.

        Equation 2 of the paper adds the two embeddings. Normalising each term first (as the
        authors' first release did) gives the image and the instruction equal weight whatever
        their scales: a tower trained from scratch starts with image embeddings 25x shorter than
        the instruction's, so a raw sum would hide the image from the loss.
        """
        return F.normalize(F.normalize(image_embedding, dim=-1) + F.normalize(instruction_embedding, dim=-1), dim=-1)


class InstructionFilm(nn.Module):
    """FiLM (Perez et al., 2018) of the vision tower by the instruction: a per-channel scale and
    shift of each stage's output, predicted from the instruction embedding.

    The paper's context adds the image and instruction embeddings, so the chosen primitive is an
    image term plus an instruction prior that never looks at the image (``docs/design.md``):
    "the red cup" cannot select one cup among several. Conditioning the tower lets the image
    embedding depend on which object the instruction names. The generator starts at zero, so a
    model starts as the paper's and a pretrained backbone's embeddings are unchanged at step 0.
    Its input is standardised per dimension (batch statistics in training, running ones after):
    instructions that differ in one word embed at cosine 0.95-1.000, and without it the
    generator could not tell them apart, nor pass the text tower a gradient to separate them.
    Stages: a ModifiedResNet's four residual stages; four evenly spaced ViT blocks.
    """

    def __init__(self, visual: nn.Module, embed_dim: int):
        super().__init__()
        if isinstance(visual, ModifiedResNet):
            self.stages = [f"layer{i}" for i in range(1, 5)]
            widths = [visual.get_submodule(name)[-1].conv3.out_channels for name in self.stages]
        elif isinstance(visual, VisionTransformer):
            depth = len(visual.transformer.resblocks)
            self.stages = [f"transformer.resblocks.{depth * k // 4 - 1}" for k in range(1, 5)]
            widths = [visual.transformer.width] * len(self.stages)
        else:
            raise ConfigError(f"fusion=film supports open_clip's ModifiedResNet and VisionTransformer image "
                              f"towers, not {type(visual).__name__}")  # fmt: skip
        self.widths = widths
        self.standardize = nn.BatchNorm1d(embed_dim, affine=False)
        self.generator = nn.Linear(embed_dim, 2 * sum(widths))
        nn.init.zeros_(self.generator.weight)
        nn.init.zeros_(self.generator.bias)

    def forward(self, instruction_embedding: Tensor) -> list[tuple[Tensor, Tensor]]:
        """(scale, shift) per stage, each (B, C)."""
        x = F.normalize(instruction_embedding, dim=-1)
        if self.training and len(x) < 2:  # one row has no spread to standardise by
            norm = self.standardize
            x = F.batch_norm(x, norm.running_mean, norm.running_var, training=False, eps=norm.eps)
        else:
            x = self.standardize(x)
        params = self.generator(x).split([w for w in self.widths for _ in range(2)], dim=-1)
        return [(1 + params[2 * i], params[2 * i + 1]) for i in range(len(self.widths))]


def _modulate(scale: Tensor, shift: Tensor) -> Callable:
    """A forward hook that scales and shifts a stage's channels: (B, C, H, W) maps or (B, N, C) tokens."""

    def hook(_module: nn.Module, _inputs: tuple, output: Tensor) -> Tensor:
        shape = (len(output), -1, 1, 1) if output.ndim == 4 else (len(output), 1, -1)
        return output * scale.to(output.dtype).view(shape) + shift.to(output.dtype).view(shape)

    return hook
