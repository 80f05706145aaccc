"""Rollout video frames that explain themselves.

Each frame: a header (task, episode and seed, step, every stage as a box that turns green once its
condition has held, the outcome), then the camera views as the policy sees them and each hand's taxels
on the hand diagram, every tile captioned, and the tactile colour scale under the hands. The heat map is
`deco.data.viz.tactile_heatmap_image`, shared with `deco viz`; all hands use one fixed scale (the
sensor's raw range), so colours mean the same in every frame and every video.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from deco.constants import CAMERAS, INSPIRE_HAND, TACTILE_SENSORS, image_key, tactile_key

_WHITE, _INK, _GREY = (255, 255, 255), (20, 20, 20), (150, 150, 150)
_GREEN, _RED, _BOX_OFF = (30, 140, 60), (190, 40, 40), (225, 225, 225)
_GAP = 4  # px between tiles
_CAPTION = 18  # px above each tile
HEADER_HEIGHT = 44  # px of title and stage rows at the top of a frame


def _text_row(width: int, height: int, draw_fn) -> np.ndarray:  # type: ignore[no-untyped-def]
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (width, height), _WHITE)
    draw_fn(ImageDraw.Draw(img))
    return np.asarray(img)


def _title_row(width: int, title: str, step: int | None) -> np.ndarray:
    from deco.data.viz import label_font

    text = "   ".join(t for t in (title, "" if step is None else f"step {step}") if t)
    return _text_row(width, 22, lambda d: d.text((6, 3), text, fill=_INK, font=label_font(14)))


@functools.lru_cache(maxsize=64)
def _stage_row(width: int, stages: tuple[str, ...], reached: tuple[bool, ...], outcome: str) -> np.ndarray:
    """Every stage as a box, green once reached; the outcome at the right (cached: it rarely changes)."""
    from deco.data.viz import label_font

    font, bold = label_font(13), label_font(14)

    def draw(d) -> None:  # type: ignore[no-untyped-def]
        x = 6
        d.text((x, 2), "stages:", fill=_INK, font=font)
        x += d.textlength("stages:", font=font) + 6
        for i, (name, done) in enumerate(zip(stages, reached)):
            text = f"{i + 1} {name}"
            w = d.textlength(text, font=font)
            d.rectangle([x, 0, x + w + 8, 18], fill=_GREEN if done else _BOX_OFF)
            d.text((x + 4, 2), text, fill=_WHITE if done else _INK, font=font)
            x += w + 14
        colour = _GREEN if outcome == "SUCCESS" else _RED if outcome.startswith("FAILED") else _GREY
        w = d.textlength(outcome, font=bold)
        d.text((max(x + 10, width - w - 8), 1), outcome, fill=colour, font=bold)

    row = _text_row(width, 22, draw)
    row.flags.writeable = False
    return row


def _header(width: int, title: str, info: Mapping[str, Any] | None) -> np.ndarray:
    """Title and step on one line; the stages and the outcome on the next (HEADER_HEIGHT px in all)."""
    if info is None:
        return np.concatenate([_title_row(width, title, None), np.full((22, width, 3), 255, np.uint8)])
    stages = tuple(info.get("stages", ()))
    reached = info.get("stages_reached")
    if reached is None:  # a simulator without per-stage conditions: the cumulative stage count
        reached = [int(info.get("stage", 0)) > i for i in range(len(stages))]
    if info.get("success"):
        outcome = "SUCCESS"
    elif info.get("failure"):
        outcome = f"FAILED: {info['failure']}"
    else:
        outcome = "running"
    stage_row = _stage_row(width, stages, tuple(bool(r) for r in reached), outcome)
    return np.concatenate([_title_row(width, title, info.get("step")), stage_row])


@functools.lru_cache(maxsize=16)
def _caption_strip(caption: str, width: int) -> np.ndarray:
    from deco.data.viz import label_font

    strip = _text_row(
        width, _CAPTION, lambda d: d.text((_GAP + 2, 2), caption, fill=_INK, font=label_font(13))
    )
    strip.flags.writeable = False
    return strip


def _captioned(tile: np.ndarray, caption: str, height: int) -> np.ndarray:
    """The tile under its caption, centred vertically in `height` px, with _GAP px of white on each side."""
    h, w = tile.shape[:2]
    out = np.full((_CAPTION + height, w + 2 * _GAP, 3), 255, dtype=np.uint8)
    out[:_CAPTION] = _caption_strip(caption, w + 2 * _GAP)
    top = _CAPTION + (height - h) // 2
    out[top : top + h, _GAP : _GAP + w] = tile
    return out


@functools.lru_cache(maxsize=8)
def _colorbar(width: int, vmax: float) -> np.ndarray:
    from deco.data.viz import tactile_colorbar_image

    bar = tactile_colorbar_image(width, vmax=vmax)
    bar.flags.writeable = False
    return bar


def compose_frame(
    obs: Mapping[str, Any], info: Mapping[str, Any] | None = None, *, title: str = ""
) -> np.ndarray:
    """One uint8 video frame (even height and width) of an observation and the step's `info`.

    Layout: header (title, step, stages, outcome); [left camera | right camera | left hand | right hand],
    captioned; the tactile colour scale under the hands. `info` is the simulator's step info (success,
    stage(s), stages_reached, failure, step); without it the header shows only the title.
    """
    from deco.data.viz import heatmap_cells, tactile_heatmap_image

    views = [(f"{c} camera", np.asarray(obs[image_key(c)])) for c in CAMERAS if image_key(c) in obs]
    h = max((v.shape[0] for _, v in views), default=240)
    rows, cols = heatmap_cells(INSPIRE_HAND)
    k = max(1, h // rows)  # whole pixels per taxel cell, as tall as the views
    hand_size = (h, k * cols)
    hands = [
        # The left hand is the right hand's diagram flipped left-right.
        (f"{s} hand" if s != "left" else "left (mirrored)",
         tactile_heatmap_image(obs[tactile_key(s)], INSPIRE_HAND, hand_size, mirror=s == "left"))
        for s in TACTILE_SENSORS
        if tactile_key(s) in obs
    ]  # fmt: skip
    height = max(im.shape[0] for _, im in views + hands)
    tiles = [_captioned(im, caption, height) for caption, im in views + hands]
    body = np.concatenate(tiles, axis=1)
    width = body.shape[1]
    parts = [_header(width, title, info), body]
    if hands:
        hands_width = sum(t.shape[1] for t in tiles[len(views) :])
        bar = _colorbar(hands_width, float(INSPIRE_HAND.max_raw))
        row = np.full((bar.shape[0], width, 3), 255, dtype=np.uint8)
        row[:, width - hands_width :] = bar
        parts.append(row)
    frame = np.concatenate(parts, axis=0)
    pad_h, pad_w = frame.shape[0] % 2, frame.shape[1] % 2
    if pad_h or pad_w:
        frame = np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), constant_values=255)
    return frame
