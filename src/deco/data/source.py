"""The interface every dataset reader implements, and `open_dataset`, which picks the reader.

A source is a list of episodes. It knows each episode's length and task without loading it, loads an
episode's numeric streams on request (`episode_arrays`), and decodes one frame's camera views on request
(`read_images`). Sources are picklable: open files and decoders are per process and reopened lazily, so a
source handed to `DataLoader` workers (fork or spawn) decodes in each worker with its own handles.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np

from deco.constants import ACTION, OBS_STATE, TASK_INDEX, tactile_key
from deco.data.errors import DatasetError, SkippedEpisode


class EpisodeSource(ABC):
    """Episodes of one dataset. Subclasses fill the attributes below in `__init__`."""

    root: Path
    fps: float
    cameras: tuple[str, ...]  # view names, e.g. ("left", "right"); images come back in this order
    tactile_sensors: tuple[str, ...]  # e.g. ("left", "right"); empty for a vision-only dataset
    taxels: dict[str, int]  # taxel count per sensor
    state_dim: int
    action_dim: int
    episode_names: list[str]  # folder name (DECO-50) or "episode_000012" (LeRobot), for messages
    episode_lengths: list[int]
    episode_tasks: list[int]  # task index of each episode (its first frame's)
    task_names: list[str]  # indexed by task index
    skipped: list[SkippedEpisode]  # bad episodes left out because skip_bad=True
    skip_bad: bool

    @property
    def num_episodes(self) -> int:
        return len(self.episode_lengths)

    @property
    def num_frames(self) -> int:
        return int(sum(self.episode_lengths))

    @property
    def num_tasks(self) -> int:
        return len(self.task_names)

    def feature_keys(self) -> list[str]:
        """Keys of `episode_arrays`: state, action, one per tactile sensor, task index."""
        return [OBS_STATE, ACTION, *(tactile_key(s) for s in self.tactile_sensors), TASK_INDEX]

    @abstractmethod
    def episode_arrays(self, ep: int) -> dict[str, np.ndarray]:
        """Numeric streams of episode `ep`, validated: state [N,S] and action [N,A] float32, each tactile
        sensor [N,K] float32 (raw values), task_index [N] int64. Raises DatasetError on bad content."""

    @abstractmethod
    def read_images(
        self, ep: int, frame: int, *, fit: tuple[int, int] | None = None, fit_mode: str = "letterbox"
    ) -> dict[str, np.ndarray]:
        """Camera views of one frame, uint8 [H,W,3] each, keyed by camera name.

        `fit` = (height, width) tells the reader the views will be scaled down to that box (keeping the
        aspect ratio for fit_mode "letterbox"); a reader may then decode at a reduced size no smaller
        than needed (JPEG DCT scaling), which is faster and changes the final pixels negligibly."""

    def read_tactile(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        """Raw taxels of one frame, float32 [K] per sensor. Readers with per-frame files override this."""
        cache = self._proc_cache()
        if cache.get("tactile_ep") != ep:
            arrays = self.episode_arrays(ep)
            cache["tactile_ep"] = ep
            cache["tactile"] = {s: arrays[tactile_key(s)] for s in self.tactile_sensors}
        return {s: a[frame] for s, a in cache["tactile"].items()}

    def close(self) -> None:
        """Release open files and decoders of this process (they reopen on the next read)."""
        self.__dict__.pop("_cache", None)

    # Per-process state (decoders, open files): dropped on pickling and after a fork, so that two
    # processes never share a file position.
    def _proc_cache(self) -> dict[str, Any]:
        cache = self.__dict__.get("_cache")
        if cache is None or cache["pid"] != os.getpid():
            cache = {"pid": os.getpid()}
            self.__dict__["_cache"] = cache
        return cache

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_cache", None)
        return state

    def describe(self) -> str:
        lines = [
            f"{type(self).__name__} at {self.root}",
            f"  {self.num_episodes} episodes, {self.num_frames} frames at {self.fps:g} fps, "
            f"{self.num_tasks} tasks",
            f"  cameras {list(self.cameras)}, tactile {dict(self.taxels)}, "
            f"state {self.state_dim}, action {self.action_dim}",
        ]
        if self.skipped:
            lines.append(f"  skipped {len(self.skipped)} bad episodes:")
            lines += [f"    {s}" for s in self.skipped]
        return "\n".join(lines)


def check_finite(array: np.ndarray, what: str, *, path: str | Path, episode: str | int) -> None:
    """Raise a DatasetError naming the first frame (and dimension) whose value is NaN or inf."""
    finite = np.isfinite(array)
    if not finite.all():
        bad = tuple(int(i) for i in np.argwhere(~finite)[0])
        dim = f", dimension {bad[1]}" if len(bad) > 1 else ""
        raise DatasetError(
            f"{what} has a non-finite value {float(array[bad])}{dim}",
            path=path,
            episode=episode,
            frame=bad[0],
        )


def open_dataset(root: str | Path, *, skip_bad: bool = False, **kwargs: Any) -> EpisodeSource:
    """Open a dataset, detecting its layout.

    A root with `meta/info.json` is a LeRobot dataset (v3.0 or v2.1); a root holding episode folders
    (each with a `data.pkl`, possibly nested in sub-task folders) is the DECO-50 layout. With
    `skip_bad=True` bad episodes are left out and listed in `source.skipped`; otherwise the first bad
    episode raises a DatasetError.
    """
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"dataset root {root} does not exist")
    if (root / "meta" / "info.json").is_file():
        from deco.data.lerobot import LeRobotSource

        return LeRobotSource(root, skip_bad=skip_bad, **kwargs)
    from deco.data.deco50 import Deco50Source

    return Deco50Source(root, skip_bad=skip_bad, **kwargs)
