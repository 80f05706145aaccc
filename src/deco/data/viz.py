"""Looking at episodes: tactile pads drawn as heat maps on a hand diagram, and `deco viz` videos."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np

from deco.constants import INSPIRE_HAND, PadLayout, tactile_key

_CELL_GAP = 1  # empty cells between pads


def _inspire_positions(layout: PadLayout) -> dict[str, tuple[int, int]] | None:
    """(row, col) of each pad's top-left corner, in taxel cells: four fingers side by side (tip, top,
    palm pad from the top down), the palm below them, the thumb on the right. None for other layouts."""
    names = {p.name for p in layout.pads}
    fingers = ("little", "ring", "middle", "index")
    needed = {f"{f}_{part}" for f in fingers for part in ("tip", "top", "palm")}
    needed |= {"thumb_tip", "thumb_top", "thumb_middle", "thumb_palm", "palm"}
    if not needed <= names:
        return None
    pads = {p.name: p for p in layout.pads}
    pos: dict[str, tuple[int, int]] = {}
    width = max(pads[f"{f}_top"].cols for f in fingers)
    bottom = 0
    for i, f in enumerate(fingers):
        col = i * (width + 2)
        row = 0
        for part in ("tip", "top", "palm"):
            pad = pads[f"{f}_{part}"]
            pos[pad.name] = (row, col + (width - pad.cols) // 2)
            row += pad.rows + _CELL_GAP
        bottom = max(bottom, row)
    span = 4 * (width + 2) - 2
    pos["palm"] = (bottom + _CELL_GAP, (span - pads["palm"].cols) // 2)
    col = span + 3
    row = bottom // 3
    for part in ("tip", "top", "middle", "palm"):
        pad = pads[f"thumb_{part}"]
        pos[pad.name] = (row, col + (width - pad.cols) // 2)
        row += pad.rows + _CELL_GAP
    return pos


def _grid_positions(layout: PadLayout) -> dict[str, tuple[int, int]]:
    """Any layout: pads left to right, wrapping into rows about as wide as they are tall."""
    total = sum(p.rows * p.cols for p in layout.pads)
    limit = max(int(np.sqrt(total) * 1.5), max(p.cols for p in layout.pads))
    pos, row, col, tallest = {}, 0, 0, 0
    for p in layout.pads:
        if col and col + p.cols > limit:
            row, col, tallest = row + tallest + _CELL_GAP, 0, 0
        pos[p.name] = (row, col)
        col += p.cols + _CELL_GAP
        tallest = max(tallest, p.rows)
    return pos


# The colour scale of every tactile picture: untouched taxels pale yellow, harder presses orange to dark
# red, on a mid-grey background, so that the hand's pads are visible before anything touches them.
# Colour = cmap((value / vmax) ** TACTILE_GAMMA): the cube root spreads the light touches that are most
# of what a hand feels (a lid press reads a few hundred of the 4095 raw units) over half the scale.
TACTILE_CMAP = "YlOrRd"
TACTILE_GAMMA = 1 / 3
BACKGROUND = (92, 92, 100)


@functools.lru_cache(maxsize=8)
def _colormap(name: str) -> np.ndarray:
    import matplotlib

    lut = (matplotlib.colormaps[name](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)
    lut.flags.writeable = False  # shared by every call
    return lut


def _layout_positions(layout: PadLayout) -> tuple[dict[str, tuple[int, int]], int, int]:
    pos = _inspire_positions(layout) or _grid_positions(layout)
    rows = max(pos[p.name][0] + p.rows for p in layout.pads) + 2  # one cell of margin around
    cols = max(pos[p.name][1] + p.cols for p in layout.pads) + 2
    return pos, rows, cols


def heatmap_cells(layout: PadLayout = INSPIRE_HAND) -> tuple[int, int]:
    """(rows, cols) of taxel cells in the hand diagram, margin included: size a tile to a multiple."""
    _, rows, cols = _layout_positions(layout)
    return rows, cols


def tactile_heatmap_image(
    taxels: np.ndarray,
    layout: PadLayout = INSPIRE_HAND,
    size: tuple[int, int] = (256, 256),
    *,
    vmax: float | None = None,
    mirror: bool = False,
    cmap: str = TACTILE_CMAP,
    gamma: float = TACTILE_GAMMA,
) -> np.ndarray:
    """uint8 [H,W,3] image of one hand's taxels laid out as a hand (fingers up, thumb at the side): each
    pad a grid of cells coloured by cmap((value / vmax) ** gamma), vmax defaulting to the sensor's raw
    maximum (4095 for the Inspire hand), on a grey background. `mirror` flips left-right (a left hand)."""
    taxels = np.asarray(taxels, dtype=np.float32).reshape(-1)
    if taxels.size != layout.num_taxels:
        raise ValueError(f"layout {layout.name!r} has {layout.num_taxels} taxels, got {taxels.size}")
    pos, rows, cols = _layout_positions(layout)
    canvas = np.full((rows, cols), -1.0, dtype=np.float32)  # -1: background
    scale = float(vmax if vmax is not None else layout.max_raw)
    for pad, off in zip(layout.pads, layout.offsets):
        r, c = pos[pad.name]
        values = taxels[off : off + pad.size].reshape(pad.rows, pad.cols)
        canvas[r + 1 : r + 1 + pad.rows, c + 1 : c + 1 + pad.cols] = (
            np.clip(values / max(scale, 1e-8), 0.0, 1.0) ** gamma
        )
    if mirror:
        canvas = canvas[:, ::-1]
    lut = _colormap(cmap)
    img = lut[(np.clip(canvas, 0, 1) * 255).astype(np.int64)]
    img[canvas < 0] = BACKGROUND
    # nearest-neighbour upscale to fit `size`, keeping square cells, centred
    h, w = size
    k = max(1, min(h // canvas.shape[0], w // canvas.shape[1]))
    big = img.repeat(k, axis=0).repeat(k, axis=1)
    out = np.full((h, w, 3), BACKGROUND, dtype=np.uint8)
    bh, bw = min(h, big.shape[0]), min(w, big.shape[1])
    top, left = (h - bh) // 2, (w - bw) // 2
    out[top : top + bh, left : left + bw] = big[:bh, :bw]
    return out


@functools.lru_cache(maxsize=8)
def label_font(size: int = 13):  # type: ignore[no-untyped-def]
    """Pillow's bundled scalable font (no system fonts needed)."""
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def colorbar_ticks(vmax: float, gamma: float = TACTILE_GAMMA, n: int = 5) -> list[tuple[float, float]]:
    """(raw value, position in [0, 1] along the colour bar) of `n` round ticks from 0 to vmax."""
    ticks = []
    for f in np.linspace(0.0, 1.0, n):
        raw = vmax * f ** (1.0 / gamma)
        if 0 < f < 1:  # round to two significant digits; the ends stay exact
            raw = float(f"{raw:.2g}")
        ticks.append((raw, (raw / vmax) ** gamma if vmax > 0 else 0.0))
    return ticks


def tactile_colorbar_image(
    width: int,
    *,
    vmax: float,
    gamma: float = TACTILE_GAMMA,
    cmap: str = TACTILE_CMAP,
    label: str | None = None,
    background: tuple[int, int, int] = (255, 255, 255),
) -> np.ndarray:
    """uint8 [H, width, 3]: the tactile colour scale as a horizontal bar with raw-value ticks and a label."""
    from PIL import Image, ImageDraw

    font = label_font(12)
    bar_h, pad = 10, 8
    height = bar_h + 2 * 16 + 4
    img = Image.new("RGB", (width, height), background)
    draw = ImageDraw.Draw(img)
    x0, x1 = pad, width - pad
    if label is None:  # the longest wording that fits the bar
        root = {0.5: "square-root", 1 / 3: "cube-root", 1.0: "linear"}.get(gamma, f"power {gamma:.2g}")
        long, short = f"taxel reading, raw units ({root} colour scale)", f"taxels, raw units ({root})"
        label = long if draw.textlength(long, font=font) <= x1 - x0 else short
    lut = _colormap(cmap)
    ramp = lut[np.linspace(0, 255, max(1, x1 - x0)).astype(np.int64)][None].repeat(bar_h, axis=0)
    img.paste(Image.fromarray(ramp), (x0, 16))
    draw.text((x0, 1), label, fill=(0, 0, 0), font=font)
    for raw, at in colorbar_ticks(vmax, gamma):
        x = x0 + at * (x1 - x0 - 1)
        draw.line([(x, 16 + bar_h), (x, 16 + bar_h + 3)], fill=(0, 0, 0))
        text = f"{raw:.0f}"
        w = draw.textlength(text, font=font)
        draw.text((min(max(x - w / 2, 0), width - w), 16 + bar_h + 4), text, fill=(0, 0, 0), font=font)
    return np.asarray(img)


def _curve_groups(dim: int) -> list[tuple[str, slice]]:
    """Panels of the state/action curves: the DECO-50 body parts for 28-D vectors, else one panel."""
    from deco.constants import (
        HEAD_SLICE,
        LEFT_ARM_SLICE,
        LEFT_HAND_SLICE,
        RIGHT_ARM_SLICE,
        RIGHT_HAND_SLICE,
        STATE_DIM,
    )

    if dim != STATE_DIM:
        return [(f"state / action ({dim} dims)", slice(0, dim))]
    return [
        ("left arm (7 joints, rad)", LEFT_ARM_SLICE),
        ("left hand (6 actuators)", LEFT_HAND_SLICE),
        ("right arm (7 joints, rad)", RIGHT_ARM_SLICE),
        ("right hand (6 actuators)", RIGHT_HAND_SLICE),
        ("head (yaw, pitch, rad)", HEAD_SLICE),
    ]


def task_label(source, task_index: int) -> str:  # type: ignore[no-untyped-def]
    """The task's name from the dataset ("lid_press (task 1)"), or "task N" when it has no name."""
    names = list(getattr(source, "task_names", []) or [])
    if 0 <= task_index < len(names) and names[task_index]:
        return f"{names[task_index]} (task {task_index})"
    return f"task {task_index}"


def render_episode_video(
    source,  # type: ignore[no-untyped-def]
    episode: int,
    out: str | Path,
    *,
    stride: int = 1,
    max_frames: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """An mp4 of one episode: both camera views, each hand's taxels on the hand diagram with the colour
    scale, and the state (solid) and action (dashed) curves, one panel per body part, with a cursor at the
    current frame. The title names the episode, the task and the frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import PowerNorm
    from matplotlib.lines import Line2D

    from deco.constants import ACTION, OBS_STATE
    from deco.data.video import VideoEncoder

    if not 0 <= episode < source.num_episodes:
        raise ValueError(f"episode {episode} out of range: the dataset has {source.num_episodes} episodes")
    arrays = source.episode_arrays(episode)
    n = source.episode_lengths[episode]
    frames = list(range(0, n, max(1, stride)))[:max_frames]
    cams, sensors = source.cameras, source.tactile_sensors
    groups = _curve_groups(arrays[OBS_STATE].shape[1])
    n_tiles = len(cams) + len(sensors)
    fig = plt.figure(figsize=(3.6 * max(n_tiles, len(groups), 1), 7.2), dpi=80)
    grid = fig.add_gridspec(2, 1, height_ratios=[3, 2], hspace=0.3)
    top = grid[0].subgridspec(1, max(n_tiles, 1))
    bottom = grid[1].subgridspec(1, len(groups), wspace=0.3)
    tile_axes = [fig.add_subplot(top[0, i]) for i in range(n_tiles)]
    curve_axes = [fig.add_subplot(bottom[0, g]) for g in range(len(groups))]
    t = np.arange(n) / source.fps
    cursors = []
    for ax, (name, sl) in zip(curve_axes, groups):
        ax.plot(t, arrays[OBS_STATE][:, sl], lw=1.0)
        ax.set_prop_cycle(None)
        ax.plot(t, arrays[ACTION][:, sl], lw=1.0, ls="--")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("time [s]", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
        cursors.append(ax.axvline(0.0, color="k", lw=1))
    style = [Line2D([], [], color="0.3", lw=1.0), Line2D([], [], color="0.3", lw=1.0, ls="--")]
    curve_axes[0].legend(style, ["state", "action"], fontsize=8, loc="best", framealpha=0.8)
    first = source.read_images(episode, 0)
    cam_im = []
    for ax, cam in zip(tile_axes, cams):
        cam_im.append(ax.imshow(first[cam]))
        ax.set_title(f"{cam} camera", fontsize=10)
        ax.axis("off")
    rows, cols = heatmap_cells(INSPIRE_HAND)
    tac_im = []
    for ax, s in zip(tile_axes[len(cams) :], sensors):
        key = tactile_key(s)
        layout = INSPIRE_HAND if source.taxels[s] == INSPIRE_HAND.num_taxels else None
        blank = np.zeros((6 * rows, 6 * cols, 3) if layout else (8, 8, 3), np.uint8)
        tac_im.append((ax.imshow(blank), key, layout, s == "left"))
        ax.set_title(f"{s} hand, taxels" + (" (mirrored)" if s == "left" else ""), fontsize=10)
        ax.axis("off")
    # One fixed scale for every frame: the sensor's raw range (4095 for the Inspire hand).
    vmax = {
        key: float(layout.max_raw if layout else max(arrays[key].max(), 1.0)) for _, key, layout, _ in tac_im
    }
    if tac_im:
        norm = PowerNorm(TACTILE_GAMMA, vmin=0.0, vmax=max(vmax.values()))
        bar = fig.colorbar(
            ScalarMappable(norm=norm, cmap=TACTILE_CMAP),
            ax=tile_axes[len(cams) :],
            orientation="horizontal",
            fraction=0.06,
            pad=0.02,
            aspect=40,
        )
        bar.set_ticks([raw for raw, _ in colorbar_ticks(norm.vmax)])
        bar.set_label("taxel reading, raw units (cube-root colour scale)", fontsize=9)
        bar.ax.tick_params(labelsize=8)
    out = Path(out)
    encoder = None
    try:
        for i, f in enumerate(frames):
            images = source.read_images(episode, f) if f else first
            for im, cam in zip(cam_im, cams):
                im.set_data(images[cam])
            for im, key, layout, mirror in tac_im:
                if layout is not None:
                    size = (6 * rows, 6 * cols)
                    im.set_data(
                        tactile_heatmap_image(arrays[key][f], layout, size, vmax=vmax[key], mirror=mirror)
                    )
                else:
                    im.set_data(np.repeat(arrays[key][f][None, :, None] / vmax[key], 3, axis=2).clip(0, 1))
            for cursor in cursors:
                cursor.set_xdata([t[f], t[f]])
            task = task_label(source, int(arrays["task_index"][f]))
            fig.suptitle(
                f"{source.episode_names[episode]}   {task}   frame {f}/{n - 1} ({t[f]:.2f} s)", fontsize=12
            )
            fig.canvas.draw()
            rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
            h, w = rgb.shape[0] // 2 * 2, rgb.shape[1] // 2 * 2
            if encoder is None:
                encoder = VideoEncoder(out, fps=source.fps / max(1, stride), width=w, height=h, gop=30)
            encoder.add(np.ascontiguousarray(rgb[:h, :w]))
            if progress is not None:
                progress(i + 1, len(frames))
    finally:
        if encoder is not None:
            encoder.close()
        plt.close(fig)
    return out
