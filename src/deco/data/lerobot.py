"""LeRobot datasets: read format v3.0 and v2.1 (`LeRobotSource`), write v3.0 (`LeRobotWriter`).

v3.0, as LeRobot lays it out:

    meta/info.json                                  fps, features, path templates, totals
    meta/tasks.parquet                              task string (index) -> task_index
    meta/episodes/chunk-000/file-000.parquet        one row per episode: length, tasks, data and video
                                                    file indices, dataset_from/to_index, video
                                                    from/to_timestamp, stats/<feature>/<stat>
    meta/stats.json                                 dataset statistics per feature
    data/chunk-000/file-000.parquet                 frames of many episodes
    videos/<video_key>/chunk-000/file-000.mp4       frames of many episodes, one file per camera

v2.1 keeps one parquet and one mp4 per episode and its episode/task tables as JSON lines.

Tactile features are float32 arrays `observation.tactile.<sensor>`, like state and action.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from deco.constants import (
    ACTION,
    OBS_STATE,
    TASK_INDEX,
    tactile_key,
)
from deco.data.errors import DatasetError, SkippedEpisode
from deco.data.images import decode_image
from deco.data.lerobot_format import DATA_PATH, INFO_PATH, TASKS_PATH, VIDEO_PATH
from deco.data.lerobot_keys import map_features, parse_key_map
from deco.data.source import EpisodeSource, check_finite

# ---- shared helpers -----------------------------------------------------------------------------


def _column_array(column: Any, width: int, what: str, path: Path, episode: str) -> np.ndarray:
    """A parquet column of fixed- or variable-size lists (or scalars) as float32 [N, width]."""
    import pyarrow as pa

    def is_list(t: Any) -> bool:
        return pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t)

    col = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    n = len(col)
    if is_list(col.type) and is_list(col.type.value_type):  # a 2-D feature (a taxel grid): [N, h, w]
        values = col
        while is_list(values.type):
            if values.null_count:
                raise DatasetError(f"{what} has missing values", path=path, episode=episode)
            values = values.flatten()
        values = np.asarray(values, dtype=np.float32)
    elif is_list(col.type):
        if col.null_count:
            raise DatasetError(f"{what} has {col.null_count} missing rows", path=path, episode=episode)
        sizes = np.diff(np.asarray(col.offsets)) if not pa.types.is_fixed_size_list(col.type) else None
        if sizes is not None and (sizes != width).any():
            bad = int(np.argmax(sizes != width))
            raise DatasetError(
                f"{what} must have {width} values per frame; found {int(sizes[bad])}",
                path=path,
                episode=episode,
                frame=bad,
            )
        values = np.asarray(col.flatten(), dtype=np.float32)
    else:
        values = np.asarray(col, dtype=np.float32)
    if values.size != n * width:
        raise DatasetError(
            f"{what} must have {width} values per frame; found {values.size / max(n, 1):g}",
            path=path,
            episode=episode,
        )
    out = values.reshape(n, width)
    check_finite(out, what, path=path, episode=episode)
    return out


# ---- reading ------------------------------------------------------------------------------------


@dataclass
class _Ep:
    index: int  # episode_index in the dataset
    name: str
    length: int
    task: int
    data_file: Path
    rows: np.ndarray  # row positions of the episode's frames in data_file, in frame order
    timestamps: np.ndarray  # [N] float64 per frame, from the data
    videos: dict[str, tuple[Path, float]] = field(default_factory=dict)  # camera -> (file, from_timestamp)


class LeRobotSource(EpisodeSource):
    """A LeRobot dataset (v3.0 or v2.1) on disk.

    Frame timestamps and task indices are read when the dataset is opened; numeric streams are read per
    episode (one data file kept in memory per process); images are decoded per frame by timestamp from
    per-process decoders that stay open between reads.
    """

    def __init__(
        self,
        root: str | Path,
        *,
        skip_bad: bool = False,
        max_open_videos: int = 16,
        camera_keys: str | Sequence[str] | Mapping[str, str] | None = None,
        tactile_keys: str | Sequence[str] | Mapping[str, str] | None = None,
    ) -> None:
        self.root = Path(root)
        self.skip_bad = skip_bad
        self.skipped: list[SkippedEpisode] = []
        self.max_open_videos = max_open_videos
        info_path = self.root / INFO_PATH
        try:
            self.info = json.loads(info_path.read_text())
            features = self.info["features"]
            fps = float(self.info["fps"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise DatasetError(f"cannot read LeRobot metadata: {e}", path=info_path) from e
        self.fps = int(fps) if fps.is_integer() else fps  # LeRobot writes an int; keep it one
        self.version = str(self.info.get("codebase_version", ""))
        self.robot_type = self.info.get("robot_type")
        self.features = features
        for key in (OBS_STATE, ACTION):
            if key not in features:
                raise DatasetError(f"no feature {key!r}; features: {sorted(features)}", path=info_path)
        self.state_dim = int(np.prod(features[OBS_STATE]["shape"]))
        self.action_dim = int(np.prod(features[ACTION]["shape"]))
        self.state_names = features[OBS_STATE].get("names")
        self.action_names = features[ACTION].get("names")
        fmap = map_features(
            features,
            camera_keys=parse_key_map(camera_keys),
            tactile_keys=parse_key_map(tactile_keys),
            where=str(info_path),
        )
        self._camera_key = fmap.cameras
        self._tactile_image_key = fmap.tactile_images
        # every image stream (cameras and tactile images): feature key -> "video" | "image"
        self._visual = {
            k: features[k]["dtype"] for k in (*fmap.cameras.values(), *fmap.tactile_images.values())
        }
        self.tactile_images = tuple(fmap.tactile_images)
        self.cameras = tuple(fmap.cameras)
        self._tactile_key = fmap.tactile
        self.taxels = {s: int(np.prod(features[k]["shape"])) for s, k in fmap.tactile.items()}
        self.tactile_sensors = tuple(self.taxels)
        self.extra_features = fmap.extras
        self.unused_features = fmap.unused
        if self.version.startswith("v3"):
            episodes, tasks = self._read_v3_meta()
        elif self.version.startswith("v2"):
            episodes, tasks = self._read_v2_meta()
        else:
            raise DatasetError(
                f"unsupported LeRobot codebase_version {self.version!r} (reads v3.0 and v2.1)", path=info_path
            )
        self.task_names = tasks
        self._episodes = self._index_frames(episodes)
        if not self._episodes:
            raise DatasetError(f"no readable episodes ({len(self.skipped)} skipped)", path=self.root)
        self.episode_names = [e.name for e in self._episodes]
        self.episode_lengths = [e.length for e in self._episodes]
        self.episode_tasks = [e.task for e in self._episodes]
        if skip_bad:
            self._screen_episodes()

    # -- metadata --

    def _read_v3_meta(self) -> tuple[list[dict[str, Any]], list[str]]:
        import pandas as pd
        import pyarrow.parquet as pq

        paths = sorted((self.root / "meta" / "episodes").glob("*/*.parquet"))
        if not paths:
            raise DatasetError("no episode metadata files meta/episodes/*/*.parquet", path=self.root / "meta")
        rows: list[dict[str, Any]] = []
        for p in paths:
            names = [c for c in pq.read_schema(p).names if not c.startswith("stats/")]
            rows += pq.read_table(p, columns=names).to_pylist()
        rows.sort(key=lambda r: r["episode_index"])
        tasks_df = pd.read_parquet(self.root / TASKS_PATH)
        names_by_index = {int(i): str(t) for t, i in zip(tasks_df.index, tasks_df["task_index"])}
        tasks = [names_by_index.get(i, f"task_{i}") for i in range(max(names_by_index, default=-1) + 1)]
        template = self.info.get("data_path", DATA_PATH)
        vtemplate = self.info.get("video_path") or VIDEO_PATH
        out = []
        for r in rows:
            ep = {
                "index": int(r["episode_index"]),
                "length": int(r["length"]),
                "data_file": self.root
                / template.format(
                    chunk_index=int(r["data/chunk_index"]), file_index=int(r["data/file_index"])
                ),
                "videos": {},
            }
            for key, dtype in self._visual.items():
                if dtype != "video":
                    continue
                try:
                    path = self.root / vtemplate.format(
                        video_key=key,
                        chunk_index=int(r[f"videos/{key}/chunk_index"]),
                        file_index=int(r[f"videos/{key}/file_index"]),
                    )
                    ep["videos"][key] = (
                        path,
                        float(r[f"videos/{key}/from_timestamp"]),
                        float(r[f"videos/{key}/to_timestamp"]),
                    )
                except KeyError as e:
                    raise DatasetError(f"episode metadata has no column {e}", path=paths[0]) from e
            out.append(ep)
        return out, tasks

    def _read_v2_meta(self) -> tuple[list[dict[str, Any]], list[str]]:
        def jsonl(name: str) -> list[dict[str, Any]]:
            path = self.root / "meta" / name
            try:
                return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            except (OSError, ValueError) as e:
                raise DatasetError(f"cannot read {name}: {e}", path=path) from e

        task_rows = jsonl("tasks.jsonl")
        by_index = {int(t["task_index"]): str(t["task"]) for t in task_rows}
        tasks = [by_index.get(i, f"task_{i}") for i in range(max(by_index, default=-1) + 1)]
        chunks_size = int(self.info.get("chunks_size", 1000))
        template = self.info["data_path"]
        vtemplate = self.info.get("video_path")
        out = []
        for r in sorted(jsonl("episodes.jsonl"), key=lambda r: r["episode_index"]):
            idx = int(r["episode_index"])
            chunk = idx // chunks_size
            ep = {
                "index": idx,
                "length": int(r["length"]),
                "data_file": self.root / template.format(episode_chunk=chunk, episode_index=idx),
                "videos": {},
            }
            for key, dtype in self._visual.items():
                if dtype == "video":
                    path = self.root / vtemplate.format(episode_chunk=chunk, video_key=key, episode_index=idx)
                    ep["videos"][key] = (path, 0.0, None)
            out.append(ep)
        return out, tasks

    def _index_frames(self, episodes: list[dict[str, Any]]) -> list[_Ep]:
        """Read frame and task indices of every data file once; check them against the metadata."""
        import pyarrow.parquet as pq

        by_file: dict[Path, list[dict[str, Any]]] = {}
        for ep in episodes:
            by_file.setdefault(ep["data_file"], []).append(ep)
        result: dict[int, _Ep] = {}
        for path, eps in by_file.items():
            try:
                table = pq.read_table(path, columns=["episode_index", "frame_index", "timestamp", TASK_INDEX])
                cols = {k: np.asarray(table[k]) for k in table.column_names}
            except Exception as e:  # missing file or missing columns
                err = DatasetError(f"cannot read data file: {e}", path=path)
                for ep in eps:
                    self._fail(ep["index"], err)
                continue
            order = np.argsort(cols["episode_index"], kind="stable")
            sorted_eps = cols["episode_index"][order]
            for ep in eps:
                name = f"episode_{ep['index']:06d}"
                try:
                    lo, hi = np.searchsorted(sorted_eps, [ep["index"], ep["index"] + 1])
                    rows = order[lo:hi]
                    rows = rows[np.argsort(cols["frame_index"][rows], kind="stable")]
                    n = ep["length"]
                    if len(rows) != n:
                        raise DatasetError(
                            f"stream lengths disagree: episode metadata says {n} frames, the data file has {len(rows)}",
                            path=path,
                            episode=name,
                        )
                    frames = cols["frame_index"][rows]
                    if not np.array_equal(frames, np.arange(n)):
                        bad = int(np.argmax(frames != np.arange(n)))
                        raise DatasetError(
                            f"frame_index is not 0..{n - 1}", path=path, episode=name, frame=bad
                        )
                    stamps = cols["timestamp"][rows].astype(np.float64)
                    check_finite(stamps, "timestamp", path=path, episode=name)
                    videos = {}
                    for key, (vpath, t0, t1) in ep["videos"].items():
                        if t1 is not None and abs((t1 - t0) * self.fps - n) > 1.0:
                            raise DatasetError(
                                f"stream lengths disagree: video {key} spans {(t1 - t0) * self.fps:.1f} "
                                f"frames ({t0:.3f}s to {t1:.3f}s), the data has {n}",
                                path=vpath,
                                episode=name,
                            )
                        if not vpath.is_file():
                            raise DatasetError("missing video file", path=vpath, episode=name)
                        videos[key] = (vpath, t0)
                    result[ep["index"]] = _Ep(
                        index=ep["index"],
                        name=name,
                        length=n,
                        task=int(cols[TASK_INDEX][rows[0]]),
                        data_file=path,
                        rows=rows.astype(np.int64),
                        timestamps=stamps,
                        videos=videos,
                    )
                except DatasetError as err:
                    self._fail(ep["index"], err)
        return [result[i] for i in sorted(result)]

    def _fail(self, index: int, err: DatasetError) -> None:
        if not self.skip_bad:
            raise err
        self.skipped.append(SkippedEpisode(f"episode_{index:06d}", str(err)))

    # -- data --

    def _data_table(self, path: Path) -> Any:
        import pyarrow.parquet as pq

        cache = self._proc_cache()
        if cache.get("data_path") != path:
            columns = [OBS_STATE, ACTION, *self._tactile_key.values(), *self.extra_features, TASK_INDEX]
            columns += [k for k, d in self._visual.items() if d == "image"]
            try:
                cache["data"] = pq.read_table(path, columns=columns)
            except Exception as e:
                raise DatasetError(f"cannot read data file: {e}", path=path) from e
            cache["data_path"] = path
        return cache["data"]

    def episode_arrays(self, ep: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        table = self._data_table(e.data_file).take(e.rows)
        out = {
            OBS_STATE: _column_array(table[OBS_STATE], self.state_dim, OBS_STATE, e.data_file, e.name),
            ACTION: _column_array(table[ACTION], self.action_dim, ACTION, e.data_file, e.name),
        }
        for s in self.tactile_sensors:
            key = self._tactile_key[s]
            out[tactile_key(s)] = _column_array(table[key], self.taxels[s], key, e.data_file, e.name)
        out[TASK_INDEX] = np.asarray(table[TASK_INDEX], dtype=np.int64)
        return out

    def episode_extras(self, ep: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        table = self._data_table(e.data_file).take(e.rows)
        out = {}
        for key in self.extra_features:
            col = table[key].combine_chunks()
            try:
                if hasattr(col, "flatten"):  # list features: [N, k] in their own dtype
                    values = col.flatten().to_numpy(zero_copy_only=False)
                    out[key] = values.reshape(len(col), -1) if len(col) else values.reshape(0, 0)
                else:
                    out[key] = col.to_numpy(zero_copy_only=False)
            except Exception as err:  # nulls in a numeric column, ragged lists
                raise DatasetError(
                    f"cannot read feature {key}: {err}", path=e.data_file, episode=e.name
                ) from err
        return out

    def read_tactile(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        e = self._episodes[ep]
        table = self._data_table(e.data_file)
        row = int(e.rows[frame])
        out = {}
        for s in self.tactile_sensors:
            key = self._tactile_key[s]
            out[s] = _column_array(table[key].slice(row, 1), self.taxels[s], key, e.data_file, e.name)[0]
        return out

    def read_images(
        self, ep: int, frame: int, *, fit: tuple[int, int] | None = None, fit_mode: str = "letterbox"
    ) -> dict[str, np.ndarray]:
        from deco.data.video import DecoderPool

        e = self._episodes[ep]
        cache = self._proc_cache()
        pool = cache.get("decoders")
        if pool is None:
            pool = cache["decoders"] = DecoderPool(self.max_open_videos)
        return {
            cam: self._frame(e, frame, key, pool, fit=fit, fit_mode=fit_mode)
            for cam, key in self._camera_key.items()
        }

    def read_tactile_images(self, ep: int, frame: int) -> dict[str, np.ndarray]:
        from deco.data.video import DecoderPool

        e = self._episodes[ep]
        cache = self._proc_cache()
        pool = cache.get("decoders")
        if pool is None:
            pool = cache["decoders"] = DecoderPool(self.max_open_videos)
        return {s: self._frame(e, frame, key, pool) for s, key in self._tactile_image_key.items()}

    def _frame(
        self,
        e: _Ep,
        frame: int,
        key: str,
        pool: Any,
        *,
        fit: tuple[int, int] | None = None,
        fit_mode: str = "letterbox",
    ) -> np.ndarray:
        if key not in e.videos:
            return self._png_frame(e, frame, key)
        path, t0 = e.videos[key]
        try:
            return pool.get(path).frame_at(t0 + float(e.timestamps[frame]), fit=fit, fit_mode=fit_mode)
        except DatasetError as err:
            raise DatasetError(err.reason, path=path, episode=e.name, frame=frame) from err

    def _png_frame(self, e: _Ep, frame: int, key: str) -> np.ndarray:
        cell = self._data_table(e.data_file)[key][int(e.rows[frame])].as_py()
        data = cell.get("bytes") if isinstance(cell, dict) else None
        if data:
            return decode_image(bytes(data), e.name, frame, where=f"{e.data_file} ({key})")
        rel = cell.get("path") if isinstance(cell, dict) else None
        if rel:
            return decode_image(self.root / rel, e.name, frame)
        raise DatasetError(
            f"image {key} has neither bytes nor path",
            path=e.data_file,
            episode=e.name,
            frame=frame,
        )

    def close(self) -> None:
        cache = self.__dict__.get("_cache")
        if cache and cache.get("decoders") is not None and cache["pid"] == os.getpid():
            cache["decoders"].close()
        super().close()


# The writer lives in deco.data.lerobot_writer (it imports nothing of this reader); this name stays for
# callers that import it from here.
from deco.data.lerobot_writer import LeRobotWriter  # noqa: E402, F401
