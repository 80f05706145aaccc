"""The tactile heat map: every pad lands in its own place and values map to colours."""

from __future__ import annotations

import numpy as np
import pytest

from deco.constants import INSPIRE_HAND, PadLayout, TactilePad
from deco.data.viz import BACKGROUND, colorbar_ticks, tactile_colorbar_image, tactile_heatmap_image


def test_heatmap_shape_and_response():
    zero = tactile_heatmap_image(np.zeros(1062), INSPIRE_HAND, (200, 240))
    assert zero.shape == (200, 240, 3) and zero.dtype == np.uint8
    # Untouched pads are drawn (pale on the grey background), not black on black.
    pads = np.any(zero != BACKGROUND, axis=-1)
    assert pads.mean() > 0.2 and zero[pads].mean() > 180
    # Harder presses are darker, monotonically, and light touches already show.
    brightness = []
    for value in (0.0, 20.0, 200.0, 1000.0, 4095.0):
        img = tactile_heatmap_image(np.full(1062, value), INSPIRE_HAND, (200, 240))
        brightness.append(img[pads].astype(int).sum(-1).mean())
    assert all(a > b for a, b in zip(brightness, brightness[1:])), brightness
    assert brightness[0] - brightness[1] > 40  # 20 of 4095 raw units is visible
    # pressing one pad changes pixels, and a different pad changes different pixels
    changed = []
    for name in ("index_tip", "palm"):
        t = np.zeros(1062)
        t[INSPIRE_HAND.pad_slice(name)] = 4095
        diff = np.any(tactile_heatmap_image(t, INSPIRE_HAND, (200, 240)) != zero, axis=-1)
        assert diff.sum() > 0
        changed.append(diff)
    assert not (changed[0] & changed[1]).any()
    with pytest.raises(ValueError, match="1062 taxels"):
        tactile_heatmap_image(np.zeros(10))


def test_any_layout_draws():
    layout = PadLayout("toy", (TactilePad("a", 2, 2), TactilePad("b", 3, 1)), max_raw=10)
    img = tactile_heatmap_image(np.arange(7.0), layout, (64, 64))
    assert img.shape == (64, 64, 3)


def test_colour_bar_ticks_match_the_heat_map_scale():
    ticks = colorbar_ticks(4095.0, gamma=1 / 3)
    assert ticks[0] == (0.0, 0.0) and ticks[-1] == (4095.0, 1.0)
    assert all(a[0] < b[0] and a[1] < b[1] for a, b in zip(ticks, ticks[1:]))
    assert all(abs(at - (raw / 4095.0) ** (1 / 3)) < 1e-9 for raw, at in ticks)
    bar = tactile_colorbar_image(400, vmax=4095.0)
    assert bar.shape[1] == 400 and bar.dtype == np.uint8 and bar.shape[0] < 60
