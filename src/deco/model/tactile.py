"""Tactile encoders: taxels on pads (DECO-50, Inspire hands) and tactile images (GelSight-style).

Also the per-joint state tokenizer of the permuted-pathway ablation, which shares the
scalar-to-token design of the taxel encoder.
"""

from __future__ import annotations

import torch
from einops import rearrange
from torch import Tensor, nn

from deco.constants import PadLayout
from deco.model.layers import SinusoidMLP, mish_mlp
from deco.model.vision import build_trunk


class TaxelEncoder(nn.Module):
    """Taxels of S sensors -> S*P + 2P tokens (68 for two 17-pad hands).

    features = [per-pad means of every sensor (S*P), MLP(all taxels) (S*P)], gated as x * sigmoid(W x)
    (W square, no bias); each gated scalar, times `value_scale` (1 in the paper), becomes a token through a
    sinusoidal embedding and an MLP. Input taxels are scaled to [0, 1] by the policy's normaliser.
    """

    def __init__(
        self,
        layout: PadLayout,
        num_sensors: int,
        dim: int,
        hidden: int,
        region_embedding: bool = False,
        tokens: bool = True,  # False: features only (the permuted pathway feeds them to AdaLN)
        value_scale: float = 1.0,
    ) -> None:
        super().__init__()
        self.value_scale = value_scale
        self.layout = layout
        self.num_sensors = num_sensors
        n_taxels, n_pads = layout.num_taxels, layout.num_pads
        self.num_features = 2 * num_sensors * n_pads
        self.taxel_mlp = mish_mlp(num_sensors * n_taxels, hidden, num_sensors * n_pads)
        self.gate = nn.Linear(self.num_features, self.num_features, bias=False)
        self.value_embed = SinusoidMLP(dim, 4 * dim) if tokens else None
        self.region_embed = (
            nn.Parameter(torch.zeros(self.num_features, dim)) if region_embedding and tokens else None
        )
        if self.region_embed is not None:
            nn.init.normal_(self.region_embed, std=0.02)
        pad_mean = torch.zeros(n_pads, n_taxels)
        for i, (off, size) in enumerate(zip(layout.offsets, layout.sizes)):
            pad_mean[i, off : off + size] = 1.0 / size
        self.register_buffer("pad_mean", pad_mean, persistent=False)  # [P, K]

    def features(self, taxels: Tensor) -> Tensor:
        """taxels [B, S, K] -> gated features [B, 2*S*P]."""
        b, s, k = taxels.shape
        if (s, k) != (self.num_sensors, self.layout.num_taxels):
            raise ValueError(
                f"expected taxels [B, {self.num_sensors}, {self.layout.num_taxels}], got {list(taxels.shape)}"
            )
        means = (taxels @ self.pad_mean.T.to(taxels.dtype)).flatten(1)  # [B, S*P]
        x = torch.cat([means, self.taxel_mlp(taxels.flatten(1))], dim=-1)  # [B, 2*S*P]
        return x * torch.sigmoid(self.gate(x))

    def forward(self, taxels: Tensor) -> Tensor:  # [B, S, K] -> [B, L_tac, D]
        tokens = self.value_embed(self.features(taxels) * self.value_scale)
        if self.region_embed is not None:
            tokens = tokens + self.region_embed
        return tokens


class TactileImageEncoder(nn.Module):
    """Tactile images [B, S, 3, h, w] -> tokens [B, S*h'*w', D]: a ResNet trunk and 3x3 conv head,
    a learned spatial embedding shared by the sensors, and one learned embedding per sensor."""

    def __init__(
        self, backbone: str, dim: int, num_sensors: int, tokens_per_sensor: int, pretrained: str | None = None
    ) -> None:
        super().__init__()
        self.trunk = build_trunk(backbone, pretrained).to(memory_format=torch.channels_last)
        self.head = nn.Conv2d(512, dim, kernel_size=3, padding=1)
        self.pos_embed = nn.Parameter(torch.zeros(1, tokens_per_sensor, dim))
        self.sensor_embed = nn.Embedding(num_sensors, dim)
        self.num_sensors = num_sensors
        nn.init.trunc_normal_(self.pos_embed, std=0.02)

    def forward(self, images: Tensor) -> Tensor:
        s = images.shape[1]
        x = images.flatten(0, 1).contiguous(memory_format=torch.channels_last)
        feats = self.head(self.trunk(x))  # [B*S, D, h', w']
        tokens = feats.flatten(2).transpose(1, 2) + self.pos_embed  # [B*S, h'w', D]
        # rearrange, not unflatten(0, (B, S)): the ONNX export keeps this batch axis dynamic
        tokens = rearrange(tokens, "(B S) L D -> B S L D", S=s) + self.sensor_embed.weight[None, :, None, :]
        return tokens.flatten(1, 2)


class StateTokenizer(nn.Module):
    """Permuted pathway: one token per joint (sinusoid + MLP of the value, plus a learned joint embedding)."""

    def __init__(self, state_dim: int, dim: int) -> None:
        super().__init__()
        self.value_embed = SinusoidMLP(dim, 4 * dim)
        self.joint_embed = nn.Parameter(torch.zeros(state_dim, dim))
        nn.init.normal_(self.joint_embed, std=0.02)

    def forward(self, state: Tensor) -> Tensor:  # [B, S] -> [B, S, D]
        return self.value_embed(state) + self.joint_embed
