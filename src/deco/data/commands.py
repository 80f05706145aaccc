"""`deco stats`, `deco convert`, `deco viz`: the data verbs (heavy imports stay inside the handlers)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("stats", help="compute normalisation statistics of a dataset (JSON)")
    p.add_argument("dataset", type=Path, help="DECO-50-layout or LeRobot dataset root")
    p.add_argument("--out", type=Path, default=None, help="output JSON (default: DATASET/deco_stats.json)")
    p.add_argument("--workers", type=int, default=1, help="processes reading episodes in parallel")
    p.add_argument("--skip-bad", action="store_true", help="skip and report bad episodes instead of failing")
    add_key_arguments(p)
    p.set_defaults(func=_stats)

    p = subparsers.add_parser("convert", help="convert a dataset to LeRobot v3.0 (with tactile features)")
    p.add_argument("src", type=Path, help="DECO-50-layout (or LeRobot) dataset root")
    p.add_argument("dst", type=Path, help="new LeRobot v3.0 dataset root")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument(
        "--video", dest="video", action="store_true", default=True, help="images as mp4 (default)"
    )
    fmt.add_argument("--png", dest="video", action="store_false", help="images as PNG in the data parquet")
    p.add_argument("--codec", choices=("h264", "av1"), default="h264", help="video codec (default h264)")
    p.add_argument("--skip-bad", action="store_true", help="skip and report bad episodes instead of failing")
    p.add_argument("--overwrite", action="store_true", help="replace DST if it exists")
    add_key_arguments(p)
    p.set_defaults(func=_convert)

    p = subparsers.add_parser("viz", help="render one episode (views, tactile heat maps, curves) to mp4")
    p.add_argument("dataset", type=Path, help="dataset folder (DECO-50 layout or LeRobot v3.0/v2.1)")
    p.add_argument("--episode", type=int, required=True, help="episode number (0-based, in dataset order)")
    p.add_argument("--out", type=Path, required=True, help="output .mp4")
    p.add_argument("--stride", type=int, default=1, help="render every STRIDE-th frame (default 1: all)")
    p.add_argument(
        "--max-frames", type=int, default=None, help="stop after this many rendered frames (default: all)"
    )
    p.set_defaults(func=_viz)


def add_key_arguments(p: argparse.ArgumentParser) -> None:
    """--camera-keys / --tactile-keys: which LeRobot features are cameras and tactile sensors."""
    p.add_argument(
        "--camera-keys",
        help="LeRobot features to read as cameras, KEY[=NAME],... (default: observation.images.* and "
        "observation.image)",
    )
    p.add_argument(
        "--tactile-keys",
        help="LeRobot features to read as tactile sensors, KEY[=NAME],... (default: observation.tactile.*, "
        "observation.images.tactile_*, observation.state.tactile*)",
    )


def key_options(args: argparse.Namespace) -> dict[str, str]:
    return {k: v for k in ("camera_keys", "tactile_keys") if (v := getattr(args, k, None))}


def _open(path: Path, skip_bad: bool, args: argparse.Namespace | None = None):  # type: ignore[no-untyped-def]
    from deco.data import DatasetError, open_dataset

    try:
        source = open_dataset(path, skip_bad=skip_bad, **(key_options(args) if args else {}))
    except (DatasetError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return None
    for key, why in source.unused_features.items():
        print(f"note: not reading feature {key}: {why}", file=sys.stderr)
    return source


def _stats(args: argparse.Namespace) -> int:
    from deco.data import DatasetError
    from deco.data.stats import compute_stats, save_stats

    source = _open(args.dataset, args.skip_bad, args)
    if source is None:
        return 2
    try:
        stats = compute_stats(source, workers=args.workers)
    except DatasetError as e:
        print(f"error: {e}\n(pass --skip-bad to skip bad episodes)", file=sys.stderr)
        return 2
    stats["skipped"] = [str(s) for s in source.skipped] + stats["skipped"]
    out = save_stats(stats, args.out or args.dataset / "deco_stats.json")
    print(f"{stats['num_episodes']} episodes, {stats['num_frames']} frames -> {out}")
    for s in stats["skipped"]:
        print(f"skipped {s}")
    return 0


def _convert(args: argparse.Namespace) -> int:
    from deco.data import DatasetError
    from deco.data.convert import convert_to_lerobot

    source = _open(args.src, args.skip_bad, args)
    if source is None:
        return 2
    try:
        dst, skipped = convert_to_lerobot(
            source,
            args.dst,
            video=args.video,
            codec=args.codec,
            skip_bad=args.skip_bad,
            overwrite=args.overwrite,
            progress=lambda i, n: print(f"\rconverted {i}/{n} episodes", end="", file=sys.stderr, flush=True),
        )
    except (DatasetError, FileExistsError) as e:
        print(f"\nerror: {e}", file=sys.stderr)
        return 2
    print(f"\nwrote LeRobot v3.0 dataset {dst}")
    for s in skipped:
        print(f"skipped {s}")
    return 0


def _viz(args: argparse.Namespace) -> int:
    from deco.data import DatasetError
    from deco.data.viz import render_episode_video

    source = _open(args.dataset, False)
    if source is None:
        return 2
    try:
        out = render_episode_video(
            source, args.episode, args.out, stride=args.stride, max_frames=args.max_frames
        )
    except (DatasetError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0
