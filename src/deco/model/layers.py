"""Building blocks of the DECO network, bottom-up: embeddings, norms, modulation, RoPE, adapters."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10_000.0) -> Tensor:
    """Sinusoidal embedding of raw scalars: [..., dim] = cat(sin(t f), cos(t f)).

    Frequencies run from 1 down to 1/max_period over dim/2 channels, f_k = max_period^(-k/(half-1)).
    t is used as it comes (in [0, 1] for flow time, as the reference does; no x1000).
    """
    half = dim // 2
    k = torch.arange(half, device=t.device, dtype=torch.float32)
    freqs = torch.exp(-math.log(max_period) * k / (half - 1))
    args = t.float()[..., None] * freqs
    return torch.cat([torch.sin(args), torch.cos(args)], dim=-1)


def mish_mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    """Linear -> Mish -> Linear, the reference's encoder MLP (state, action, time, tactile)."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.Mish(), nn.Linear(hidden, out_dim))


class SinusoidMLP(nn.Module):
    """A scalar (or a vector of scalars) to tokens: sinusoidal embedding, then Linear-Mish-Linear."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.dim = dim
        self.mlp = mish_mlp(dim, hidden, dim)

    def forward(self, x: Tensor) -> Tensor:  # [...] -> [..., D]
        return self.mlp(timestep_embedding(x, self.dim))


class RMSNorm(nn.Module):
    """RMSNorm with a learned scale, computed in fp32 (eps 1e-6)."""

    def __init__(self, dim: int, eps: float = 1e-6) -> None:
        super().__init__()
        self.eps = eps
        self.scale = nn.Parameter(torch.ones(dim))

    def forward(self, x: Tensor) -> Tensor:
        x32 = x.float()
        rrms = torch.rsqrt(x32.pow(2).mean(-1, keepdim=True) + self.eps)
        return (x32 * rrms * self.scale.float()).to(x.dtype)


class QKNorm(nn.Module):
    """Separate RMSNorms for queries and keys over the head dim, shared across heads."""

    def __init__(self, head_dim: int) -> None:
        super().__init__()
        self.query_norm = RMSNorm(head_dim)
        self.key_norm = RMSNorm(head_dim)

    def forward(self, q: Tensor, k: Tensor) -> tuple[Tensor, Tensor]:
        return self.query_norm(q), self.key_norm(k)


@dataclass
class ModulationOut:
    scale: Tensor  # [B, 1, D]
    shift: Tensor  # [B, 1, D]
    gate: Tensor  # [B, 1, D]

    def modulate(self, x: Tensor) -> Tensor:
        return torch.addcmul(self.shift, x, 1 + self.scale)


class Modulation(nn.Module):
    """AdaLN: SiLU(vec) -> Linear(D, 6D), chunked in the reference order
    scale1, shift1, gate1, scale2, shift2, gate2 (attention first, then MLP)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.lin = nn.Linear(dim, 6 * dim)

    def forward(self, vec: Tensor) -> tuple[ModulationOut, ModulationOut]:
        out = self.lin(F.silu(vec))[:, None, :].chunk(6, dim=-1)
        return ModulationOut(*out[:3]), ModulationOut(*out[3:])


class Rope2D(nn.Module):
    """2-D rotary position tables on the reference pixel grid, cached per (h, w, device, dtype).

    Half of the head dims encode the row, half the column. A feature map h x w on a reference grid
    (A_h, A_w) puts row i at pixel position floor(i A_h / h) and column j at floor(j A_w / w), so
    positions are in input pixels whatever the backbone stride.
    """

    def __init__(self, head_dim: int, axes_dim: tuple[int, int], theta: float = 10_000.0) -> None:
        super().__init__()
        if head_dim % 4:
            raise ValueError(f"RoPE needs head_dim divisible by 4, got {head_dim}")
        self.head_dim = head_dim
        self.axes_dim = tuple(axes_dim)
        self.theta = theta
        self._cache: dict[tuple, tuple[Tensor, Tensor]] = {}

    def tables(self, h: int, w: int, device: torch.device, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        key = (h, w, device, dtype)
        if key not in self._cache:
            self._cache[key] = self._build(h, w, device, dtype)
        return self._cache[key]

    def _build(self, h: int, w: int, device: torch.device, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        # Plain tensors even when the first call runs under torch.inference_mode: the cache outlives
        # that call, and an inference tensor cannot be saved for backward by a later training step.
        with torch.inference_mode(False), torch.no_grad():
            axis_dim = self.head_dim // 2  # dims per axis
            n = axis_dim // 2  # frequencies per axis
            inv_freq = self.theta ** (-torch.arange(n, dtype=torch.float64) * 2 / axis_dim)
            rows = torch.div(torch.arange(h) * self.axes_dim[0], h, rounding_mode="floor")
            cols = torch.div(torch.arange(w) * self.axes_dim[1], w, rounding_mode="floor")
            pr, pc = torch.meshgrid(rows.double(), cols.double(), indexing="ij")  # [h, w]
            ang = torch.cat([pr.reshape(-1, 1) * inv_freq, pc.reshape(-1, 1) * inv_freq], dim=-1)
            ang = torch.cat([ang, ang], dim=-1).float()  # [h*w, Dh]: dim d pairs with d + Dh/2
            return ang.cos().to(device, dtype), ang.sin().to(device, dtype)


def apply_rope(x: Tensor, cos: Tensor, sin: Tensor, num_views: int) -> Tensor:
    """Rotate-half RoPE on view-major image tokens, the same table for every view.

    x: [B, H, V*hw, Dh]; cos/sin: [hw, Dh] fp32. Computed in fp32, returned in x's dtype.
    """
    b, h, l_img, dh = x.shape
    x32 = x.float().view(b, h, num_views, l_img // num_views, dh)
    x1, x2 = x32.chunk(2, dim=-1)
    rotated = torch.cat([-x2, x1], dim=-1)
    out = x32 * cos + rotated * sin
    return out.view(b, h, l_img, dh).to(x.dtype)


class LowRankAdapter(nn.Module):
    """The plug-in adapter: up(down(x)), a rank-r affine map with biases, no non-linearity or scaling.

    up starts at zero (weight and bias), so a fresh adapter is an exact no-op on its base layer.
    """

    def __init__(self, in_dim: int, out_dim: int, rank: int) -> None:
        super().__init__()
        self.down = nn.Linear(in_dim, rank)
        self.up = nn.Linear(rank, out_dim)

    def reset_parameters(self) -> None:
        nn.init.normal_(self.down.weight, std=1.0 / self.down.out_features)
        nn.init.zeros_(self.up.weight)
        nn.init.zeros_(self.up.bias)

    def forward(self, x: Tensor) -> Tensor:
        return self.up(self.down(x))
