"""Image preparation shared by training and inference: letterbox / resize, and training augmentation.

Images stay uint8 until they reach the model's device; scaling to [0,1] and ImageNet normalisation
belong to the model side.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    import torch

ResizeMode = Literal["letterbox", "resize"]
LETTERBOX_FILL = 128  # grey, as the reference pads
RESIZE_MODES = ("letterbox", "resize")


def check_resize_mode(mode: str) -> ResizeMode:
    """`mode` when it is one of RESIZE_MODES, else a ValueError that lists them."""
    if mode not in RESIZE_MODES:
        raise ValueError(f"unknown resize mode {mode!r}; choose 'letterbox' or 'resize'")
    return mode  # type: ignore[return-value]


def fitted_size(
    height: int, width: int, size: tuple[int, int], mode: ResizeMode = "letterbox"
) -> tuple[int, int]:
    """(height, width) an image of `height` x `width` is scaled to before `prepare_image` pads it to
    `size`: the aspect-preserving fit for "letterbox", `size` itself for "resize"."""
    th, tw = size
    if check_resize_mode(mode) == "resize":
        return th, tw
    scale = min(th / height, tw / width)
    return max(1, round(height * scale)), max(1, round(width * scale))


def pad_letterbox(image: np.ndarray, size: tuple[int, int], fill: int = LETTERBOX_FILL) -> np.ndarray:
    """Centre uint8 [h,w,3] (already scaled to fit) on a grey canvas of `size` = (height, width)."""
    th, tw = size
    nh, nw = image.shape[:2]
    if (nh, nw) == (th, tw):
        return image
    out = np.full((th, tw, 3), fill, dtype=np.uint8)
    top, left = (th - nh) // 2, (tw - nw) // 2
    out[top : top + nh, left : left + nw] = image
    return out


def prepare_chw(
    image: np.ndarray, size: tuple[int, int], mode: ResizeMode = "letterbox", fill: int = LETTERBOX_FILL
) -> torch.Tensor:
    """uint8 [H,W,3] fitted to `size` = (height, width) as `prepare_image` fits it, as the model takes it:
    a new contiguous uint8 tensor [3, height, width].

    The resampling is antialiased bilinear, computed by PyTorch's uint8 kernel (about half the time of
    PIL's BILINEAR resize on these CPUs, which it matches within 2 grey levels, 0.08 on average); training
    (`ChunkDataset`) and inference (`PolicyRuntime`) both fit images here, so they see the same pixels."""
    import torch
    from torch.nn.functional import interpolate

    th, tw = size
    h, w = image.shape[:2]
    nh, nw = fitted_size(h, w, size, mode)
    if any(stride < 0 for stride in image.strides):  # a flipped view (BGR -> RGB as [..., ::-1])
        image = np.ascontiguousarray(image)
    with warnings.catch_warnings():  # a read-only input (a PIL image's buffer) is only read
        warnings.simplefilter("ignore", UserWarning)
        x = torch.from_numpy(image).permute(2, 0, 1)  # [3,H,W], channels-last in memory
    if (nh, nw) != (h, w):
        x = interpolate(x[None], size=(nh, nw), mode="bilinear", antialias=True, align_corners=False)[0]
    if (nh, nw) == (th, tw):
        return x.contiguous()
    out = torch.full((3, th, tw), fill, dtype=torch.uint8)
    top, left = (th - nh) // 2, (tw - nw) // 2
    out[:, top : top + nh, left : left + nw] = x
    return out


def _fitted(image: np.ndarray, size: tuple[int, int], mode: ResizeMode, fill: int) -> np.ndarray:
    """`prepare_chw` as a writable uint8 [height, width, 3] array (a view of its [3, height, width] memory,
    so that a later move to channels-first is a free transpose)."""
    return prepare_chw(image, size, mode, fill).permute(1, 2, 0).numpy()


def prepare_pil_image(
    image: Any, size: tuple[int, int], mode: ResizeMode = "letterbox", fill: int = LETTERBOX_FILL
) -> np.ndarray:
    """`prepare_image` of a PIL RGB image, read in place (no copy into numpy first): the same pixels.
    A writable uint8 [height, width, 3]."""
    w, h = image.size
    if (h, w) == tuple(size):
        return np.array(image)
    return _fitted(np.asarray(image), size, mode, fill)


def letterbox(image: np.ndarray, size: tuple[int, int], fill: int = LETTERBOX_FILL) -> np.ndarray:
    """Scale uint8 [H,W,3] to fit `size` = (height, width) keeping its aspect ratio; pad the rest grey,
    centred. Bilinear (antialiased) resampling."""
    if image.shape[:2] == tuple(size):
        return image
    return _fitted(image, size, "letterbox", fill)


def resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Plain bilinear resize of uint8 [H,W,3] to `size` = (height, width), ignoring the aspect ratio."""
    if image.shape[:2] == tuple(size):
        return image
    return _fitted(image, size, "resize", LETTERBOX_FILL)


def prepare_image(image: np.ndarray, size: tuple[int, int], mode: ResizeMode = "letterbox") -> np.ndarray:
    if mode == "letterbox":
        return letterbox(image, size)
    check_resize_mode(mode)
    return resize(image, size)


def augment_views(views, generator):  # type: ignore[no-untyped-def]
    """The reference's training augmentation on uint8 views [V,3,H,W], with the same random parameters
    for every view: with p 0.5 colour jitter (brightness 0.7-1.3, contrast 0.8-1.2, saturation 0.8-1.2,
    applied in a random order, as torchvision's ColorJitter does), then with p 0.5 a 5x5 Gaussian blur
    with sigma in [0.1, 2]."""
    import torch
    from torchvision.transforms.v2 import functional as F

    def uniform(lo: float, hi: float) -> float:
        return lo + (hi - lo) * float(torch.rand((), generator=generator))

    if float(torch.rand((), generator=generator)) < 0.5:
        factors = [uniform(0.7, 1.3), uniform(0.8, 1.2), uniform(0.8, 1.2)]
        ops = [F.adjust_brightness, F.adjust_contrast, F.adjust_saturation]
        for i in torch.randperm(3, generator=generator).tolist():
            views = ops[i](views, factors[i])
    if float(torch.rand((), generator=generator)) < 0.5:
        sigma = uniform(0.1, 2.0)
        views = F.gaussian_blur(views, kernel_size=[5, 5], sigma=[sigma, sigma])
    return views
