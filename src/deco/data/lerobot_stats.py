"""LeRobot's statistics of a dataset as the v3.0 writer keeps them: per episode (`meta/episodes`
`stats/<feature>/<stat>` columns) and aggregated over the dataset (`meta/stats.json`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from deco.data.lerobot_format import QUANTILES


class StatsAccumulator:
    """Per-episode statistics (LeRobot's episode stats) and their aggregate over the dataset.

    mean, std (population), min, max and count are exact; the quantiles of the aggregate are the
    frame-weighted mean of the episode quantiles, as LeRobot aggregates them (an approximation; `deco
    stats` computes exact ones)."""

    def __init__(self) -> None:
        self.episodes: list[dict[str, dict[str, np.ndarray]]] = []

    @staticmethod
    def of(x: np.ndarray, *, image: bool = False, frames: int | None = None) -> dict[str, np.ndarray]:
        if image:  # x: uint8 [n,H,W,3] samples of `frames` frames -> per-channel stats in [0,1], [3,1,1]
            v = x.reshape(-1, 3).astype(np.float64) / 255.0
            stats = {"min": v.min(0), "max": v.max(0), "mean": v.mean(0), "std": v.std(0)}
            stats.update({q: np.quantile(v, p, axis=0) for q, p in QUANTILES.items()})
            stats = {k: s.reshape(3, 1, 1) for k, s in stats.items()}
            # The episode's frame count, not the number of sampled frames: the aggregate weights episodes
            # by it, and a sample of ~16 frames stands for all of them.
            stats["count"] = np.array([len(x) if frames is None else frames])
            return stats
        x = x.astype(np.float64)
        stats = {
            "min": x.min(0),
            "max": x.max(0),
            "mean": x.mean(0),
            "std": x.std(0),
            "count": np.array([len(x)]),
        }
        stats.update({q: np.quantile(x, p, axis=0) for q, p in QUANTILES.items()})
        return stats

    def aggregate(self) -> dict[str, dict[str, np.ndarray]]:
        out: dict[str, dict[str, np.ndarray]] = {}
        for key in self.episodes[0]:
            eps = [e[key] for e in self.episodes]
            w = np.array([float(e["count"][0]) for e in eps])
            total = w.sum()
            shape = (-1,) + (1,) * (eps[0]["mean"].ndim)
            wb = w.reshape(shape)
            means = np.stack([e["mean"] for e in eps])
            mean = (wb * means).sum(0) / total
            var = (wb * (np.stack([e["std"] for e in eps]) ** 2 + (means - mean) ** 2)).sum(0) / total
            agg = {
                "min": np.min([e["min"] for e in eps], axis=0),
                "max": np.max([e["max"] for e in eps], axis=0),
                "mean": mean,
                "std": np.sqrt(var),
                "count": np.array([int(total)]),
            }
            for q in QUANTILES:
                agg[q] = (wb * np.stack([e[q] for e in eps])).sum(0) / total
            out[key] = agg
        return out


def stats_to_json(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}
