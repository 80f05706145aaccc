"""The interface every dataset reader implements (`EpisodeSource`); `deco.data.layouts.open_dataset` picks
the reader. This module imports no reader: readers import it.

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
    skip_bad: bool  # leave bad episodes out (all read once when the dataset opens) instead of raising
    # What a conversion carries over beside the streams above (readers that know more set them):
    state_names: Any = None  # the state feature's `names` (a list, or LeRobot's dict form), None = unknown
    action_names: Any = None
    robot_type: str | None = None
    tactile_images: tuple[str, ...] = ()  # sensors whose tactile is an image (GelSight-like), per frame
    extra_features: dict[str, dict[str, Any]] = {}  # other numeric features: key -> spec (never mutated)
    unused_features: dict[str, str] = {}  # features not read: key -> why (readers assign their own)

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

    def read_tactile_images(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        """Tactile images of one frame, uint8 [H,W,3] per sensor of `tactile_images`."""
        return {}

    def episode_extras(self, ep: int) -> dict[str, np.ndarray]:
        """The `extra_features` of episode `ep`, [N, ...] each in its own dtype."""
        return {}

    def read_tactile(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        """Raw taxels of one frame, float32 [K] per sensor. Readers with per-frame files override this."""
        cache = self._proc_cache()
        if cache.get("tactile_ep") != ep:
            arrays = self.episode_arrays(ep)
            cache["tactile_ep"] = ep
            cache["tactile"] = {s: arrays[tactile_key(s)] for s in self.tactile_sensors}
        return {s: a[frame] for s, a in cache["tactile"].items()}

    def _screen_episodes(self) -> None:
        """With skip_bad: read every episode's arrays now (tables, taxels), so that a bad one is left out
        before anything splits or samples the dataset (a bad sole validation episode would otherwise stop
        training later). Images are checked when decoded (`ChunkDataset` skips and reports them)."""
        keep = []
        for i in range(self.num_episodes):
            try:
                self.episode_arrays(i)
                keep.append(i)
            except DatasetError as err:
                self.skipped.append(SkippedEpisode(self.episode_names[i], str(err)))
        if not keep:
            raise DatasetError(f"every episode is bad ({len(self.skipped)} skipped)", path=self.root)
        if len(keep) < self.num_episodes:
            episodes = self.__dict__["_episodes"]
            self.__dict__["_episodes"] = [episodes[i] for i in keep]
            self.episode_names = [self.episode_names[i] for i in keep]
            self.episode_lengths = [self.episode_lengths[i] for i in keep]
            self.episode_tasks = [self.episode_tasks[i] for i in keep]
        self.close()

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
        for key, why in self.unused_features.items():
            lines.append(f"  not read: {key} ({why})")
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
