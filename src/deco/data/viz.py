"""Looking at episodes: tactile pads drawn as heat maps on a hand diagram, and `deco viz` videos."""

from __future__ import annotations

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


def _colormap(name: str) -> np.ndarray:
    import matplotlib

    return (matplotlib.colormaps[name](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)


def tactile_heatmap_image(
    taxels: np.ndarray,
    layout: PadLayout = INSPIRE_HAND,
    size: tuple[int, int] = (256, 256),
    *,
    vmax: float | None = None,
    mirror: bool = False,
    cmap: str = "inferno",
) -> np.ndarray:
    """uint8 [H,W,3] image of one hand's taxels: each pad a grid of cells coloured by value / vmax
    (default: the sensor's largest raw reading), on a dark background, laid out as a hand.
    `mirror` flips left-right (e.g. to draw a left hand)."""
    taxels = np.asarray(taxels, dtype=np.float32).reshape(-1)
    if taxels.size != layout.num_taxels:
        raise ValueError(f"layout {layout.name!r} has {layout.num_taxels} taxels, got {taxels.size}")
    pos = _inspire_positions(layout) or _grid_positions(layout)
    rows = max(r + p.rows for p, (r, _) in ((p, pos[p.name]) for p in layout.pads))
    cols = max(c + p.cols for p, (_, c) in ((p, pos[p.name]) for p in layout.pads))
    canvas = np.full((rows + 2, cols + 2), -1.0, dtype=np.float32)  # -1: background
    scale = float(vmax if vmax is not None else layout.max_raw)
    for pad, off in zip(layout.pads, layout.offsets):
        r, c = pos[pad.name]
        values = taxels[off : off + pad.size].reshape(pad.rows, pad.cols)
        canvas[r + 1 : r + 1 + pad.rows, c + 1 : c + 1 + pad.cols] = np.clip(
            values / max(scale, 1e-8), 0.0, 1.0
        )
    if mirror:
        canvas = canvas[:, ::-1]
    lut = _colormap(cmap)
    img = lut[(np.clip(canvas, 0, 1) * 255).astype(np.int64)]
    img[canvas < 0] = (24, 24, 28)
    # nearest-neighbour upscale to fit `size`, keeping square cells, centred
    h, w = size
    k = max(1, min(h // canvas.shape[0], w // canvas.shape[1]))
    big = img.repeat(k, axis=0).repeat(k, axis=1)
    out = np.full((h, w, 3), (24, 24, 28), dtype=np.uint8)
    bh, bw = min(h, big.shape[0]), min(w, big.shape[1])
    top, left = (h - bh) // 2, (w - bw) // 2
    out[top : top + bh, left : left + bw] = big[:bh, :bw]
    return out


def render_episode_video(
    source,  # type: ignore[no-untyped-def]
    episode: int,
    out: str | Path,
    *,
    stride: int = 1,
    max_frames: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """An mp4 of one episode: both camera views, each hand's taxels on the hand diagram, and the state
    and action curves with a cursor at the current frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from deco.constants import ACTION, OBS_STATE
    from deco.data.video import VideoEncoder

    if not 0 <= episode < source.num_episodes:
        raise ValueError(f"episode {episode} out of range: the dataset has {source.num_episodes} episodes")
    arrays = source.episode_arrays(episode)
    n = source.episode_lengths[episode]
    frames = list(range(0, n, max(1, stride)))[:max_frames]
    cams, sensors = source.cameras, source.tactile_sensors
    ncols = max(len(cams), len(sensors), 1)
    fig = plt.figure(figsize=(4 * ncols, 8), dpi=80)
    grid = fig.add_gridspec(3, ncols, height_ratios=[3, 3, 2])
    cam_axes = [fig.add_subplot(grid[0, i]) for i in range(len(cams))]
    tac_axes = [fig.add_subplot(grid[1, i]) for i in range(len(sensors))]
    curve_ax = fig.add_subplot(grid[2, :])
    t = np.arange(n) / source.fps
    curve_ax.plot(t, arrays[OBS_STATE], lw=0.8, alpha=0.6)
    curve_ax.set_prop_cycle(None)
    curve_ax.plot(t, arrays[ACTION], lw=0.8, ls="--", alpha=0.6)
    curve_ax.set_xlabel("time [s] (solid: state, dashed: action)")
    cursor = curve_ax.axvline(0.0, color="k", lw=1)
    first = source.read_images(episode, 0)
    cam_im = []
    for ax, cam in zip(cam_axes, cams):
        cam_im.append(ax.imshow(first[cam]))
        ax.set_title(f"camera {cam}")
        ax.axis("off")
    tac_im = []
    for ax, s in zip(tac_axes, sensors):
        key = tactile_key(s)
        layout = INSPIRE_HAND if source.taxels[s] == INSPIRE_HAND.num_taxels else None
        tac_im.append((ax.imshow(np.zeros((8, 8, 3), np.uint8)), key, layout, s == "left"))
        ax.set_title(f"tactile {s}")
        ax.axis("off")
    vmax = {key: max(float(arrays[key].max()), 1.0) for _, key, _, _ in tac_im}
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    out = Path(out)
    encoder = None
    try:
        for i, f in enumerate(frames):
            images = source.read_images(episode, f) if f else first
            for im, cam in zip(cam_im, cams):
                im.set_data(images[cam])
            for im, key, layout, mirror in tac_im:
                if layout is not None:
                    im.set_data(
                        tactile_heatmap_image(
                            arrays[key][f], layout, (256, 256), vmax=vmax[key], mirror=mirror
                        )
                    )
                else:
                    im.set_data(np.repeat(arrays[key][f][None, :, None] / vmax[key], 3, axis=2).clip(0, 1))
            cursor.set_xdata([t[f], t[f]])
            fig.suptitle(
                f"{source.episode_names[episode]}  frame {f}/{n - 1}  task {int(arrays['task_index'][f])}"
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
