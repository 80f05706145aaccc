"""ResNet trunks and the image tokenizer (trunk -> 3x3 conv head -> view-major tokens + view embedding)."""

from __future__ import annotations

from pathlib import Path

import torch
import torchvision
from einops import rearrange
from torch import Tensor, nn

_TRUNK_CHANNELS = {"resnet18": 512, "resnet34": 512}


def build_trunk(name: str, pretrained: str | None = None) -> nn.Sequential:
    """A torchvision ResNet without avgpool and fc (stride 32, 512 channels).

    Never downloads unless asked: pretrained=None gives a random init, "torchvision" the ImageNet
    weights through torchvision's cache/download, any other string a local state-dict file
    (safetensors or a torch file read with weights_only=True) of the full torchvision ResNet.
    """
    if name not in _TRUNK_CHANNELS:
        raise ValueError(f"unknown backbone {name!r}; choose one of {sorted(_TRUNK_CHANNELS)}")
    weights = None
    if pretrained == "torchvision":
        weights = {
            "resnet18": "ResNet18_Weights.IMAGENET1K_V1",
            "resnet34": "ResNet34_Weights.IMAGENET1K_V1",
        }[name]
    resnet = getattr(torchvision.models, name)(weights=weights)
    if pretrained not in (None, "torchvision"):
        resnet.load_state_dict(_read_state_dict(Path(pretrained)))
    return nn.Sequential(*list(resnet.children())[:-2])


def _read_state_dict(path: Path) -> dict[str, Tensor]:
    if not path.is_file():
        raise FileNotFoundError(f"pretrained trunk weights not found: {path}")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    return torch.load(path, map_location="cpu", weights_only=True)


class ImageTokenizer(nn.Module):
    """Views [B, V, 3, H, W] -> tokens [B, V*h*w, D], view-major, row-major inside a view."""

    def __init__(self, backbone: str, dim: int, num_views: int, pretrained: str | None = None) -> None:
        super().__init__()
        # channels-last: oneDNN's convolutions skip a layout reorder per layer (about 25% faster on CPU).
        self.trunk = build_trunk(backbone, pretrained).to(memory_format=torch.channels_last)
        self.head = nn.Conv2d(_TRUNK_CHANNELS[backbone], dim, kernel_size=3, padding=1)
        self.view_embed = nn.Embedding(num_views, dim)
        self.num_views = num_views

    def forward(self, images: Tensor) -> tuple[Tensor, tuple[int, int]]:
        b, v = images.shape[:2]
        if v != self.num_views:
            raise ValueError(f"expected {self.num_views} camera views, got {v}")
        x = images.flatten(0, 1).contiguous(memory_format=torch.channels_last)
        feats = self.head(self.trunk(x))  # [B*V, D, h, w]
        h, w = feats.shape[-2:]
        tokens = rearrange(feats, "(B V) D h w -> B V (h w) D", B=b, V=v)
        tokens = tokens + self.view_embed.weight[None, :, None, :].to(tokens.dtype)
        return tokens.flatten(1, 2), (h, w)  # [B, L_img, D]
