"""Datasets: readers for the DECO-50 layout (episode folders, or the released per-episode .tar.gz archives
read in place) and LeRobot v3.0 / v2.1, a LeRobot v3 writer, statistics and the chunk dataset training
reads. Import order, bottom up: errors, archive, images -> source (the interface) -> the readers
(deco50*, lerobot*) -> layouts (`open_dataset`) -> convert, stats, chunks, commands.

Importing `deco.data` is cheap (the CLI imports it for `--help`); the names below load their modules on
first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DatasetError": "deco.data.errors",
    "SkippedEpisode": "deco.data.errors",
    "EpisodeSource": "deco.data.source",
    "open_dataset": "deco.data.layouts",
    "split_episodes": "deco.data.chunks",
    "ChunkDataset": "deco.data.chunks",
    "compute_stats": "deco.data.stats",
    "save_stats": "deco.data.stats",
    "load_stats": "deco.data.stats",
    "write_episode": "deco.data.deco50",
    "LeRobotWriter": "deco.data.lerobot_writer",
    "letterbox": "deco.data.transforms",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'deco.data' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
