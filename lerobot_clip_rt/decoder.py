"""CLIP-RT+'s action decoder: a whole action chunk from the image and instruction, in one pass.

The decoder is a transformer shaped like the backbone's text tower (same width, depth and
heads by default, open_clip's own block) but without a causal mask. Its input sequence is the
L2-normalised image and instruction embeddings followed by ``chunk x action_dim`` zero-valued
"empty" tokens, plus learned positions. After the final LayerNorm and projection the first two
outputs are dropped, the rest is grouped into one feature per chunk step (its ``action_dim``
tokens concatenated) and an MLP-ResNet head regresses each step's action. All chunk steps are
predicted together (parallel decoding, as in OpenVLA-OFT), so a chunk costs one forward pass.

With ``layers=0`` there is no transformer: one linear map of the two embeddings gives every
chunk step's head input. On the tabletop sim's one-axis primitives the transformer learns a
constant action in every variant measured (``docs/clip_rt_plus_tabletop.md``), and this head
on the context is what acts there.
"""

from __future__ import annotations

import open_clip
import torch
from open_clip.model import CLIPTextCfg
from open_clip.transformer import QuickGELU, Transformer
from torch import Tensor, nn


def text_tower_shape(model_name: str) -> tuple[int, int, int, bool]:
    """(width, layers, heads, quick_gelu) of an open_clip model's text tower."""
    config = open_clip.get_model_config(model_name)
    text = CLIPTextCfg(**{k: v for k, v in config["text_cfg"].items() if k in CLIPTextCfg.__dataclass_fields__})
    return text.width, text.layers, text.heads, bool(config.get("quick_gelu", False))


class ResidualMLPBlock(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.block = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, dim), nn.ReLU())

    def forward(self, x: Tensor) -> Tensor:
        return x + self.block(x)


class ActionDecoder(nn.Module):
    """(image, instruction) embeddings (B, E) each -> actions (B, chunk_size, action_dim)."""

    def __init__(
        self,
        embed_dim: int,
        chunk_size: int,
        action_dim: int,
        width: int,
        layers: int,
        heads: int,
        head_hidden_dim: int,
        quick_gelu: bool = False,
        head_blocks: int = 2,
    ):
        super().__init__()
        self.chunk_size, self.action_dim, self.embed_dim = chunk_size, action_dim, embed_dim
        self.empty_tokens = chunk_size * action_dim
        self.transformer: Transformer | None = None
        if layers == 0:
            self.context_map = nn.Linear(2 * embed_dim, self.empty_tokens * embed_dim)
        else:
            self.input = nn.Linear(embed_dim, width) if embed_dim != width else nn.Identity()
            self.positional = nn.Parameter(torch.empty(2 + self.empty_tokens, width))
            nn.init.normal_(self.positional, std=0.01)
            self.transformer = Transformer(width, layers, heads, act_layer=QuickGELU if quick_gelu else nn.GELU)
            self.ln_final = nn.LayerNorm(width)
            self.projection = nn.Linear(width, embed_dim, bias=False)
        self.head = nn.Sequential(
            nn.LayerNorm(action_dim * embed_dim),
            nn.Linear(action_dim * embed_dim, head_hidden_dim),
            nn.ReLU(),
            *(ResidualMLPBlock(head_hidden_dim) for _ in range(head_blocks)),
            nn.LayerNorm(head_hidden_dim),
            nn.Linear(head_hidden_dim, action_dim),
        )

    def forward(self, image: Tensor, instruction: Tensor) -> Tensor:
        batch = image.shape[0]
        if self.transformer is None:  # unit-norm embeddings scaled to unit-size entries
            outputs = self.context_map(torch.cat([image, instruction], dim=-1) * self.embed_dim**0.5)
            return self.head(outputs.reshape(batch, self.chunk_size, -1))
        context = self.input(torch.stack([image, instruction], dim=1))
        empty = context.new_zeros(batch, self.empty_tokens, context.shape[-1])
        tokens = self.transformer(torch.cat([context, empty], dim=1) + self.positional)  # no mask: non-causal
        outputs = self.projection(self.ln_final(tokens[:, 2:]))
        return self.head(outputs.reshape(batch, self.chunk_size, -1))
