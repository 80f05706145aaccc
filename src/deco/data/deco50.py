"""The DECO-50 on-disk layout: read it (`Deco50Source`) and write it (`write_episode`).

    root/[sub_task/...]episode_XXXXXX/
        colors/{f:03d}_color_0.jpg, {f:03d}_color_1.jpg     left and right head camera
        tactiles/{f:03d}_left_ee_tactile.npy, ..._right_...  1062 raw taxels per hand
        data.pkl                                            one row per frame (see below)

`data.pkl` is a pandas DataFrame (or a dict of lists) with columns `index, left_action, right_action,
head_action, left_obs, right_obs, head_obs, condition_indx`; obs and action are the 13 + 13 + 2 parts of
the 28-D vectors in `deco.constants` order. It is read with a restricted unpickler. Task indices come from
`condition_indx` when every episode has it, otherwise from the sub-task folder names (sorted).
"""

from __future__ import annotations

import os
import re
import shutil
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from deco.constants import (
    ACTION,
    CAMERAS,
    FPS,
    HEAD_SLICE,
    INSPIRE_HAND,
    LEFT_SLICE,
    OBS_STATE,
    RIGHT_SLICE,
    STATE_DIM,
    TACTILE_SENSORS,
    TASK_INDEX,
    tactile_key,
)
from deco.data.errors import DatasetError, SkippedEpisode
from deco.data.safe_pickle import safe_load_pickle
from deco.data.source import EpisodeSource, check_finite

TABLE_FILE = "data.pkl"
OBS_COLUMNS = ("left_obs", "right_obs", "head_obs")
ACTION_COLUMNS = ("left_action", "right_action", "head_action")
TASK_COLUMN = "condition_indx"
_PART_SLICES = (LEFT_SLICE, RIGHT_SLICE, HEAD_SLICE)
_COLOR_RE = re.compile(r"^(\d+)_color_(\d+)\.jpg$")
_TACTILE_RE = re.compile(r"^(\d+)_(\w+?)_ee_tactile\.npy$")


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
        _table(state, action, task_index).to_pickle(tmp / TABLE_FILE)
        if ep_dir.exists():
            shutil.rmtree(ep_dir)
        os.replace(tmp, ep_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return ep_dir


def _table(state: np.ndarray, action: np.ndarray, task_index: int) -> Any:
    import pandas as pd

    n = len(state)
    columns: dict[str, Any] = {"index": np.arange(n)}
    for name, part in zip(ACTION_COLUMNS, _PART_SLICES):
        columns[name] = [row.tolist() for row in action[:, part]]
    for name, part in zip(OBS_COLUMNS, _PART_SLICES):
        columns[name] = [row.tolist() for row in state[:, part]]
    columns[TASK_COLUMN] = np.full(n, int(task_index), dtype=np.int64)
    return pd.DataFrame(columns)


# ---- reading ---------------------------------------------------------------------------------------


@dataclass
class _Episode:
    name: str  # path relative to the root, for messages
    path: Path
    group: str  # sub-task folder relative to the root ("" when episodes sit at the root)
    state: np.ndarray  # [N,28] float32
    action: np.ndarray  # [N,28] float32
    task: np.ndarray | None  # [N] int64 from condition_indx, None when the column is missing


def find_episode_dirs(root: Path) -> list[Path]:
    """Folders holding a data.pkl under root (sorted, hidden folders skipped)."""
    if (root / TABLE_FILE).is_file():
        return [root]
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        if TABLE_FILE in filenames:
            found.append(Path(dirpath))
            dirnames[:] = []  # an episode folder holds no episodes
    return found


def _column(table: Mapping[str, Any], key: str, path: Path, episode: str) -> Any:
    if key not in table:
        raise DatasetError(
            f"data.pkl has no column {key!r}; columns: {sorted(table)}", path=path, episode=episode
        )
    return table[key]


def _vectors(table: Mapping[str, Any], keys: tuple[str, ...], path: Path, episode: str) -> np.ndarray:
    parts = []
    for key, part in zip(keys, _PART_SLICES):
        col = _column(table, key, path, episode)
        width = part.stop - part.start
        try:
            values = np.asarray([np.asarray(v, dtype=np.float64).reshape(-1) for v in col], dtype=np.float64)
        except ValueError as e:
            raise DatasetError(
                f"column {key!r} has rows of unequal length: {e}", path=path, episode=episode
            ) from e
        if values.ndim != 2 or values.shape[1] != width:
            raise DatasetError(
                f"column {key!r} must hold {width} values per row; found shape {values.shape}",
                path=path,
                episode=episode,
            )
        parts.append(values)
    lengths = {len(p) for p in parts}
    if len(lengths) != 1:
        raise DatasetError(
            f"columns {keys} have different row counts {sorted(lengths)}", path=path, episode=episode
        )
    out = np.concatenate(parts, axis=1).astype(np.float32)
    check_finite(out, f"{'+'.join(keys)} (28-D)", path=path, episode=episode)
    return out


def _as_table(obj: Any, path: Path, episode: str) -> Mapping[str, Any]:
    if isinstance(obj, Mapping):
        return obj
    if hasattr(obj, "columns") and hasattr(obj, "__getitem__"):  # a DataFrame
        return {str(c): obj[c].tolist() for c in obj.columns}
    raise DatasetError(
        f"data.pkl must hold a DataFrame or a dict of lists; found {type(obj).__name__}",
        path=path,
        episode=episode,
    )


def _load_table(ep_dir: Path, name: str) -> _Episode:
    path = ep_dir / TABLE_FILE
    try:
        obj = safe_load_pickle(path)
    except DatasetError as e:
        raise DatasetError(e.reason, path=path, episode=name) from e
    table = _as_table(obj, path, name)
    state = _vectors(table, OBS_COLUMNS, path, name)
    action = _vectors(table, ACTION_COLUMNS, path, name)
    if len(state) != len(action):
        raise DatasetError(f"{len(state)} obs rows but {len(action)} action rows", path=path, episode=name)
    if len(state) == 0:
        raise DatasetError("data.pkl has no rows", path=path, episode=name)
    task = None
    if TASK_COLUMN in table:
        task = np.asarray(table[TASK_COLUMN]).reshape(-1)
        if len(task) != len(state) or not np.issubdtype(task.dtype, np.number):
            raise DatasetError(f"{TASK_COLUMN} must be one integer per row", path=path, episode=name)
        if (task < 0).any() or (task != np.round(task)).any():
            raise DatasetError(
                f"{TASK_COLUMN} must hold integers >= 0; found {np.unique(task)[:5]}", path=path, episode=name
            )
        task = task.astype(np.int64)
    return _Episode(name=name, path=ep_dir, group="", state=state, action=action, task=task)


def _check_streams(ep: _Episode, n_views: int, sensors: tuple[str, ...]) -> None:
    """Every frame 0..N-1 must have its JPEG per view and .npy per sensor, and nothing beyond."""
    n = len(ep.state)
    streams: dict[str, set[int]] = {}
    colors = ep.path / "colors"
    tactiles = ep.path / "tactiles"
    if not colors.is_dir():
        raise DatasetError("missing folder colors/", path=colors, episode=ep.name)
    for fname in os.listdir(colors):
        m = _COLOR_RE.match(fname)
        if m:
            streams.setdefault(f"colors/*_color_{int(m.group(2))}.jpg", set()).add(int(m.group(1)))
    if sensors:
        if not tactiles.is_dir():
            raise DatasetError("missing folder tactiles/", path=tactiles, episode=ep.name)
        for fname in os.listdir(tactiles):
            m = _TACTILE_RE.match(fname)
            if m and m.group(2) in sensors:
                streams.setdefault(f"tactiles/*_{m.group(2)}_ee_tactile.npy", set()).add(int(m.group(1)))
    expected = [f"colors/*_color_{v}.jpg" for v in range(n_views)]
    expected += [f"tactiles/*_{s}_ee_tactile.npy" for s in sensors]
    frames = set(range(n))
    for key in expected:
        have = streams.get(key, set())
        if have != frames:
            missing = sorted(frames - have)
            extra = sorted(have - frames)
            detail = f"first missing frame {missing[0]}" if missing else f"extra frames from {extra[0]}"
            example = key.replace("*", f"{(missing or extra)[0]:03d}")
            raise DatasetError(
                f"stream lengths disagree: data.pkl has {n} rows but {key} has {len(have)} files ({detail})",
                path=ep.path / example,
                episode=ep.name,
                frame=(missing or extra)[0],
            )


class Deco50Source(EpisodeSource):
    """Episodes in the DECO-50 layout under `root` (possibly nested in sub-task folders).

    State/action tables are read and checked when the dataset is opened (they are small); taxels are
    read per frame or per episode, images per frame.
    """

    def __init__(
        self,
        root: str | Path,
        *,
        skip_bad: bool = False,
        cameras: tuple[str, ...] = CAMERAS,
        tactile_sensors: tuple[str, ...] = TACTILE_SENSORS,
        taxels: int = INSPIRE_HAND.num_taxels,
        fps: float = FPS,
    ) -> None:
        self.root = Path(root)
        self.skip_bad = skip_bad
        self.fps = fps
        self.cameras = tuple(cameras)
        self.tactile_sensors = tuple(tactile_sensors)
        self.taxels = {s: int(taxels) for s in self.tactile_sensors}
        self.state_dim = self.action_dim = STATE_DIM
        self.skipped: list[SkippedEpisode] = []
        dirs = find_episode_dirs(self.root)
        if not dirs:
            raise DatasetError(f"no episode folders (folders holding {TABLE_FILE}) found", path=self.root)
        episodes: list[_Episode] = []
        for d in dirs:
            name = d.relative_to(self.root).as_posix() if d != self.root else d.name
            try:
                ep = _load_table(d, name)
                _check_streams(ep, len(self.cameras), self.tactile_sensors)
            except DatasetError as e:
                if not skip_bad:
                    raise
                self.skipped.append(SkippedEpisode(name, str(e)))
                continue
            rel = d.parent.relative_to(self.root).as_posix() if d != self.root else ""
            ep.group = "" if rel == "." else rel
            episodes.append(ep)
        if not episodes:
            raise DatasetError(f"every episode is bad ({len(self.skipped)} skipped)", path=self.root)
        self._episodes = episodes
        self._assign_tasks()
        self.episode_names = [e.name for e in episodes]
        self.episode_lengths = [len(e.state) for e in episodes]
        self.episode_tasks = [int(e.task[0]) for e in episodes]  # type: ignore[index]

    def _assign_tasks(self) -> None:
        eps = self._episodes
        if all(e.task is not None for e in eps):
            num = int(max(int(e.task.max()) for e in eps)) + 1  # type: ignore[union-attr]
            names = []
            for i in range(num):
                groups = {e.group for e in eps if int(e.task[0]) == i}  # type: ignore[index]
                names.append(groups.pop() if len(groups) == 1 and "" not in groups else f"task_{i}")
            self.task_names = names
        else:  # folder names define the tasks
            groups = sorted({e.group for e in eps})
            index = {g: i for i, g in enumerate(groups)}
            for e in eps:
                e.task = np.full(len(e.state), index[e.group], dtype=np.int64)
            self.task_names = [g or self.root.name for g in groups]

    def episode_dir(self, ep: int) -> Path:
        return self._episodes[ep].path

    def episode_arrays(self, ep: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        out: dict[str, np.ndarray] = {OBS_STATE: e.state, ACTION: e.action}
        for s in self.tactile_sensors:
            out[tactile_key(s)] = np.stack([self._load_taxels(e, f, s) for f in range(len(e.state))])
        out[TASK_INDEX] = e.task  # type: ignore[assignment]
        return out

    def read_tactile(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        return {s: self._load_taxels(e, frame, s) for s in self.tactile_sensors}

    def _load_taxels(self, e: _Episode, frame: int, sensor: str) -> np.ndarray:
        path = tactile_path(e.path, frame, sensor)
        try:
            t = np.load(path, allow_pickle=False)
        except FileNotFoundError as err:
            raise DatasetError("missing tactile file", path=path, episode=e.name, frame=frame) from err
        except Exception as err:  # garbled header, pickled object array, truncated data
            raise DatasetError(
                f"cannot read tactile file: {err}", path=path, episode=e.name, frame=frame
            ) from err
        k = self.taxels[sensor]
        if t.size != k:
            raise DatasetError(
                f"expected {k} taxels, found {t.size} (shape {t.shape})",
                path=path,
                episode=e.name,
                frame=frame,
            )
        t = t.reshape(k).astype(np.float32, copy=False)
        if not np.isfinite(t).all():
            raise DatasetError("tactile values contain NaN or inf", path=path, episode=e.name, frame=frame)
        return t

    def read_images(
        self, ep: int, frame: int, *, fit: tuple[int, int] | None = None, fit_mode: str = "letterbox"
    ) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        return {
            cam: decode_jpeg(color_path(e.path, frame, v), e.name, frame, fit=fit, fit_mode=fit_mode)
            for v, cam in enumerate(self.cameras)
        }


def decode_jpeg(
    path: Path,
    episode: str | int,
    frame: int,
    *,
    fit: tuple[int, int] | None = None,
    fit_mode: str = "letterbox",
) -> np.ndarray:
    """Decode one image file to uint8 [H,W,3]; a corrupt or missing file is a DatasetError.

    With `fit`, a JPEG is decoded at 1/2, 1/4 or 1/8 scale when that still leaves it at least as large
    as the image it will be scaled to (2x faster for 480x640 -> 256x256; the letterboxed result differs
    from a full decode by ~0.4 grey levels on average, about 52 dB PSNR)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            if fit is not None and im.format == "JPEG":
                w, h = im.size
                th, tw = fit
                if fit_mode == "letterbox":
                    s = min(th / h, tw / w)
                    need = (int(np.ceil(w * s)), int(np.ceil(h * s)))
                else:
                    need = (tw, th)
                if need[0] < w and need[1] < h:
                    im.draft("RGB", need)
            im.load()  # decodes now, so a truncated file fails here, not later
            rgb = im.convert("RGB") if im.mode != "RGB" else im
            return np.asarray(rgb)
    except FileNotFoundError as err:
        raise DatasetError("missing image file", path=path, episode=episode, frame=frame) from err
    except Exception as err:  # PIL raises OSError / UnidentifiedImageError / SyntaxError on bad data
        raise DatasetError(f"corrupt image: {err}", path=path, episode=episode, frame=frame) from err
