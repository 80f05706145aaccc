"""Diffusion Policy's networks (Chi et al., CNN-based): the observation encoder and the 1-D U-Net.

Shape legend as in deco.model.deco, plus To observation frames, C channels of the U-Net, G the global
condition width. Plain modules: the DDPM/DDIM schedules and the flow live in deco.baselines.dp.

    RgbEncoder              a view [N, 3, H, W] -> ResNet (GroupNorm) -> spatial softmax keypoints -> [N, 2K]
    ConditionalUnet1D       noisy chunk [B, T, A], step k [B], condition [B, G] -> [B, T, A]
    DiffusionPolicyNet      both, plus the condition: per frame [view features, state, (taxel features)],
                            flattened over To, then the task one-hot
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

from deco.baselines.config import DPConfig
from deco.config import stride32_size
from deco.constants import PAD_LAYOUTS
from deco.model.tactile import TaxelEncoder
from deco.model.vision import build_trunk


def replace_batchnorm(module: nn.Module, make: type | None = None) -> nn.Module:
    """Swap every BatchNorm2d for GroupNorm(C // 16, C) (DP's choice: EMA and small batches break
    BatchNorm), or for `make(bn)` when given. In place; returns the module."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            c = child.num_features
            setattr(module, name, make(child) if make else nn.GroupNorm(c // 16, c))
        else:
            replace_batchnorm(child, make)
    return module


class SpatialSoftmax(nn.Module):
    """Feature maps [N, C, h, w] -> K keypoints [N, K, 2]: a 1x1 conv to K maps, a softmax over each map,
    and the expected (x, y) on a [-1, 1] grid (Finn et al.; robomimic's and LeRobot's layer)."""

    def __init__(self, channels: int, hw: tuple[int, int], keypoints: int) -> None:
        super().__init__()
        h, w = hw
        self.keypoint_conv = nn.Conv2d(channels, keypoints, kernel_size=1)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
        self.register_buffer("grid", torch.stack([xs.flatten(), ys.flatten()], dim=-1), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        attn = self.keypoint_conv(x).flatten(2).float().softmax(dim=-1)  # [N, K, h*w]
        return attn @ self.grid  # [N, K, 2]


class RgbEncoder(nn.Module):
    """One view -> [N, 2K]: ResNet trunk with GroupNorm, spatial softmax, Linear + ReLU (LeRobot's DP)."""

    def __init__(self, backbone: str, image_size: tuple[int, int], keypoints: int) -> None:
        super().__init__()
        self.trunk = replace_batchnorm(build_trunk(backbone)).to(memory_format=torch.channels_last)
        self.pool = SpatialSoftmax(512, stride32_size(image_size), keypoints)
        self.out = nn.Linear(2 * keypoints, 2 * keypoints)
        self.dim = 2 * keypoints

    def forward(self, images: Tensor) -> Tensor:  # [N, 3, H, W] -> [N, 2K]
        return F.relu(self.out(self.pool(self.trunk(images)).flatten(1)))


def step_embedding(k: Tensor, dim: int) -> Tensor:
    """DP's sinusoidal embedding of the diffusion step: [B] -> [B, dim] = cat(sin, cos), f_j = 10^(-4j/(half-1))."""
    half = dim // 2
    freqs = torch.exp(torch.arange(half, device=k.device) * (-math.log(10_000.0) / (half - 1)))
    args = k.float()[:, None] * freqs[None]
    return torch.cat([args.sin(), args.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, length preserved."""

    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int = 8) -> None:
        super().__init__(
            nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish()
        )


class ConditionalResBlock1D(nn.Module):
    """Two Conv1dBlocks with FiLM between them: the condition gives a per-channel scale and bias."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.conv1 = Conv1dBlock(c_in, c_out, kernel, groups)
        self.conv2 = Conv1dBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:  # x [B, C_in, T], cond [B, G'] -> [B, C_out, T]
        scale, bias = self.film(cond)[..., None].chunk(2, dim=1)  # [B, C_out, 1] each
        out = self.conv2(scale * self.conv1(x) + bias)
        return out + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """DP's temporal U-Net: down path (two res blocks, then a stride-2 conv, except at the last width),
    two middle blocks, up path with skip connections and transposed convs, a final conv to A channels.
    Every res block reads cond' = [step embedding MLP (dsed), global condition (G)]."""

    def __init__(
        self,
        action_dim: int,
        cond_dim: int,
        down_dims: tuple[int, ...],
        kernel: int,
        groups: int,
        step_embed_dim: int,
    ) -> None:
        super().__init__()
        e = step_embed_dim
        self.step_embed_dim = e
        self.step_mlp = nn.Sequential(nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e))
        c = e + cond_dim
        dims = [action_dim, *down_dims]
        pairs = list(zip(dims[:-1], dims[1:]))
        block = lambda i, o: ConditionalResBlock1D(i, o, c, kernel, groups)  # noqa: E731
        self.down = nn.ModuleList(
            nn.ModuleList(
                [
                    block(i, o),
                    block(o, o),
                    nn.Conv1d(o, o, 3, stride=2, padding=1) if n < len(pairs) - 1 else nn.Identity(),
                ]
            )
            for n, (i, o) in enumerate(pairs)
        )
        self.mid = nn.ModuleList([block(dims[-1], dims[-1]), block(dims[-1], dims[-1])])
        self.up = nn.ModuleList(
            nn.ModuleList([block(2 * o, i), block(i, i), nn.ConvTranspose1d(i, i, 4, stride=2, padding=1)])
            for i, o in reversed(pairs[1:])
        )
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel), nn.Conv1d(down_dims[0], action_dim, 1)
        )

    def forward(self, x_t: Tensor, step: Tensor, cond: Tensor) -> Tensor:
        """x_t [B, T, A], step [B] (float: DDPM step index, or flow time scaled to it), cond [B, G]."""
        c = torch.cat([self.step_mlp(step_embedding(step, self.step_embed_dim)), cond], dim=-1)  # [B, G']
        x = rearrange(x_t, "B T A -> B A T")
        skips = []
        for res1, res2, downsample in self.down:
            x = res2(res1(x, c), c)
            skips.append(x)
            x = downsample(x)  # [B, C, T / 2^n]
        for res in self.mid:
            x = res(x, c)
        for res1, res2, upsample in self.up:
            x = upsample(res2(res1(torch.cat([x, skips.pop()], dim=1), c), c))
        return rearrange(self.final(x), "B A T -> B T A")


class DiffusionPolicyNet(nn.Module):
    """Observation encoder + U-Net. `condition` runs once per chunk; `forward` once per denoising step."""

    def __init__(self, cfg: DPConfig) -> None:
        super().__init__()
        self.cfg = cfg
        n_enc = cfg.num_views if cfg.separate_view_encoders else 1
        self.rgb = nn.ModuleList(
            RgbEncoder(cfg.backbone, cfg.image_size, cfg.keypoints) for _ in range(n_enc)
        )
        self.taxels = (
            TaxelEncoder(
                PAD_LAYOUTS[cfg.tactile_layout], cfg.tactile_sensors, 0, cfg.tactile_hidden, tokens=False
            )
            if cfg.tactile == "taxels"
            else None
        )
        per_frame = cfg.num_views * 2 * cfg.keypoints + cfg.state_dim
        per_frame += self.taxels.num_features if self.taxels is not None else 0
        self.cond_dim = per_frame * cfg.obs_horizon + cfg.num_tasks
        self.unet = ConditionalUnet1D(
            cfg.action_dim, self.cond_dim, cfg.down_dims, cfg.kernel_size, cfg.n_groups, cfg.step_embed_dim
        )

    def condition(
        self,
        images: Tensor,
        state: Tensor | None = None,
        tactile: Tensor | None = None,
        task: Tensor | None = None,
    ) -> Tensor:
        """images [B, To, V, 3, H, W], state [B, To, S], tactile [B, To, S_tac, K], task [B] -> [B, G]."""
        b, to, v = images.shape[:3]
        if (to, v) != (self.cfg.obs_horizon, self.cfg.num_views):
            raise ValueError(
                f"expected images [B, {self.cfg.obs_horizon}, {self.cfg.num_views}, 3, H, W], got {list(images.shape)}"
            )
        x = rearrange(images, "B To V C H W -> V (B To) C H W")
        cl = torch.channels_last  # oneDNN's convolutions skip a layout reorder per layer on CPU
        if len(self.rgb) == 1:
            feats = self.rgb[0](x.flatten(0, 1).contiguous(memory_format=cl)).unflatten(0, (v, b * to))
        else:
            feats = torch.stack([enc(xv.contiguous(memory_format=cl)) for enc, xv in zip(self.rgb, x)])
        parts = [rearrange(feats, "V (B To) F -> B To (V F)", B=b)]
        if self.cfg.state_dim:
            parts.append(state)
        if self.taxels is not None:
            parts.append(self.taxels.features(tactile.flatten(0, 1)).unflatten(0, (b, to)))  # [B, To, 2*S*P]
        cond = torch.cat([p.to(parts[0].dtype) for p in parts], dim=-1).flatten(1)  # [B, To * per_frame]
        if self.cfg.num_tasks:
            cond = torch.cat([cond, F.one_hot(task, self.cfg.num_tasks).to(cond.dtype)], dim=-1)
        return cond

    def forward(self, x_t: Tensor, step: Tensor, cond: Tensor) -> Tensor:  # -> [B, T, A]
        return self.unet(x_t, step, cond)
