"""Conversion of any readable dataset (DECO-50 layout, LeRobot v2.1 / v3.0) to LeRobot v3.0."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from deco.constants import ACTION, OBS_STATE, TASK_INDEX, tactile_key
from deco.data.errors import DatasetError, SkippedEpisode
from deco.data.layouts import open_dataset
from deco.data.lerobot_writer import LeRobotWriter
from deco.data.source import EpisodeSource


def convert_to_lerobot(
    src: str | Path | EpisodeSource,
    dst: str | Path,
    *,
    video: bool = True,
    codec: str = "h264",
    skip_bad: bool = False,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Path, list[SkippedEpisode]]:
    """Write `src` as a LeRobot v3.0 dataset at `dst`; returns (dst, skipped episodes).

    State, action and taxels are copied exactly, with the source's feature names, robot type and fps;
    other numeric features of a LeRobot source (`next.reward`, `next.done`, ...) are carried over as they
    are, and what cannot be (`source.unused_features`) is reported by `deco convert`. Images are
    re-encoded (mp4, or PNG with video=False).
    With `skip_bad`, an episode whose arrays or images fail to read is left out (its images are checked
    before anything of it is written) and reported; otherwise the first bad episode aborts the
    conversion and nothing is left at `dst`.
    """
    source = src if isinstance(src, EpisodeSource) else open_dataset(src, skip_bad=skip_bad)
    skipped = list(source.skipped)
    with LeRobotWriter(
        dst,
        fps=source.fps,
        # tactile images are stored as LeRobot image streams observation.images.tactile_<sensor>, the name
        # the reader maps back to tactile
        cameras=(*source.cameras, *(f"tactile_{s}" for s in source.tactile_images)),
        state_names=_names(source.state_names, source.state_dim),
        action_names=_names(source.action_names, source.action_dim),
        state_dim=source.state_dim,
        action_dim=source.action_dim,
        tactile=source.taxels,
        extra_features=source.extra_features,
        tasks=source.task_names,
        video=video,
        codec=codec,
        robot_type=source.robot_type,
        overwrite=overwrite,
    ) as writer:
        for ep in range(source.num_episodes):
            try:
                arrays = source.episode_arrays(ep)
                if skip_bad:  # decode every image first, so a bad one drops the episode before it is written
                    for _ in _frames(source, ep):
                        pass
            except DatasetError as err:
                if not skip_bad:
                    raise
                skipped.append(SkippedEpisode(source.episode_names[ep], str(err)))
                continue
            writer.add_episode(
                images=_frames(source, ep),
                state=arrays[OBS_STATE],
                action=arrays[ACTION],
                tactile={s: arrays[tactile_key(s)] for s in source.tactile_sensors},
                task=int(arrays[TASK_INDEX][0]),
                extras=source.episode_extras(ep),
            )
            if progress is not None:
                progress(ep + 1, source.num_episodes)
    return Path(dst), skipped


def _frames(source: EpisodeSource, ep: int) -> Iterator[dict[str, np.ndarray]]:
    for f in range(source.episode_lengths[ep]):
        views = source.read_images(ep, f)
        views.update({f"tactile_{s}": im for s, im in source.read_tactile_images(ep, f).items()})
        yield views


def _names(names: Any, dim: int) -> Any:
    """The source's own names (LeRobot's `names`, DECO-50's joints), else dim_0 .. dim_{dim-1}."""
    return names if names is not None else [f"dim_{i}" for i in range(dim)]
