"""Rollout video frames: the camera views with each hand's tactile pads drawn as a heat map beside them
(the heat map is `deco.data.viz.tactile_heatmap_image`, shared with `deco viz`)."""

from __future__ import annotations

import numpy as np

from deco.constants import CAMERAS, TACTILE_SENSORS, image_key, tactile_key


def compose_frame(obs: dict) -> np.ndarray:
    """One video frame: [left view | right view | left hand | right hand], even height and width."""
    from deco.data.viz import tactile_heatmap_image

    views = [np.asarray(obs[image_key(c)]) for c in CAMERAS if image_key(c) in obs]
    h = max((v.shape[0] for v in views), default=240)
    hands = [
        tactile_heatmap_image(obs[tactile_key(s)], size=(h, (3 * h) // 4), mirror=s == "left")
        for s in TACTILE_SENSORS
        if tactile_key(s) in obs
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
