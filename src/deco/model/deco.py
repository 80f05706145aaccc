"""The DECO network.

Shape legend, used everywhere in this package:
    B batch, V camera views, L_img image tokens (V*h*w), T action chunk, L_tac tactile tokens,
    D hidden size, H heads, Dh head dim, A action dim, S state dim, K taxels per sensor.

Images and noisy actions are the two token streams of every joint block; proprioception, flow time and
the task reach the blocks only through AdaLN (the conditioning vector `vec`); tactile tokens (and a
language prompt) are cross-attention contexts. The network knows nothing of noise schedules,
normalisation or I/O: see `deco.flow` and `deco.policy`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from deco.config import ModelConfig, stride32_size
from deco.constants import PAD_LAYOUTS
from deco.model.block import CrossKV, JointBlock
from deco.model.layers import LowRankAdapter, Rope2D, mish_mlp, timestep_embedding
from deco.model.tactile import StateTokenizer, TactileImageEncoder, TaxelEncoder
from deco.model.vision import ImageTokenizer


@dataclass
class Context:
    """Everything about one observation that does not depend on the flow time: computed once per chunk."""

    img: Tensor  # [B, L_img, D] image tokens with view embeddings
    cond: Tensor  # [B, D] the conditioning vector without the time embedding
    rope: tuple[Tensor, Tensor]  # cos, sin [h*w, Dh]
    cross: list[list[CrossKV]]  # per block: cross-attention keys/values (tactile, prompt, state)


class DECO(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.dim
        self.img_tokens = ImageTokenizer(cfg.backbone, d, cfg.num_views, cfg.pretrained)
        self.rope = Rope2D(cfg.head_dim, cfg.rope_grid)
        self.time_in = mish_mlp(d, 4 * d, d)
        self.act_in = mish_mlp(cfg.action_dim, d, d)
        self.act_pos = nn.Parameter(torch.zeros(1, cfg.chunk_size, d))
        self.final = nn.Linear(d, cfg.action_dim)

        permuted = cfg.pathway == "permuted"
        layout = PAD_LAYOUTS[cfg.tactile_layout]
        state_in_dim = cfg.state_dim + (
            cfg.tactile_sensors * layout.num_taxels if cfg.tactile == "coupled" else 0
        )
        self.state_in = mish_mlp(state_in_dim, d, d) if cfg.state_dim and not permuted else None
        self.task_embed = nn.Embedding(cfg.num_tasks, d) if cfg.num_tasks else None
        self.prompt_in = (
            nn.Sequential(nn.Linear(cfg.prompt_dim, d), nn.LayerNorm(d)) if cfg.prompt_dim else None
        )

        self.tac_encoder: nn.Module | None = None
        if cfg.tactile == "taxels":
            self.tac_encoder = TaxelEncoder(
                layout,
                cfg.tactile_sensors,
                d,
                cfg.tactile_hidden,
                cfg.tactile_region_embedding,
                tokens=not permuted,
                value_scale=cfg.tactile_value_scale,
            )
        elif cfg.tactile == "images":
            n_tok = stride32_size(cfg.tactile_image_size)
            self.tac_encoder = TactileImageEncoder(
                cfg.tactile_backbone, d, cfg.tactile_sensors, n_tok[0] * n_tok[1], cfg.pretrained
            )
        self.state_tokens = StateTokenizer(cfg.state_dim, d) if permuted else None
        self.tac_vec = mish_mlp(self.tac_encoder.num_features, d, d) if permuted else None

        cross = tuple(
            name
            for name, on in (
                ("tac", cfg.tactile in ("taxels", "images") and not permuted),
                ("prompt", cfg.prompt_dim > 0),
                ("state", permuted),
            )
            if on
        )
        self.blocks = nn.ModuleList(
            JointBlock(d, cfg.heads, cfg.mlp_ratio, cross, cfg.adapter_rank, cfg.adapter_placement)
            for _ in range(cfg.depth)
        )
        self.initialize_weights()

    def initialize_weights(self) -> None:
        # As the reference: xavier for every Linear, zero biases, zero head and chunk positions.
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        nn.init.zeros_(self.final.weight)
        nn.init.zeros_(self.final.bias)
        nn.init.zeros_(self.act_pos)
        # Unlike the reference, what the plug-in stage adds starts as an exact no-op: zero adapter
        # up-projections and zero tactile values, so a fresh DECO.p equals its vision base bit for bit.
        for m in self.modules():
            if isinstance(m, LowRankAdapter):
                m.reset_parameters()
        for blk in self.blocks:
            if "tac" in blk.cross:
                nn.init.zeros_(blk.tac_value.weight)
                nn.init.zeros_(blk.tac_value.bias)

    # ---- per-chunk encoding --------------------------------------------------------------------------
    def encode(
        self,
        images: Tensor | None = None,  # [B, V, 3, H, W] float, ImageNet-normalised
        state: Tensor | None = None,  # [B, S] normalised
        task: Tensor | None = None,  # [B] int64
        tactile: Tensor | None = None,  # taxels [B, S_tac, K] in [0, 1], or images [B, S_tac, 3, h, w]
        prompt: Tensor | None = None,  # [B, L_p, prompt_dim]
        prompt_mask: Tensor | None = None,  # [B, L_p] bool, True = real token
        image_tokens: Tensor | None = None,  # [B, L_img, D]: `img_tokens(images)` computed earlier
    ) -> Context:
        cfg = self.cfg
        if image_tokens is not None:
            img, (h, w) = image_tokens, cfg.feature_hw  # a frozen trunk's cached tokens
        elif images is not None:
            img, (h, w) = self.img_tokens(images)  # [B, L_img, D]
        else:
            raise ValueError("pass images [B, V, 3, H, W] or their image_tokens [B, L_img, D]")
        b = img.shape[0]
        cond = torch.zeros(b, cfg.dim, device=img.device, dtype=img.dtype)
        if cfg.tactile != "none" and tactile is None:
            raise ValueError(f"this model (tactile={cfg.tactile!r}) needs a tactile input")
        if self.state_in is not None:
            if state is None:
                raise ValueError("this model is conditioned on the state; pass state [B, S]")
            s_in = torch.cat([state, tactile.flatten(1)], dim=-1) if cfg.tactile == "coupled" else state
            cond = cond + self.state_in(s_in)
        if self.task_embed is not None:
            if task is None:
                raise ValueError("this model is conditioned on a task index; pass task [B]")
            cond = cond + self.task_embed(task)
        if self.tac_vec is not None:
            cond = cond + self.tac_vec(self.tac_encoder.features(tactile))

        contexts: dict[str, tuple[Tensor, Tensor | None]] = {}
        if self.tac_encoder is not None and self.tac_vec is None:
            contexts["tac"] = (self.tac_encoder(tactile), None)  # [B, L_tac, D]
        if self.prompt_in is not None:
            if prompt is None:
                raise ValueError("this model attends to a language prompt; pass prompt [B, L_p, prompt_dim]")
            contexts["prompt"] = (self.prompt_in(prompt), prompt_mask)
        if self.state_tokens is not None:
            contexts["state"] = (self.state_tokens(state), None)  # [B, S, D]
        cross = [[blk.cross_kv(n, *contexts[n]) for n in blk.cross] for blk in self.blocks]
        rope = self.rope.tables(h, w, img.device, torch.float32)
        return Context(img, cond, rope, cross)

    # ---- per-step velocity ---------------------------------------------------------------------------
    def velocity(self, ctx: Context, x_t: Tensor, t: Tensor) -> Tensor:
        """x_t [B, T, A], t [B] in [0, 1] -> predicted velocity [B, T, A]."""
        vec = ctx.cond + self.time_in(timestep_embedding(t, self.cfg.dim).to(ctx.cond.dtype))  # [B, D]
        act = self.act_in(x_t) + self.act_pos  # [B, T, D]
        img = ctx.img
        last = len(self.blocks) - 1
        for i, blk in enumerate(self.blocks):
            img, act = blk(img, act, vec, ctx.rope, self.cfg.num_views, ctx.cross[i], img_out=i < last)
        return self.final(act)  # [B, T, A]

    def forward(self, x_t: Tensor, t: Tensor, **obs: Tensor | None) -> Tensor:
        return self.velocity(self.encode(**obs), x_t, t)

    # ---- stages -------------------------------------------------------------------------------------
    def train(self, mode: bool = True) -> DECO:
        super().train(mode)
        # A frozen trunk keeps its BatchNorm statistics: BN of fully frozen modules stays in eval mode.
        for m in self.modules():
            if isinstance(m, nn.modules.batchnorm._BatchNorm):
                params = list(m.parameters())
                if params and not any(p.requires_grad for p in params):
                    m.eval()
        return self

    def unused_parameter_names(self) -> list[str]:
        """Parameters of the last block's image stream whose outputs nothing reads (kept for the state dict)."""
        last = f"blocks.{len(self.blocks) - 1}."
        prefixes = tuple(last + p for p in ("img_proj", "img_mlp", "img_proj_ad", "img_mlp_ad"))
        return [n for n, _ in self.named_parameters() if n.startswith(prefixes)]


def is_plugin_parameter(name: str) -> bool:
    """What the plug-in stage trains: the tactile encoder, tactile keys/values and the adapters."""
    parts = name.split(".")
    return (
        parts[0] == "tac_encoder"
        or (len(parts) > 2 and parts[0] == "blocks" and parts[2] in ("tac_key", "tac_value"))
        or any(p.endswith("_ad") for p in parts)
    )


def mark_trainable(model: DECO, stage: str) -> list[str]:
    """Set requires_grad for a training stage and return the trainable parameter names.

    vision / scratch: everything trains. plugin: only the tactile encoder, the tactile keys/values and
    the adapters; frozen BatchNorm then stays in eval mode (see DECO.train).
    """
    if stage not in ("vision", "scratch", "plugin"):
        raise ValueError(f"unknown stage {stage!r}; choose vision, scratch or plugin")
    if stage == "plugin" and not model.cfg.adapter_rank:
        raise ValueError(
            "the plugin stage needs a model with adapters (adapter_rank > 0, e.g. preset deco-p)"
        )
    names = []
    for name, p in model.named_parameters():
        p.requires_grad_(stage != "plugin" or is_plugin_parameter(name))
        if p.requires_grad:
            names.append(name)
    model.train(model.training)
    return names


def count_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)
