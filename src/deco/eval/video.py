"""Rollout video frames: the camera views with each hand's tactile pads drawn as a heat map beside them.

The heat map lays the 17 Inspire pads out like a hand seen from the palm side: one column per digit
(little, ring, middle, index, thumb), each digit's pads from its tip down to its base, and the palm pad
underneath. Colour runs from black (no pressure) through red and yellow to white (the sensor's maximum),
on a square-root scale so that light touches show.
"""

from __future__ import annotations

import numpy as np

from deco.constants import CAMERAS, INSPIRE_HAND, TACTILE_SENSORS, PadLayout, image_key, tactile_key

_DIGITS = (
    ("little", ("little_tip", "little_top", "little_palm")),
    ("ring", ("ring_tip", "ring_top", "ring_palm")),
    ("middle", ("middle_tip", "middle_top", "middle_palm")),
    ("index", ("index_tip", "index_top", "index_palm")),
    ("thumb", ("thumb_tip", "thumb_top", "thumb_middle", "thumb_palm")),
)
_GAP = 1  # cells between pads and digits


def _colormap(x: np.ndarray) -> np.ndarray:
    """[...] in [0, 1] -> uint8 [..., 3]: black, red, yellow, white."""
    x = np.clip(x, 0.0, 1.0)
    r = np.clip(3 * x, 0, 1)
    g = np.clip(3 * x - 1, 0, 1)
    b = np.clip(3 * x - 2, 0, 1)
    return (np.stack([r, g, b], -1) * 255).astype(np.uint8)


def _pad_grid(layout: PadLayout) -> tuple[dict[str, tuple[int, int]], tuple[int, int]]:
    """Top-left cell of each pad in the hand picture, and the picture's size in cells."""
    pads = {p.name: p for p in layout.pads}
    width = max(pads[n].cols for _, names in _DIGITS for n in names)
    origin: dict[str, tuple[int, int]] = {}
    height = 0
    for d, (_, names) in enumerate(_DIGITS):
        x0 = d * (width + _GAP)
        y = 0
        for name in names:
            p = pads[name]
            origin[name] = (y, x0 + (width - p.cols) // 2)
            y += p.rows + _GAP
        height = max(height, y)
    total_w = len(_DIGITS) * (width + _GAP) - _GAP
    palm = pads["palm"]
    origin["palm"] = (height, (total_w - palm.cols) // 2)
    return origin, (height + palm.rows, total_w)


def tactile_heatmap(taxels: np.ndarray, layout: PadLayout = INSPIRE_HAND, cell: int = 4) -> np.ndarray:
    """uint8 [H, W, 3] picture of one hand's raw taxels [num_taxels] (0 .. layout.max_raw)."""
    taxels = np.asarray(taxels, dtype=np.float32).reshape(-1)
    if taxels.shape[0] != layout.num_taxels:
        raise ValueError(
            f"expected {layout.num_taxels} taxels for layout {layout.name!r}, got {taxels.shape[0]}"
        )
    origin, (rows, cols) = _pad_grid(layout)
    value = np.full((rows, cols), np.nan, dtype=np.float32)
    for pad, off in zip(layout.pads, layout.offsets):
        y, x = origin[pad.name]
        value[y : y + pad.rows, x : x + pad.cols] = taxels[off : off + pad.size].reshape(pad.rows, pad.cols)
    img = _colormap(np.sqrt(np.nan_to_num(value, nan=0.0) / layout.max_raw))
    img[np.isnan(value)] = (40, 40, 46)  # background between pads
    return np.repeat(np.repeat(img, cell, axis=0), cell, axis=1)


def compose_frame(obs: dict, cell: int = 4) -> np.ndarray:
    """One video frame: [left view | right view | left hand | right hand], even height and width."""
    views = [np.asarray(obs[image_key(c)]) for c in CAMERAS if image_key(c) in obs]
    hands = [
        tactile_heatmap(obs[tactile_key(s)], cell=cell) for s in TACTILE_SENSORS if tactile_key(s) in obs
    ]
    height = max(im.shape[0] for im in views + hands)
    height += height % 2
    tiles = []
    for im in views + hands:
        pad = np.zeros((height, im.shape[1] + 4, 3), dtype=np.uint8)  # 4 px of black between tiles
        top = (height - im.shape[0]) // 2
        pad[top : top + im.shape[0], 2 : 2 + im.shape[1]] = im
        tiles.append(pad)
    frame = np.concatenate(tiles, axis=1)
    if frame.shape[1] % 2:
        frame = np.pad(frame, ((0, 0), (0, 1), (0, 0)))
    return frame
