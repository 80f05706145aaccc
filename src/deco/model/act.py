"""ACT's network (Zhao et al.; LeRobot's layout): a CVAE encoder and a DETR-style encoder/decoder.

Shape legend as in deco.model.deco, plus Z the latent size. Plain module: the reparameterisation, the
KL term and the loss live in deco.baselines.act.

    latent_params  CVAE encoder: [CLS, state, actions] (+ fixed sine positions) -> mu, logvar [B, Z]
    forward        encoder over [latent, state, (task), image tokens] (positions added to queries and
                   keys in every layer), decoder over T learned queries -> actions [B, T, A]
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn
from torchvision.ops.misc import FrozenBatchNorm2d

from deco.baselines.config import ACTConfig
from deco.model.diffusion_policy import replace_batchnorm
from deco.model.vision import build_trunk


def _frozen(bn: nn.BatchNorm2d) -> FrozenBatchNorm2d:
    frozen = FrozenBatchNorm2d(bn.num_features, eps=bn.eps)
    for name in ("weight", "bias", "running_mean", "running_var"):
        getattr(frozen, name).copy_(getattr(bn, name).detach())
    return frozen


def sine_table(n: int, dim: int) -> Tensor:
    """The fixed 1-D sinusoid table of "Attention is all you need": [n, dim]."""
    pos = torch.arange(n, dtype=torch.float64)[:, None]
    freqs = torch.pow(10_000.0, -2 * (torch.arange(dim) // 2).double() / dim)
    angles = pos * freqs
    table = torch.where(torch.arange(dim) % 2 == 0, angles.sin(), angles.cos())
    return table.float()


def sine_2d(h: int, w: int, dim: int) -> Tensor:
    """DETR's normalised 2-D sine embedding of an h x w grid: [h*w, dim] = [y half, x half]."""
    half = dim // 2
    scale, eps = 2 * math.pi, 1e-6
    y = torch.arange(1, h + 1, dtype=torch.float32) / (h + eps) * scale
    x = torch.arange(1, w + 1, dtype=torch.float32) / (w + eps) * scale
    freqs = 10_000.0 ** (2 * (torch.arange(half) // 2).float() / half)

    def embed(v: Tensor) -> Tensor:  # [n] -> [n, half], sin/cos interleaved
        a = v[:, None] / freqs
        return torch.stack([a[:, 0::2].sin(), a[:, 1::2].cos()], dim=-1).flatten(1)

    ey, ex = embed(y), embed(x)  # [h, half], [w, half]
    return torch.cat([ey[:, None].expand(h, w, half), ex[None].expand(h, w, half)], dim=-1).flatten(0, 1)


class Attention(nn.Module):
    """Multi-head attention with separate q/k/v projections (biases) and scaled_dot_product_attention."""

    def __init__(self, dim: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.q, self.k, self.v, self.out = (nn.Linear(dim, dim) for _ in range(4))

    def forward(self, q: Tensor, k: Tensor, v: Tensor, key_pad: Tensor | None = None) -> Tensor:
        split = lambda x: rearrange(x, "B L (H Dh) -> B H L Dh", H=self.heads)  # noqa: E731
        mask = None if key_pad is None else ~key_pad[:, None, None, :]  # True = attend
        o = F.scaled_dot_product_attention(
            split(self.q(q)),
            split(self.k(k)),
            split(self.v(v)),
            attn_mask=mask,
            dropout_p=self.dropout if self.training else 0.0,
        )
        return self.out(rearrange(o, "B H L Dh -> B L (H Dh)"))


class EncoderLayer(nn.Module):
    """Post-norm transformer layer (DETR): positions are added to queries and keys, not values."""

    def __init__(self, dim: int, heads: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.attn = Attention(dim, heads, dropout)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ffn, dim))
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, pos: Tensor, key_pad: Tensor | None = None) -> Tensor:
        qk = x + pos
        x = self.norm1(x + self.drop(self.attn(qk, qk, x, key_pad)))
        return self.norm2(x + self.drop(self.ffn(x)))


class DecoderLayer(nn.Module):
    """Post-norm: self-attention over the queries, cross-attention to the encoder output, MLP."""

    def __init__(self, dim: int, heads: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.self_attn, self.cross_attn = Attention(dim, heads, dropout), Attention(dim, heads, dropout)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ffn, dim))
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, query_pos: Tensor, memory: Tensor, memory_pos: Tensor) -> Tensor:
        qk = x + query_pos
        x = self.norm1(x + self.drop(self.self_attn(qk, qk, x)))
        x = self.norm2(x + self.drop(self.cross_attn(x + query_pos, memory + memory_pos, memory)))
        return self.norm3(x + self.drop(self.ffn(x)))


class ACTNet(nn.Module):
    def __init__(self, cfg: ACTConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d, layer_args = cfg.dim, (cfg.dim, cfg.heads, cfg.ffn_dim, cfg.dropout)
        trunk = build_trunk(cfg.backbone, cfg.pretrained)
        if cfg.trunk_norm != "batch":
            replace_batchnorm(trunk, _frozen if cfg.trunk_norm == "frozen" else None)
        self.trunk = trunk.to(memory_format=torch.channels_last)
        self.img_proj = nn.Conv2d(512, d, kernel_size=1)
        # CVAE encoder
        self.vae_cls = nn.Embedding(1, d)
        self.vae_state = nn.Linear(cfg.state_dim, d) if cfg.state_dim else None
        self.vae_action = nn.Linear(cfg.action_dim, d)
        self.vae_encoder = nn.ModuleList(EncoderLayer(*layer_args) for _ in range(cfg.vae_encoder_layers))
        self.vae_out = nn.Linear(d, 2 * cfg.latent_dim)
        n_vae = 1 + (1 if cfg.state_dim else 0) + cfg.chunk_size
        self.register_buffer("vae_pos", sine_table(n_vae, d)[None], persistent=False)  # [1, L_vae, D]
        # encoder / decoder
        self.latent_in = nn.Linear(cfg.latent_dim, d)
        self.state_in = nn.Linear(cfg.state_dim, d) if cfg.state_dim else None
        self.task_embed = nn.Embedding(cfg.num_tasks, d) if cfg.num_tasks else None
        self.num_1d = 1 + (1 if cfg.state_dim else 0) + (1 if cfg.num_tasks else 0)
        self.pos_1d = nn.Embedding(self.num_1d, d)  # learned positions of latent, state, task tokens
        self.encoder = nn.ModuleList(EncoderLayer(*layer_args) for _ in range(cfg.encoder_layers))
        self.decoder = nn.ModuleList(DecoderLayer(*layer_args) for _ in range(cfg.decoder_layers))
        self.decoder_norm = nn.LayerNorm(d)
        self.query_pos = nn.Embedding(cfg.chunk_size, d)
        self.head = nn.Linear(d, cfg.action_dim)

    def latent_params(
        self, actions: Tensor, state: Tensor | None = None, action_is_pad: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """actions [B, T, A] (normalised), state [B, S], action_is_pad [B, T] -> mu, logvar [B, Z]."""
        b = actions.shape[0]
        tokens = [self.vae_cls.weight.expand(b, 1, -1)]
        if self.vae_state is not None:
            tokens.append(self.vae_state(state)[:, None])
        x = torch.cat([*tokens, self.vae_action(actions)], dim=1)  # [B, L_vae, D]
        pad = None
        if action_is_pad is not None:
            pad = torch.cat(
                [torch.zeros(b, len(tokens), dtype=torch.bool, device=x.device), action_is_pad], 1
            )
        pos = self.vae_pos.to(x.dtype)
        for layer in self.vae_encoder:
            x = layer(x, pos, pad)
        mu, logvar = self.vae_out(x[:, 0]).chunk(2, dim=-1)
        return mu, logvar

    def forward(
        self, images: Tensor, latent: Tensor, state: Tensor | None = None, task: Tensor | None = None
    ) -> Tensor:
        """images [B, V, 3, H, W] (ImageNet-normalised), latent [B, Z], state [B, S], task [B] -> [B, T, A]."""
        b, v = images.shape[:2]
        if v != self.cfg.num_views:
            raise ValueError(f"expected {self.cfg.num_views} camera views, got {v}")
        x = images.flatten(0, 1).contiguous(memory_format=torch.channels_last)
        feats = self.img_proj(self.trunk(x))  # [B*V, D, h, w]
        h, w = feats.shape[-2:]
        img = rearrange(feats, "(B V) D h w -> B (V h w) D", B=b)  # [B, L_img, D]
        img_pos = sine_2d(h, w, self.cfg.dim).to(img).repeat(v, 1)  # [L_img, D], the same grid per view
        tokens = [self.latent_in(latent)[:, None]]
        if self.state_in is not None:
            tokens.append(self.state_in(state)[:, None])
        if self.task_embed is not None:
            tokens.append(self.task_embed(task)[:, None])
        x = torch.cat([*tokens, img], dim=1)  # [B, num_1d + L_img, D]
        pos = torch.cat([self.pos_1d.weight.to(img), img_pos])[None]  # [1, num_1d + L_img, D]
        for layer in self.encoder:
            x = layer(x, pos)
        query_pos = self.query_pos.weight[None].to(x)  # [1, T, D]
        y = torch.zeros(b, self.cfg.chunk_size, self.cfg.dim, device=x.device, dtype=x.dtype)
        for layer in self.decoder:
            y = layer(y, query_pos, x, pos)
        return self.head(self.decoder_norm(y))  # [B, T, A]
