"""`open_dataset`: which reader reads the dataset at a path. The top of the data package's import order:

    errors, archive, images  <-  source (the EpisodeSource interface)  <-  readers (deco50, lerobot)
                                                                        <-  layouts (this module)

Readers never import each other or this module.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from deco.data.source import EpisodeSource


def open_dataset(root: str | Path, *, skip_bad: bool = False, **kwargs: Any) -> EpisodeSource:
    """Open a dataset, detecting its layout.

    A root with `meta/info.json` is a LeRobot dataset (v3.0 or v2.1); anything else is read as the DECO-50
    layout: episode folders (each with a `data.json` or `data.pkl`) or `.tar` / `.tar.gz` archives of
    them, possibly nested in sub-task folders, or one such folder or archive. With `skip_bad=True` bad
    episodes are left out and listed in `source.skipped`; otherwise the first bad episode raises a
    DatasetError. Keyword arguments go to the reader.
    """
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"dataset root {root} does not exist")
    if (root / "meta" / "info.json").is_file():
        from deco.data.lerobot import LeRobotSource

        return LeRobotSource(root, skip_bad=skip_bad, **kwargs)
    from deco.data.deco50 import Deco50Source

    keys = sorted(k for k in ("camera_keys", "tactile_keys") if kwargs.pop(k, None) is not None)
    if keys:
        raise ValueError(
            f"{', '.join(keys)} map LeRobot features; {root} is in the DECO-50 layout, whose cameras and "
            "tactile files have fixed names"
        )
    return Deco50Source(root, skip_bad=skip_bad, **kwargs)
