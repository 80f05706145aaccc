"""The DECO-50 on-disk layout: read it (`Deco50Source`) and write it (`write_episode`).

    root/[sub_task/...]episode_XXXXXX/                       an episode folder, or the same folder
        colors/{f:03d}_color_0.jpg, {f:03d}_color_1.jpg      inside episode_XXXXXX.tar(.gz)
        tactiles/{f:03d}_left_ee_tactile.npy, ..._right_...  1062 raw taxels per hand
        data.json and/or data.pkl                            one row per frame (`deco.data.deco50_table`)
    root/[sub_task/]tasks.json                               optional: {"tasks": [name of task 0, ...]}

The released dataset is `taskN/data-tN-M/episode_XXXX.tar.gz` with six-digit frame ids and ~1280 px
JPEGs; it is read in place (`deco.data.deco50_episodes`, `deco.data.archive`), images decoded at reduced
size when the model's input is smaller. Task indices come from `condition_indx` when every episode has
it, otherwise from the sub-task folder names (sorted). A `tasks.json` (written by `deco sim record`)
names the task indices; without one a task is named after its sub-task folder, or "task_N".
"""

from __future__ import annotations

import io
import json
import os
import shutil
import uuid
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from deco import atomic
from deco.constants import (
    ACTION,
    CAMERAS,
    FPS,
    INSPIRE_HAND,
    JOINT_NAMES,
    OBS_STATE,
    STATE_DIM,
    TACTILE_SENSORS,
    TASK_INDEX,
    tactile_key,
)
from deco.data.archive import ArchiveFiles
from deco.data.deco50_episodes import (
    Episode,
    color_stream,
    find_episodes,
    load_archive_episodes,
    load_folder_episode,
    tactile_stream,
)
from deco.data.deco50_table import TABLE_FILE, make_table
from deco.data.errors import DatasetError, SkippedEpisode
from deco.data.images import decode_image
from deco.data.source import EpisodeSource

TASKS_FILE = "tasks.json"


def write_task_names(root: str | Path, names: list[str]) -> Path:
    """Write `tasks.json` (the name of every task index) into a DECO-50 folder; returns its path."""
    path = Path(root) / TASKS_FILE
    atomic.write_json(path, {"tasks": [str(n) for n in names]}, indent=1)
    return path


def read_task_names(path: Path) -> list[str]:
    """The names in a `tasks.json`; a malformed file is a DatasetError naming it."""
    try:
        names = json.loads(path.read_text())["tasks"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DatasetError(
            f'unreadable task names ({e}); expected {{"tasks": ["name", ...]}}', path=path
        ) from e
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise DatasetError(f"task names must be a list of strings, got {names!r}", path=path)
    return names


def color_path(ep_dir: Path, frame: int, view: int) -> Path:
    return ep_dir / "colors" / f"{frame:03d}_color_{view}.jpg"


def tactile_path(ep_dir: Path, frame: int, sensor: str) -> Path:
    return ep_dir / "tactiles" / f"{frame:03d}_{sensor}_ee_tactile.npy"


# ---- writing ---------------------------------------------------------------------------------------


def write_episode(
    ep_dir: str | Path,
    *,
    images: Mapping[str, np.ndarray],
    state: np.ndarray,
    action: np.ndarray,
    tactile: Mapping[str, np.ndarray],
    task_index: int,
    jpeg_quality: int = 90,
    overwrite: bool = False,
) -> Path:
    """Write one episode folder in the DECO-50 layout; returns its path.

    images: {"left": uint8 [N,H,W,3], "right": ...}; state, action: [N,28]; tactile: {"left": [N,1062],
    "right": [N,1062]} raw values; task_index: stored as `condition_indx` on every row. The folder is
    written under a temporary name and renamed, so a crash never leaves half an episode.
    """
    ep_dir = Path(ep_dir)
    state = np.asarray(state, dtype=np.float64)
    action = np.asarray(action, dtype=np.float64)
    n = len(state)
    if state.shape != (n, STATE_DIM) or action.shape != (n, STATE_DIM):
        raise ValueError(f"state and action must be [N,{STATE_DIM}]; got {state.shape} and {action.shape}")
    if n == 0:
        raise ValueError("an episode needs at least one frame")
    if set(images) != set(CAMERAS):
        raise ValueError(f"images must have the cameras {CAMERAS}; got {sorted(images)}")
    if set(tactile) != set(TACTILE_SENSORS):
        raise ValueError(f"tactile must have the sensors {TACTILE_SENSORS}; got {sorted(tactile)}")
    for cam in CAMERAS:
        im = images[cam]
        if im.dtype != np.uint8 or im.ndim != 4 or im.shape[0] != n or im.shape[-1] != 3:
            raise ValueError(f"images[{cam!r}] must be uint8 [{n},H,W,3]; got {im.dtype} {im.shape}")
    tac = {s: np.asarray(tactile[s], dtype=np.float32) for s in TACTILE_SENSORS}
    for s, t in tac.items():
        if t.shape != (n, INSPIRE_HAND.num_taxels):
            raise ValueError(f"tactile[{s!r}] must be [{n},{INSPIRE_HAND.num_taxels}]; got {t.shape}")
    if task_index < 0:
        raise ValueError(f"task_index must be >= 0, got {task_index}")
    if ep_dir.exists() and not overwrite:
        raise FileExistsError(f"episode folder {ep_dir} already exists (pass overwrite=True to replace it)")

    from PIL import Image

    ep_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = ep_dir.parent / f".{ep_dir.name}.tmp-{uuid.uuid4().hex[:8]}"
    try:
        (tmp / "colors").mkdir(parents=True)
        (tmp / "tactiles").mkdir()
        for f in range(n):
            for view, cam in enumerate(CAMERAS):
                Image.fromarray(images[cam][f]).save(color_path(tmp, f, view), quality=jpeg_quality)
            for s in TACTILE_SENSORS:
                np.save(tactile_path(tmp, f, s), tac[s][f])
        make_table(state, action, task_index).to_pickle(tmp / TABLE_FILE)
        if ep_dir.exists():
            shutil.rmtree(ep_dir)
        os.replace(tmp, ep_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return ep_dir


# ---- reading ---------------------------------------------------------------------------------------


class Deco50Source(EpisodeSource):
    """Episodes in the DECO-50 layout under `root`: episode folders or archives of them, possibly nested in
    sub-task folders (`root` may also be one episode folder or one archive).

    Tables are read and checked when the dataset is opened (they are small), with every episode's file
    listing; taxels are read per frame or per episode, images per frame.
    """

    robot_type = "deco50"
    state_names = list(JOINT_NAMES)
    action_names = list(JOINT_NAMES)

    def __init__(
        self,
        root: str | Path,
        *,
        skip_bad: bool = False,
        cameras: tuple[str, ...] = CAMERAS,
        tactile_sensors: tuple[str, ...] = TACTILE_SENSORS,
        taxels: int = INSPIRE_HAND.num_taxels,
        fps: float = FPS,
        max_open_archives: int = 8,
    ) -> None:
        self.root = Path(root)
        self.skip_bad = skip_bad
        self.fps = fps
        self.cameras = tuple(cameras)
        self.tactile_sensors = tuple(tactile_sensors)
        self.taxels = {s: int(taxels) for s in self.tactile_sensors}
        self.state_dim = self.action_dim = STATE_DIM
        self.max_open_archives = max_open_archives
        self.skipped: list[SkippedEpisode] = []
        found = find_episodes(self.root)
        if not found:
            raise DatasetError(
                "no episodes found (folders holding data.json or data.pkl, or .tar / .tar.gz archives of them)",
                path=self.root,
            )
        episodes: list[Episode] = []
        for name, path, inner in found:
            rel = Path(name).parent.as_posix()
            group = "" if rel == "." or path == self.root else rel
            try:
                if inner is None:
                    episodes += load_archive_episodes(
                        name, path, group, len(self.cameras), self.tactile_sensors
                    )
                else:
                    episodes.append(
                        load_folder_episode(name, path, group, len(self.cameras), self.tactile_sensors)
                    )
            except DatasetError as e:
                if not skip_bad:
                    raise
                self.skipped.append(SkippedEpisode(name, str(e)))
        if not episodes:
            raise DatasetError(f"every episode is bad ({len(self.skipped)} skipped)", path=self.root)
        self._episodes = episodes
        self._assign_tasks()
        self.episode_names = [e.name for e in episodes]
        self.episode_lengths = [len(e.state) for e in episodes]
        self.episode_tasks = [int(e.table.task[0]) for e in episodes]  # type: ignore[index]
        if skip_bad:
            self._screen_episodes()

    def _assign_tasks(self) -> None:
        eps = self._episodes
        if all(e.table.task is not None for e in eps):
            num = int(max(int(e.table.task.max()) for e in eps)) + 1  # type: ignore[union-attr]
            names = []
            for i in range(num):
                groups = {e.group for e in eps if int(e.table.task[0]) == i}  # type: ignore[index]
                names.append(groups.pop() if len(groups) == 1 and "" not in groups else f"task_{i}")
            self.task_names = self._named(names)
        else:  # folder names define the tasks
            groups = sorted({e.group for e in eps})
            index = {g: i for i, g in enumerate(groups)}
            for e in eps:
                e.table.task = np.full(len(e.state), index[e.group], dtype=np.int64)
            self.task_names = [g or self.root.name for g in groups]

    def _named(self, names: list[str]) -> list[str]:
        """Task names from the `tasks.json` files of the root and the sub-task folders, where they have one.

        Two files that name the same index differently are an error: the indices would mean two things."""
        groups = sorted({e.group for e in self._episodes})
        files = [self.root / g / TASKS_FILE for g in ["", *groups] if g or self.root.is_dir()]
        named: dict[int, tuple[str, Path]] = {}
        for path in files:
            if not path.is_file():
                continue
            for i, name in enumerate(read_task_names(path)):
                if i in named and named[i][0] != name:
                    raise DatasetError(
                        f"task {i} is {named[i][0]!r} in {named[i][1]} but {name!r} here", path=path
                    )
                named[i] = (name, path)
        return [named[i][0] if i in named else n for i, n in enumerate(names)]

    def episode_dir(self, ep: int) -> Path:
        """The episode's folder, or its archive."""
        e = self._episodes[ep]
        return e.folder if e.folder is not None else e.archive  # type: ignore[return-value]

    def _archives(self) -> ArchiveFiles:
        cache = self._proc_cache()
        pool = cache.get("archives")
        if pool is None:
            pool = cache["archives"] = ArchiveFiles(self.max_open_archives)
        return pool

    def episode_arrays(self, ep: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        out: dict[str, np.ndarray] = {OBS_STATE: e.state, ACTION: e.action}
        for s in self.tactile_sensors:
            out[tactile_key(s)] = np.stack([self._load_taxels(e, f, s) for f in range(len(e.state))])
        out[TASK_INDEX] = e.table.task  # type: ignore[assignment]
        return out

    def read_tactile(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        return {s: self._load_taxels(e, frame, s) for s in self.tactile_sensors}

    def _load_taxels(self, e: Episode, frame: int, sensor: str) -> np.ndarray:
        stream = tactile_stream(sensor)
        where = e.describe(e.file_name(stream, frame))
        try:
            data = e.read(stream, frame, self._archives())
            t = np.load(data if isinstance(data, Path) else io.BytesIO(data), allow_pickle=False)
        except FileNotFoundError as err:
            raise DatasetError("missing tactile file", path=where, episode=e.name, frame=frame) from err
        except DatasetError as err:
            raise DatasetError(err.reason, path=where, episode=e.name, frame=frame) from err
        except Exception as err:  # garbled header, pickled object array, truncated data
            raise DatasetError(
                f"cannot read tactile file: {err}", path=where, episode=e.name, frame=frame
            ) from err
        if not (np.issubdtype(t.dtype, np.number) or t.dtype == np.bool_):
            raise DatasetError(
                f"tactile values must be numbers; found dtype {t.dtype}",
                path=where,
                episode=e.name,
                frame=frame,
            )
        k = self.taxels[sensor]
        if t.size != k:
            raise DatasetError(
                f"expected {k} taxels, found {t.size} (shape {t.shape})",
                path=where,
                episode=e.name,
                frame=frame,
            )
        t = t.reshape(k).astype(np.float32, copy=False)
        if not np.isfinite(t).all():
            raise DatasetError("tactile values contain NaN or inf", path=where, episode=e.name, frame=frame)
        return t

    def read_images(
        self, ep: int, frame: int, *, fit: tuple[int, int] | None = None, fit_mode: str = "letterbox"
    ) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        out = {}
        for v, cam in enumerate(self.cameras):
            stream = color_stream(v)
            where = e.describe(e.file_name(stream, frame))
            try:
                data = e.read(stream, frame, self._archives())
            except DatasetError as err:
                raise DatasetError(err.reason, path=where, episode=e.name, frame=frame) from err
            out[cam] = decode_image(data, e.name, frame, where=where, fit=fit, fit_mode=fit_mode)
        return out

    def close(self) -> None:
        cache = self.__dict__.get("_cache")
        if cache and cache.get("archives") is not None and cache["pid"] == os.getpid():
            cache["archives"].close()
        super().close()
