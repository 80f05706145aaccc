"""The joint (MMDiT-style) block: image and action streams with their own weights, one joint softmax,
optional cross-attention contexts, AdaLN modulation from the conditioning vector."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

from deco.model.layers import LowRankAdapter, Modulation, ModulationOut, QKNorm, apply_rope

# A cross-attention context: keys and values [B, H, L_ctx, Dh] and an optional key mask [B, 1, 1, L_ctx].
CrossKV = tuple[Tensor, Tensor, Tensor | None]


def _layer_norm(x: Tensor, dim: int) -> Tensor:
    # dim as a Python int, not x.shape[-1:]: the TorchScript ONNX exporter needs a constant shape here
    return F.layer_norm(x, (dim,), eps=1e-6)


class JointBlock(nn.Module):
    """One DECO block. Streams are "img" and "act"; `cross` names the cross-attention contexts
    (e.g. "tac", "prompt", "state"), each with its own key and value projections."""

    def __init__(
        self,
        dim: int,
        heads: int,
        mlp_ratio: int = 4,
        cross: tuple[str, ...] = (),
        adapter_rank: int = 0,
        adapter_placement: str = "reference",
    ) -> None:
        super().__init__()
        self.dim = dim
        self.heads = heads
        self.cross = cross
        self.adapter_placement = adapter_placement
        for s in ("img", "act"):
            setattr(self, f"{s}_mod", Modulation(dim))
            setattr(self, f"{s}_qkv", nn.Linear(dim, 3 * dim))
            setattr(self, f"{s}_qknorm", QKNorm(dim // heads))
            setattr(self, f"{s}_proj", nn.Linear(dim, dim))
            setattr(
                self,
                f"{s}_mlp",
                nn.Sequential(
                    nn.Linear(dim, mlp_ratio * dim),
                    nn.GELU(approximate="tanh"),
                    nn.Linear(mlp_ratio * dim, dim),
                ),
            )
            if adapter_rank:
                setattr(self, f"{s}_qkv_ad", LowRankAdapter(dim, 3 * dim, adapter_rank))
                setattr(self, f"{s}_proj_ad", LowRankAdapter(dim, dim, adapter_rank))
                setattr(self, f"{s}_mlp_ad", LowRankAdapter(dim, dim, adapter_rank))
        for name in cross:
            setattr(self, f"{name}_key", nn.Linear(dim, dim))
            setattr(self, f"{name}_value", nn.Linear(dim, dim))
        self.has_adapter = adapter_rank > 0

    def cross_kv(self, name: str, tokens: Tensor, mask: Tensor | None = None) -> CrossKV:
        """Keys and values of a context (no norm, no RoPE); computed once per chunk."""
        k = rearrange(getattr(self, f"{name}_key")(tokens), "B L (H D) -> B H L D", H=self.heads)
        v = rearrange(getattr(self, f"{name}_value")(tokens), "B L (H D) -> B H L D", H=self.heads)
        return k, v, None if mask is None else mask[:, None, None, :]

    def _qkv(
        self, s: str, x: Tensor, mod: ModulationOut, queries: bool = True
    ) -> tuple[Tensor | None, Tensor, Tensor]:
        """q, k, v [B, H, L, Dh] of a stream; queries=False skips the q third of the projection."""
        h = mod.modulate(_layer_norm(x, self.dim))
        lin = getattr(self, f"{s}_qkv")
        rows = slice(0, None) if queries else slice(lin.out_features // 3, None)  # fused layout (K, H, D)
        qkv = F.linear(h, lin.weight[rows], lin.bias[rows])
        if self.has_adapter:
            ad = getattr(self, f"{s}_qkv_ad")
            qkv = qkv + F.linear(ad.down(h), ad.up.weight[rows], ad.up.bias[rows])
        if not queries:
            k, v = rearrange(qkv, "B L (K H D) -> K B H L D", K=2, H=self.heads)
            return None, getattr(self, f"{s}_qknorm").key_norm(k), v
        q, k, v = rearrange(qkv, "B L (K H D) -> K B H L D", K=3, H=self.heads)
        q, k = getattr(self, f"{s}_qknorm")(q, k)
        return q, k, v

    def _residual(self, s: str, x: Tensor, attn: Tensor, m1: ModulationOut, m2: ModulationOut) -> Tensor:
        x = x + m1.gate * getattr(self, f"{s}_proj")(attn)
        if self.has_adapter:
            x = x + m1.gate * getattr(self, f"{s}_proj_ad")(attn)
        h = m2.modulate(_layer_norm(x, self.dim))
        out = getattr(self, f"{s}_mlp")(h)
        if self.has_adapter and self.adapter_placement == "parallel":
            out = out + getattr(self, f"{s}_mlp_ad")(h)
        x = x + m2.gate * out
        if self.has_adapter and self.adapter_placement == "reference":
            # The reference's MLP adapter reads the stream after the MLP residual.
            x = x + m2.gate * getattr(self, f"{s}_mlp_ad")(m2.modulate(_layer_norm(x, self.dim)))
        return x

    def forward(
        self,
        img: Tensor,  # [B, L_img, D]
        act: Tensor,  # [B, T, D]
        vec: Tensor,  # [B, D]
        rope: tuple[Tensor, Tensor],  # cos, sin [h*w, Dh]
        num_views: int,
        cross: list[CrossKV],
        img_out: bool = True,  # False in the last block: nothing reads the image stream afterwards
    ) -> tuple[Tensor, Tensor]:
        img_m1, img_m2 = self.img_mod(vec)
        act_m1, act_m2 = self.act_mod(vec)
        img_q, img_k, img_v = self._qkv("img", img, img_m1, queries=img_out)
        act_q, act_k, act_v = self._qkv("act", act, act_m1)
        img_k = apply_rope(img_k, *rope, num_views)
        k = torch.cat([img_k, act_k], dim=2)  # [B, H, L_img + T, Dh]
        v = torch.cat([img_v, act_v], dim=2)
        q = torch.cat([apply_rope(img_q, *rope, num_views), act_q], dim=2) if img_out else act_q
        o = F.scaled_dot_product_attention(q, k, v)
        for ck, cv, mask in cross:  # separate softmaxes, same queries, summed before the projection
            o = o + F.scaled_dot_product_attention(q, ck, cv, attn_mask=mask)
        o = rearrange(o, "B H L D -> B L (H D)")
        if img_out:
            img_o, act_o = o.split([img.shape[1], act.shape[1]], dim=1)
            img = self._residual("img", img, img_o, img_m1, img_m2)
        else:
            act_o = o
        act = self._residual("act", act, act_o, act_m1, act_m2)
        return img, act
