"""Dataset statistics for normalisation, in the format `deco.data.normalize` reads.

    {"observation.state": {"mean", "std", "min", "max", "q01", "q99": [S], "count": N},
     "action": {... [A] ...},
     "observation.tactile.<s>": {"max": float, "min": float, "count": N},
     "action.relative": {... [A] ..., "horizon": T},   (with relative_horizon=T: see below)
     "num_episodes": E, "num_frames": N, "task_names": [...], "task_indices": [...], "skipped": [...]}

"action.relative" is over every pair of a frame t and an action t + k of its chunk (0 <= k < T, inside the
episode): action[t + k] - state[t], what a policy with action_frame="state" predicts. std is the population standard deviation. Quantiles are exact (numpy's linear interpolation over all
frames): state and action are small enough to hold (28 floats each per frame), and taxels need only
their extremes, which stream.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from deco.constants import ACTION, ACTION_RELATIVE, OBS_STATE, tactile_key
from deco.data.errors import DatasetError
from deco.data.source import EpisodeSource

_SOURCE: EpisodeSource | None = None  # the source a stats worker process reads (set by fork)


def _episode_summary(ep: int, source: EpisodeSource | None = None) -> tuple[int, dict[str, Any] | str]:
    src = source if source is not None else _SOURCE
    assert src is not None
    try:
        arrays = src.episode_arrays(ep)
    except DatasetError as err:
        if not src.skip_bad:
            raise
        return ep, str(err)
    out: dict[str, Any] = {OBS_STATE: arrays[OBS_STATE], ACTION: arrays[ACTION]}
    for s in src.tactile_sensors:
        t = arrays[tactile_key(s)]
        out[tactile_key(s)] = (float(t.max()), float(t.min()))
    return ep, out


def _vector_stats(x: np.ndarray) -> dict[str, Any]:
    x64 = x.astype(np.float64)
    return {
        "mean": x64.mean(0).tolist(),
        "std": x64.std(0).tolist(),
        "min": x64.min(0).tolist(),
        "max": x64.max(0).tolist(),
        "q01": np.quantile(x64, 0.01, axis=0).tolist(),
        "q99": np.quantile(x64, 0.99, axis=0).tolist(),
        "count": int(len(x)),
    }


def relative_actions(state: np.ndarray, action: np.ndarray, horizon: int) -> np.ndarray:
    """[sum over t of min(horizon, N - t), A]: action[t + k] - state[t] for every frame t and 0 <= k < horizon
    inside the episode."""
    n = len(state)
    return np.concatenate([action[t : t + horizon] - state[t] for t in range(n)]) if n else action[:0]


def compute_stats(
    source: EpisodeSource,
    *,
    episodes: Sequence[int] | None = None,
    workers: int = 1,
    relative_horizon: int | None = None,
) -> dict[str, Any]:
    """Statistics over `episodes` (default: all) of `source`, reading episodes in `workers` processes;
    with `relative_horizon` T also those of the actions relative to the chunk's starting state.

    With `source.skip_bad`, episodes that fail to load are left out and listed under "skipped".
    """
    global _SOURCE
    eps = list(range(source.num_episodes)) if episodes is None else [int(e) for e in episodes]
    if not eps:
        raise ValueError("no episodes to compute statistics over")
    if workers > 1 and len(eps) > 1:
        _SOURCE = source
        try:
            with ProcessPoolExecutor(min(workers, len(eps)), mp_context=get_context("fork")) as pool:
                results = list(pool.map(_episode_summary, eps, chunksize=max(1, len(eps) // (8 * workers))))
        finally:
            _SOURCE = None
    else:
        results = [_episode_summary(ep, source) for ep in eps]
    good = [(ep, r) for ep, r in results if not isinstance(r, str)]
    skipped = [f"{source.episode_names[ep]}: {r}" for ep, r in results if isinstance(r, str)]
    if not good:
        raise DatasetError(f"every episode failed to load ({len(skipped)} skipped)", path=source.root)
    stats: dict[str, Any] = {}
    for key in (OBS_STATE, ACTION):
        stats[key] = _vector_stats(np.concatenate([r[key] for _, r in good]))  # type: ignore[index]
    if relative_horizon is not None:
        if relative_horizon < 1:
            raise ValueError(f"relative_horizon must be >= 1, got {relative_horizon}")
        if source.state_dim != source.action_dim:
            raise ValueError(
                f"relative actions need state and action of one size, the dataset has {source.state_dim} "
                f"and {source.action_dim}"
            )
        rel = [relative_actions(r[OBS_STATE], r[ACTION], relative_horizon) for _, r in good]  # type: ignore[index]
        stats[ACTION_RELATIVE] = {**_vector_stats(np.concatenate(rel)), "horizon": int(relative_horizon)}
    frames = stats[OBS_STATE]["count"]
    for s in source.tactile_sensors:
        key = tactile_key(s)
        stats[key] = {
            "max": max(r[key][0] for _, r in good),  # type: ignore[index]
            "min": min(r[key][1] for _, r in good),  # type: ignore[index]
            "count": frames,
        }
    stats["num_episodes"] = len(good)
    stats["num_frames"] = frames
    stats["task_names"] = list(source.task_names)
    # The task indices these statistics (and so a policy trained with them) actually saw.
    stats["task_indices"] = sorted({int(source.episode_tasks[ep]) for ep, _ in good})
    stats["skipped"] = skipped
    return stats


def save_stats(stats: dict[str, Any], path: str | Path) -> Path:
    """Write statistics as JSON (atomically: a temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    tmp.write_text(json.dumps(stats, indent=2))
    os.replace(tmp, path)
    return path


def load_stats(path: str | Path) -> dict[str, Any]:
    """Read statistics written by `save_stats`, checking that state and action entries are there."""
    path = Path(path)
    try:
        stats = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise DatasetError(f"cannot read statistics: {e}", path=path) from e
    for key in (OBS_STATE, ACTION):
        if not isinstance(stats, dict) or key not in stats:
            raise DatasetError(f"statistics have no {key!r} entry", path=path)
    return stats
