"""Data loading throughput: samples/s of one worker process, per layout, against the reference pattern.

Builds a small dataset at DECO-50 shapes in a temporary folder (two 480x640 JPEG views per frame, 2x1062
taxels, 28-D state/action, episodes of 450 frames; DECO-50 averages ~600), converts it to LeRobot v3 (H.264 mp4),
and times `ChunkDataset` items (letterbox to 256x256, chunk 32) in random order in this one process (=
one DataLoader worker). For comparison it times the reference's pattern on the same files: unpickle the
episode's whole table for every sample (DECO-50 / SIM loaders) and letterbox full-size decodes with PIL
(the letterbox `deco` had before its PyTorch kernel and its simplejpeg decode), or open a new video decoder for every
frame and camera (RoboTwin loader), and the LeRobot reader as it was before frames were fitted to the
model's input while FFmpeg converts them (full-size RGB, then PIL's letterbox). It also times the same
episodes as DECO-50 is released, one `.tar.gz` (and one `.tar`) per episode read in place, against the
extracted folders.

    python benchmarks/dataloader.py [--frames 450] [--episodes 2] [--samples 200]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from deco.constants import CAMERAS, INSPIRE_HAND, STATE_DIM, TACTILE_SENSORS
from deco.data import ChunkDataset, open_dataset
from deco.data.convert import convert_to_lerobot
from deco.data.deco50 import color_path, tactile_path
from deco.data.deco50_table import TABLE_FILE, make_table
from deco.data.transforms import fitted_size, letterbox, pad_letterbox

H, W = 480, 640
SIZE = (256, 256)
CHUNK = 32


class CameraLike:
    """Smooth scene drifting over time plus sensor-like noise, so JPEG and H.264 files have realistic
    sizes (about 70 KiB per JPEG view)."""

    def __init__(self, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        yy, xx = np.mgrid[0 : H + 64, 0 : W + 64].astype(np.float32)
        self.scenes = [
            np.stack(
                [
                    128 + 90 * np.sin(xx / 90 + v),
                    128 + 90 * np.cos(yy / 70 - v),
                    128 + 60 * np.sin((xx + yy) / 150),
                ],
                -1,
            )
            for v in range(len(CAMERAS))
        ]
        self.noise = [rng.normal(0, 6, (H, W, 3)).astype(np.float32) for _ in range(7)]

    def __call__(self, f: int, view: int) -> np.ndarray:
        dy, dx = (f // 3) % 64, f % 64
        crop = self.scenes[view][dy : dy + H, dx : dx + W]
        return (crop + self.noise[(f + view) % 7]).clip(0, 255).astype(np.uint8)


def write_deco50(root: Path, episodes: int, frames: int) -> None:
    from PIL import Image

    rng = np.random.default_rng(0)
    camera = CameraLike()
    for e in range(episodes):
        d = root / f"episode_{e:06d}"
        (d / "colors").mkdir(parents=True)
        (d / "tactiles").mkdir()
        for f in range(frames):
            for v, _ in enumerate(CAMERAS):
                Image.fromarray(camera(f + 1000 * e, v)).save(color_path(d, f, v), quality=90)
            for s in TACTILE_SENSORS:
                t = np.where(
                    rng.random(INSPIRE_HAND.num_taxels) < 0.1,
                    rng.integers(0, 4096, INSPIRE_HAND.num_taxels),
                    0,
                )
                np.save(tactile_path(d, f, s), t.astype(np.float32))
        state = np.cumsum(rng.normal(0, 0.01, (frames, STATE_DIM)), 0)
        make_table(state, state + 0.01, 0).to_pickle(d / TABLE_FILE)


def time_items(get, n_items: int, n_total: int, seed: int = 0) -> float:
    order = np.random.default_rng(seed).permutation(n_total)[:n_items]
    get(int(order[0]))  # warm up (opens files)
    t = time.perf_counter()
    for i in order:
        get(int(i))
    return n_items / (time.perf_counter() - t)


def reference_deco50_item(ep_dirs: list[Path], lengths: list[int], index: int) -> dict:
    """The reference's per-sample work: re-read the episode table, then the frame's files."""
    import pandas as pd
    from PIL import Image

    ep = int(np.searchsorted(np.cumsum(lengths), index, side="right"))
    frame = index - int(np.concatenate([[0], np.cumsum(lengths)])[ep])
    d = ep_dirs[ep]
    table = pd.read_pickle(d / TABLE_FILE)
    rows = table.iloc[frame : frame + CHUNK]
    action = np.asarray(
        [np.concatenate([r.left_action, r.right_action, r.head_action]) for r in rows.itertuples()]
    )
    obs = np.concatenate(
        [table.left_obs.iloc[frame], table.right_obs.iloc[frame], table.head_obs.iloc[frame]]
    )
    images = [pil_letterbox(Image.open(color_path(d, frame, v)).convert("RGB"), SIZE) for v in range(2)]
    tac = [np.load(tactile_path(d, frame, s)) for s in TACTILE_SENSORS]
    return {"action": action, "obs": obs, "images": images, "tactile": tac}


def pil_letterbox(image, size: tuple[int, int]) -> np.ndarray:  # type: ignore[no-untyped-def]
    """A letterbox as image code usually writes it, and as `deco.data.transforms` did before its PyTorch
    kernel: PIL's BILINEAR resize of the full decode, centred on a grey canvas."""
    from PIL import Image

    w, h = image.size
    nh, nw = fitted_size(h, w, size)
    return pad_letterbox(np.array(image.resize((nw, nh), Image.BILINEAR)), size)


def reference_video_item(src, index: int, lengths: list[int]) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """RoboTwin's pattern: a new decoder for every frame and camera, then seek."""
    from deco.data.video import VideoDecoder

    ep = int(np.searchsorted(np.cumsum(lengths), index, side="right"))
    frame = index - int(np.concatenate([[0], np.cumsum(lengths)])[ep])
    e = src._episodes[ep]
    out = []
    for cam in src.cameras:
        path, t0 = e.videos[src._camera_key[cam]]
        dec = VideoDecoder(path)
        out.append(letterbox(dec.frame_at(t0 + frame / src.fps), SIZE))
        dec.close()
    return out


class FullSizeFrames:
    """A LeRobot source as it read before the fit reached the decoder: every frame converted to RGB at
    full size, then letterboxed by `ChunkDataset` (PIL)."""

    def __init__(self, source: object) -> None:
        self._source = source

    def __getattr__(self, name: str) -> object:
        return getattr(self._source, name)

    def read_images(self, ep: int, frame: int, **_: object) -> dict[str, np.ndarray]:
        return self._source.read_images(ep, frame)  # type: ignore[attr-defined]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--frames", type=int, default=450, help="frames per episode (DECO-50: ~600)")
    parser.add_argument("--samples", type=int, default=200, help="random samples timed per case")
    parser.add_argument("--dir", type=Path, default=None, help="reuse/keep the generated data here")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    tmp = None
    base = args.dir
    if base is None:
        tmp = tempfile.TemporaryDirectory(prefix="deco_bench_")
        base = Path(tmp.name)
    d50_root, lr_root = base / "deco50", base / "lerobot"
    t = time.perf_counter()
    if not d50_root.exists():
        write_deco50(d50_root, args.episodes, args.frames)
    if not lr_root.exists():
        convert_to_lerobot(d50_root, lr_root)
    print(
        f"data: {args.episodes} episodes x {args.frames} frames, 2 views {H}x{W}, 2x1062 taxels "
        f"(built in {time.perf_counter() - t:.1f} s)"
    )
    jpeg_kb = np.mean([p.stat().st_size for p in (d50_root / "episode_000000" / "colors").iterdir()]) / 1024
    mp4_mb = sum(p.stat().st_size for p in lr_root.rglob("*.mp4")) / 1024**2
    print(f"       JPEG {jpeg_kb:.0f} KiB per view-frame; LeRobot mp4 {mp4_mb:.1f} MiB in total")
    print(f"samples/s in one worker process (random order, letterbox to {SIZE[0]}x{SIZE[1]}, chunk {CHUNK}):")

    results = {}
    d50 = open_dataset(d50_root)
    eps = list(range(d50.num_episodes))
    ds = ChunkDataset(d50, eps, CHUNK, image_size=SIZE)
    results["DECO-50 layout, ChunkDataset"] = time_items(ds.__getitem__, args.samples, len(ds))
    ds_aug = ChunkDataset(d50, eps, CHUNK, image_size=SIZE, augment=True)
    results["DECO-50 layout, ChunkDataset + augmentation"] = time_items(
        ds_aug.__getitem__, args.samples, len(ds)
    )
    dirs = [d50.episode_dir(e) for e in eps]
    results["DECO-50 layout, reference pattern (table per sample)"] = time_items(
        lambda i: reference_deco50_item(dirs, d50.episode_lengths, i), args.samples, len(ds)
    )
    for suffix in (".tar.gz", ".tar"):  # DECO-50 as released: one archive per episode, read in place
        root = base / f"archives{suffix.replace('.', '_')}"
        os.environ["DECO_CACHE_DIR"] = str(base / "index-cache")
        if not root.exists():
            _archive_episodes(dirs, root, suffix)
        t = time.perf_counter()
        arch = open_dataset(root)  # the first open builds the archive index (one pass per archive)
        built = time.perf_counter() - t
        t = time.perf_counter()
        arch = open_dataset(root)
        cached = time.perf_counter() - t
        print(f"       {suffix}: index built in {built:.2f} s, opened from the index cache in {cached:.2f} s")
        ds_arch = ChunkDataset(arch, eps, CHUNK, image_size=SIZE)
        results[f"DECO-50 as released ({suffix} per episode), ChunkDataset"] = time_items(
            ds_arch.__getitem__, args.samples, len(ds_arch)
        )
    lr = open_dataset(lr_root)
    ds_lr = ChunkDataset(lr, eps, CHUNK, image_size=SIZE)
    results["LeRobot v3 (H.264), ChunkDataset, random order"] = time_items(
        ds_lr.__getitem__, args.samples, len(ds_lr)
    )
    results["LeRobot v3 (H.264), ChunkDataset, sequential"] = args.samples / _sequential(ds_lr, args.samples)
    ds_full = ChunkDataset(FullSizeFrames(lr), eps, CHUNK, image_size=SIZE)
    results["LeRobot v3 (H.264), full-size RGB then letterbox, random order"] = time_items(
        ds_full.__getitem__, args.samples, len(ds_full)
    )
    results["LeRobot v3 (H.264), reference pattern (decoder per frame)"] = time_items(
        lambda i: reference_video_item(lr, i, lr.episode_lengths), args.samples // 3, len(ds_lr)
    )
    for name, value in results.items():
        print(f"  {name:<62s} {value:8.1f}")
    ref = results["DECO-50 layout, reference pattern (table per sample)"]
    print(
        f"speed-up over the reference pattern, DECO-50 layout: {results['DECO-50 layout, ChunkDataset'] / ref:.1f}x"
    )
    vref = results["LeRobot v3 (H.264), reference pattern (decoder per frame)"]
    lr_random = results["LeRobot v3 (H.264), ChunkDataset, random order"]
    print(f"speed-up over the reference pattern, LeRobot video:  {lr_random / vref:.1f}x")
    full = results["LeRobot v3 (H.264), full-size RGB then letterbox, random order"]
    print(f"fitting frames in the decoder, LeRobot random order: {lr_random / full:.2f}x")
    if tmp is not None:
        tmp.cleanup()


def _archive_episodes(dirs: list[Path], root: Path, suffix: str) -> None:
    import tarfile

    root.mkdir(parents=True)
    for d in dirs:
        with tarfile.open(root / f"{d.name}{suffix}", "w:gz" if suffix == ".tar.gz" else "w") as tar:
            tar.add(d, arcname=d.name)


def _sequential(ds: ChunkDataset, n: int) -> float:
    ds[0]
    t = time.perf_counter()
    for i in range(n):
        ds[i]
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
