"""Small synthetic episodes at DECO-50 shapes, for tests and benchmarks (no downloads, no fixtures)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from deco.constants import CAMERAS, INSPIRE_HAND, STATE_DIM, TACTILE_SENSORS


def synthetic_episode(
    num_frames: int, *, height: int = 48, width: int = 64, seed: int = 0, task_index: int = 0
) -> dict[str, Any]:
    """Keyword arguments for `write_episode` (and `LeRobotWriter.add_episode`): smooth moving images that
    codecs compress well, random-walk joints, sparse integer taxels in 0..4095."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    images = {}
    for v, cam in enumerate(CAMERAS):
        frames = np.empty((num_frames, height, width, 3), dtype=np.uint8)
        for f in range(num_frames):
            phase = 0.15 * f + 1.7 * v + seed
            r = 128 + 100 * np.sin(xx / width * 6.0 + phase)
            g = 128 + 100 * np.cos(yy / height * 5.0 - phase)
            b = 128 + 100 * np.sin((xx + yy) / (width + height) * 4.0 + 0.5 * phase)
            frames[f] = np.stack([r, g, b], axis=-1).clip(0, 255).astype(np.uint8)
        images[cam] = frames
    state = np.cumsum(rng.normal(0, 0.02, size=(num_frames, STATE_DIM)), axis=0).astype(np.float32)
    action = (state + rng.normal(0, 0.01, size=state.shape)).astype(np.float32)
    k = INSPIRE_HAND.num_taxels
    tactile = {}
    for s in TACTILE_SENSORS:
        t = np.zeros((num_frames, k), dtype=np.float32)
        mask = rng.random((num_frames, k)) < 0.1
        t[mask] = rng.integers(1, INSPIRE_HAND.max_raw + 1, size=int(mask.sum()))
        tactile[s] = t
    return {"images": images, "state": state, "action": action, "tactile": tactile, "task_index": task_index}


def write_synthetic_deco50(
    root: str | Path,
    lengths: list[int],
    *,
    height: int = 48,
    width: int = 64,
    tasks: list[int] | None = None,
    subtask_folders: bool = False,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Write episodes of the given lengths under root; returns what was written, episode by episode.

    With `subtask_folders`, episode i goes to root/task_<tasks[i]>/episode_<i>.
    """
    from deco.data.deco50 import write_episode

    root = Path(root)
    tasks = tasks or [0] * len(lengths)
    written = []
    for i, (n, task) in enumerate(zip(lengths, tasks)):
        ep = synthetic_episode(n, height=height, width=width, seed=seed + i, task_index=task)
        folder = root / f"task_{task}" if subtask_folders else root
        write_episode(folder / f"episode_{i:06d}", **ep)
        written.append(ep)
    return written


def write_released_deco50(
    root: str | Path,
    lengths: list[int],
    *,
    height: int = 720,
    width: int = 1280,
    tasks: list[int] | None = None,
    compress: bool = True,
    id_width: int = 6,
    json_table: bool = True,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Episodes as DECO-50 is released: `task<t>/data-t<t>-0/episode_<i>.tar.gz` (or `.tar`), each holding
    `episode_<i>/colors/<id>_color_{0,1}.jpg` with `id_width`-digit frame ids and large JPEGs,
    `tactiles/<id>_{left,right}_ee_tactile.npy`, `data.pkl` and (with `json_table`) `data.json` beside it.
    Returns what was written, episode by episode."""
    import json
    import shutil
    import tarfile
    import tempfile

    from deco.data.deco50 import write_episode
    from deco.data.deco50_episodes import COLOR_RE, TACTILE_RE
    from deco.data.deco50_table import make_table

    root = Path(root)
    tasks = tasks or [0] * len(lengths)
    written = []
    with tempfile.TemporaryDirectory(dir=root.parent if root.parent.exists() else None) as tmp:
        for i, (n, task) in enumerate(zip(lengths, tasks)):
            ep = synthetic_episode(n, height=height, width=width, seed=seed + i, task_index=task)
            name = f"episode_{i:04d}"
            d = write_episode(Path(tmp) / name, **ep)
            for sub, pattern in (("colors", COLOR_RE), ("tactiles", TACTILE_RE)):
                for f in sorted((d / sub).iterdir()):
                    m = pattern.match(f.name)
                    assert m is not None
                    f.rename(f.with_name(f"{int(m.group(1)):0{id_width}d}{f.name[len(m.group(1)) :]}"))
            if json_table:
                table = make_table(ep["state"].astype(np.float64), ep["action"].astype(np.float64), task)
                (d / "data.json").write_text(json.dumps(table.to_dict("list"), default=_json_number))
            out = root / f"task{task}" / f"data-t{task}-0" / f"{name}.tar{'.gz' if compress else ''}"
            out.parent.mkdir(parents=True, exist_ok=True)
            with tarfile.open(out, "w:gz" if compress else "w") as tar:
                tar.add(d, arcname=name)
            shutil.rmtree(d)
            written.append(ep)
    return written


def _json_number(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")
