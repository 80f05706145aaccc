"""The tactile heat map: every pad lands in its own place and values map to colours."""

from __future__ import annotations

import numpy as np
import pytest

from deco.constants import INSPIRE_HAND, PadLayout, TactilePad
from deco.data.viz import tactile_heatmap_image


def test_heatmap_shape_and_response():
    zero = tactile_heatmap_image(np.zeros(1062), INSPIRE_HAND, (200, 240))
    assert zero.shape == (200, 240, 3) and zero.dtype == np.uint8
    full = tactile_heatmap_image(np.full(1062, 4095.0), INSPIRE_HAND, (200, 240))
    assert full.astype(int).sum() > zero.astype(int).sum()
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
