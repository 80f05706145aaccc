"""LeRobot v3.0 writer with tactile features (see `deco.data.lerobot` for the layout)."""

from __future__ import annotations

import io
import json
import os
import shutil
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from deco import atomic
from deco.constants import (
    ACTION,
    CAMERAS,
    INSPIRE_HAND,
    JOINT_NAMES,
    OBS_STATE,
    TASK_INDEX,
    image_key,
    tactile_key,
)
from deco.data.lerobot_format import (
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    INFO_PATH,
    STATS_PATH,
    VIDEO_PATH,
    next_file,
)
from deco.data.lerobot_stats import StatsAccumulator, stats_to_json


class LeRobotWriter:
    """Writes a LeRobot v3.0 dataset with state, action, tactile and camera features.

        with LeRobotWriter(root, fps=30, tasks=["wipe the table"]) as w:
            w.add_episode(images={"left": [N,H,W,3], ...}, state=[N,28], action=[N,28],
                          tactile={"left": [N,1062], ...}, task=0)

    Episodes are appended to the current data parquet and mp4 files until they pass
    `data_files_size_in_mb` / `video_files_size_in_mb`, as LeRobot does. Everything is written under a
    temporary folder beside `root` and renamed to `root` by `finish()`, so an interrupted conversion never
    leaves a dataset that looks complete. Video is H.264 (libx264, yuv420p, CRF 18, key frame every 2
    frames) unless `codec="av1"` (libsvtav1, LeRobot's default); `video=False` stores PNG images in the
    data parquet instead.
    """

    def __init__(
        self,
        root: str | Path,
        *,
        fps: float,
        cameras: Sequence[str] = CAMERAS,
        state_names: Sequence[str] | Mapping[str, Any] | None = JOINT_NAMES,
        action_names: Sequence[str] | Mapping[str, Any] | None = JOINT_NAMES,
        state_dim: int | None = None,
        action_dim: int | None = None,
        tactile: Mapping[str, int] | None = None,
        extra_features: Mapping[str, Mapping[str, Any]] | None = None,
        tasks: Sequence[str] = (),
        video: bool = True,
        codec: str = "h264",
        crf: int | None = None,
        robot_type: str | None = "deco50",
        chunks_size: int = 1000,
        data_files_size_in_mb: float = 100,
        video_files_size_in_mb: float = 500,
        image_stats_frames: int = 16,
        overwrite: bool = False,
    ) -> None:
        self.root = Path(root)
        if self.root.exists() and not overwrite:
            raise FileExistsError(f"{self.root} already exists (pass overwrite=True to replace it)")
        self.fps = fps
        self.cameras = tuple(cameras)
        # names as LeRobot keeps them: a list, a dict of lists, or None; the width comes from them or is given
        self.state_names = list(state_names) if isinstance(state_names, (list, tuple)) else state_names
        self.action_names = list(action_names) if isinstance(action_names, (list, tuple)) else action_names
        self.state_dim = _width(state_dim, self.state_names, "state")
        self.action_dim = _width(action_dim, self.action_names, "action")
        self.extra_features = {k: dict(v) for k, v in (extra_features or {}).items()}
        for key, ft in self.extra_features.items():
            if not isinstance(ft.get("shape"), (list, tuple)) or "dtype" not in ft:
                raise ValueError(f"extra feature {key!r} needs a dtype and a shape, got {ft}")
        self.tactile = dict(
            {"left": INSPIRE_HAND.num_taxels, "right": INSPIRE_HAND.num_taxels}
            if tactile is None
            else tactile
        )
        self.tasks = list(tasks)
        self.video = video
        self.codec = codec
        self.crf = crf
        self.robot_type = robot_type
        self.chunks_size = chunks_size
        self.data_limit = data_files_size_in_mb * 1024**2
        self.video_limit = video_files_size_in_mb * 1024**2
        self.image_stats_frames = image_stats_frames
        self.overwrite = overwrite
        self._tmp = self.root.parent / f".{self.root.name}.partial-{uuid.uuid4().hex[:8]}"
        self._tmp.mkdir(parents=True)
        self._episodes: list[dict[str, Any]] = []
        self._stats = StatsAccumulator()
        self._image_shapes: dict[str, tuple[int, int]] = {}
        self._frames = 0
        self._data = {"chunk": 0, "file": 0, "writer": None, "bytes": 0}
        self._videos: dict[str, dict[str, Any]] = {
            c: {"chunk": 0, "file": 0, "encoder": None, "frames": 0} for c in self.cameras
        }
        self._finished = False

    # -- features --

    def _features(self) -> dict[str, Any]:
        feats: dict[str, Any] = {}
        for cam in self.cameras:
            h, w = self._image_shapes.get(cam, (0, 0))
            ft: dict[str, Any] = {
                "dtype": "video" if self.video else "image",
                "shape": [h, w, 3],
                "names": ["height", "width", "channels"],
            }
            if self.video:
                ft["info"] = {
                    "video.height": h,
                    "video.width": w,
                    "video.codec": self.codec,
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": False,
                    "video.fps": self.fps,
                    "video.channels": 3,
                    "has_audio": False,
                }
            feats[image_key(cam)] = ft
        feats[OBS_STATE] = {"dtype": "float32", "shape": [self.state_dim], "names": self.state_names}
        feats[ACTION] = {"dtype": "float32", "shape": [self.action_dim], "names": self.action_names}
        for s, k in self.tactile.items():
            feats[tactile_key(s)] = {"dtype": "float32", "shape": [k], "names": None}
        for key, ft in self.extra_features.items():
            feats[key] = {"dtype": ft["dtype"], "shape": list(ft["shape"]), "names": ft.get("names")}
        for key, dtype in (
            ("timestamp", "float32"),
            ("frame_index", "int64"),
            ("episode_index", "int64"),
            ("index", "int64"),
            (TASK_INDEX, "int64"),
        ):
            feats[key] = {"dtype": dtype, "shape": [1], "names": None}
        for ft in feats.values():
            if ft["dtype"] not in ("video", "image"):
                ft["fps"] = self.fps
        return feats

    def _schema(self) -> Any:
        import pyarrow as pa

        fields = [
            pa.field(OBS_STATE, pa.list_(pa.float32(), self.state_dim)),
            pa.field(ACTION, pa.list_(pa.float32(), self.action_dim)),
            *(pa.field(tactile_key(s), pa.list_(pa.float32(), k)) for s, k in self.tactile.items()),
            *(pa.field(k, _extra_type(ft)) for k, ft in self.extra_features.items()),
        ]
        if not self.video:
            fields += [
                pa.field(image_key(c), pa.struct([("bytes", pa.binary()), ("path", pa.string())]))
                for c in self.cameras
            ]
        fields += [
            pa.field("timestamp", pa.float32()),
            pa.field("frame_index", pa.int64()),
            pa.field("episode_index", pa.int64()),
            pa.field("index", pa.int64()),
            pa.field(TASK_INDEX, pa.int64()),
        ]
        # The `huggingface` schema metadata tells `datasets` (and LeRobot's streaming dataset) that a
        # {bytes, path} struct is an Image and a fixed list is a vector feature, as `datasets` writes it.
        hf = {"info": {"features": {f.name: _hf_feature(f.type) for f in fields}}}
        return pa.schema(fields, metadata={"huggingface": json.dumps(hf)})

    # -- episodes --

    def _task_index(self, task: int | str) -> tuple[int, str]:
        if isinstance(task, str):
            if task not in self.tasks:
                self.tasks.append(task)
            return self.tasks.index(task), task
        if not 0 <= task < len(self.tasks):
            self.tasks += [f"task_{i}" for i in range(len(self.tasks), task + 1)]
        return int(task), self.tasks[task]

    def add_episode(
        self,
        *,
        images: Mapping[str, np.ndarray] | Iterable[Mapping[str, np.ndarray]],
        state: np.ndarray,
        action: np.ndarray,
        tactile: Mapping[str, np.ndarray] | None = None,
        task: int | str = 0,
        extras: Mapping[str, np.ndarray] | None = None,
        **_ignored: Any,
    ) -> int:
        """Append one episode; returns its episode_index.

        images: {camera: uint8 [N,H,W,3]} or an iterable yielding {camera: uint8 [H,W,3]} per frame (so a
        long episode need not sit in memory); task: an index into `tasks` or a task string.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self._finished:
            raise RuntimeError("finish() was called; this writer is closed")
        state = np.asarray(state, dtype=np.float32)
        action = np.asarray(action, dtype=np.float32)
        tactile = dict(tactile or {})
        n = len(state)
        if n == 0:
            raise ValueError("an episode needs at least one frame")
        if state.shape != (n, self.state_dim) or action.shape != (n, self.action_dim):
            raise ValueError(
                f"state/action must be [{n},{self.state_dim}] / [{n},{self.action_dim}]; got {state.shape}, "
                f"{action.shape}"
            )
        extras = dict(extras or {})
        if set(extras) != set(self.extra_features):
            raise ValueError(
                f"extras must have the features {sorted(self.extra_features)}; got {sorted(extras)}"
            )
        extra_arrays = {}
        for key, ft in self.extra_features.items():
            x = np.asarray(extras[key], dtype=np.dtype(ft["dtype"]))
            width = int(np.prod(ft["shape"]))
            if x.size != n * width:
                raise ValueError(
                    f"extra feature {key!r} must have {width} values per frame; got shape {x.shape}"
                )
            extra_arrays[key] = x.reshape(n, width)
        if set(tactile) != set(self.tactile):
            raise ValueError(f"tactile must have the sensors {sorted(self.tactile)}; got {sorted(tactile)}")
        tac = {s: np.asarray(tactile[s], dtype=np.float32) for s in self.tactile}
        for s, t in tac.items():
            if t.shape != (n, self.tactile[s]):
                raise ValueError(f"tactile[{s!r}] must be [{n},{self.tactile[s]}]; got {t.shape}")
        for name, arr in (
            ("state", state),
            ("action", action),
            *((f"tactile[{s}]", t) for s, t in tac.items()),
        ):
            if not np.isfinite(arr).all():
                raise ValueError(f"{name} contains NaN or inf")
        ep_index = len(self._episodes)
        task_index, task_name = self._task_index(task)

        # images: video files (one per camera, shared by episodes) or PNG bytes in the data parquet
        frames_iter = _iter_frames(images, self.cameras, n)
        stats_every = max(1, n // max(1, self.image_stats_frames))
        samples: dict[str, list[np.ndarray]] = {c: [] for c in self.cameras}
        png: dict[str, list[dict[str, Any]]] = {c: [] for c in self.cameras}
        starts = {}
        for cam in self.cameras:
            v = self._videos[cam]
            starts[cam] = (v["chunk"], v["file"], v["frames"])
        count = 0
        for f, views in enumerate(frames_iter):
            for cam in self.cameras:
                im = views[cam]
                self._check_image(cam, im, f)
                if self.video:
                    self._encoder(cam).add(im)
                else:
                    png[cam].append({"bytes": _png_bytes(im), "path": None})
                if f % stats_every == 0:
                    samples[cam].append(im[::4, ::4])
            count += 1
        if count != n:
            raise ValueError(f"images have {count} frames but state has {n}")

        ep_row: dict[str, Any] = {"episode_index": ep_index, "tasks": [task_name], "length": n}
        columns: dict[str, Any] = {
            OBS_STATE: pa.FixedSizeListArray.from_arrays(pa.array(state.reshape(-1)), self.state_dim),
            ACTION: pa.FixedSizeListArray.from_arrays(pa.array(action.reshape(-1)), self.action_dim),
        }
        for s, t in tac.items():
            columns[tactile_key(s)] = pa.FixedSizeListArray.from_arrays(
                pa.array(t.reshape(-1)), self.tactile[s]
            )
        for key, x in extra_arrays.items():
            ft = self.extra_features[key]
            if _is_scalar(ft):
                columns[key] = pa.array(x.reshape(-1))
            else:
                columns[key] = pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1)), x.shape[1])
        if not self.video:
            for cam in self.cameras:
                columns[image_key(cam)] = pa.array(
                    png[cam], type=pa.struct([("bytes", pa.binary()), ("path", pa.string())])
                )
        columns["timestamp"] = pa.array((np.arange(n) / self.fps).astype(np.float32))
        columns["frame_index"] = pa.array(np.arange(n, dtype=np.int64))
        columns["episode_index"] = pa.array(np.full(n, ep_index, dtype=np.int64))
        columns["index"] = pa.array(np.arange(self._frames, self._frames + n, dtype=np.int64))
        columns[TASK_INDEX] = pa.array(np.full(n, task_index, dtype=np.int64))
        table = pa.table(columns, schema=self._schema())

        d = self._data
        if d["writer"] is not None and d["bytes"] >= self.data_limit:
            d["writer"].close()
            d["writer"], d["bytes"] = None, 0
            d["chunk"], d["file"] = next_file(d["chunk"], d["file"], self.chunks_size)
        if d["writer"] is None:
            path = self._tmp / DATA_PATH.format(chunk_index=d["chunk"], file_index=d["file"])
            path.parent.mkdir(parents=True, exist_ok=True)
            d["writer"] = pq.ParquetWriter(path, table.schema)
        d["writer"].write_table(table)
        d["bytes"] += table.nbytes
        ep_row.update({"data/chunk_index": d["chunk"], "data/file_index": d["file"]})
        ep_row.update({"dataset_from_index": self._frames, "dataset_to_index": self._frames + n})

        if self.video:
            for cam in self.cameras:
                chunk, file, first = starts[cam]  # files rotate only between episodes
                key = image_key(cam)
                ep_row[f"videos/{key}/chunk_index"] = chunk
                ep_row[f"videos/{key}/file_index"] = file
                ep_row[f"videos/{key}/from_timestamp"] = first / self.fps
                ep_row[f"videos/{key}/to_timestamp"] = (first + n) / self.fps
                self._maybe_rotate_video(cam)
        ep_row["meta/episodes/chunk_index"] = 0
        ep_row["meta/episodes/file_index"] = 0

        ep_stats = {OBS_STATE: self._stats.of(state), ACTION: self._stats.of(action)}
        for s, t in tac.items():
            ep_stats[tactile_key(s)] = self._stats.of(t)
        for cam in self.cameras:
            ep_stats[image_key(cam)] = self._stats.of(np.stack(samples[cam]), image=True, frames=n)
        for key in ("timestamp", "frame_index", "episode_index", "index", TASK_INDEX):
            ep_stats[key] = self._stats.of(np.asarray(columns[key]).reshape(n, 1))
        for key, x in extra_arrays.items():
            ep_stats[key] = self._stats.of(x.astype(np.float64))
        self._stats.episodes.append(ep_stats)
        for feat, st in ep_stats.items():
            for name, value in st.items():
                ep_row[f"stats/{feat}/{name}"] = np.asarray(value).tolist()
        self._episodes.append(ep_row)
        self._frames += n
        return ep_index

    def _check_image(self, cam: str, im: np.ndarray, frame: int) -> None:
        if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3:
            raise ValueError(
                f"camera {cam!r} frame {frame}: expected uint8 [H,W,3], got {im.dtype} {im.shape}"
            )
        shape = self._image_shapes.setdefault(cam, im.shape[:2])
        if im.shape[:2] != shape:
            raise ValueError(
                f"camera {cam!r} frame {frame}: size {im.shape[:2]} differs from earlier frames {shape}"
            )

    def _encoder(self, cam: str) -> Any:
        from deco.data.video import VideoEncoder

        v = self._videos[cam]
        if v["encoder"] is None:
            h, w = self._image_shapes[cam]
            path = self._tmp / VIDEO_PATH.format(
                video_key=image_key(cam), chunk_index=v["chunk"], file_index=v["file"]
            )
            v["encoder"] = VideoEncoder(path, fps=self.fps, width=w, height=h, codec=self.codec, crf=self.crf)
            v["frames"] = 0
        v["frames"] += 1
        return v["encoder"]

    def _maybe_rotate_video(self, cam: str) -> None:
        v = self._videos[cam]
        enc = v["encoder"]
        # The encoder may not have written anything yet (x264 and SVT-AV1 buffer their first frames).
        if enc is not None and enc.path.is_file() and enc.path.stat().st_size >= self.video_limit:
            enc.close()
            v["encoder"] = None
            v["chunk"], v["file"] = next_file(v["chunk"], v["file"], self.chunks_size)
            v["frames"] = 0

    # -- finishing --

    def finish(self) -> Path:
        """Close all files, write the metadata and move the dataset into place; returns its root."""
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self._finished:
            return self.root
        if not self._episodes:
            raise ValueError("no episodes were added")
        if self._data["writer"] is not None:
            self._data["writer"].close()
        for v in self._videos.values():
            if v["encoder"] is not None:
                v["encoder"].close()
        meta = self._tmp / "meta"
        path = self._tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self._episodes), path)
        pd.DataFrame({"task_index": list(range(len(self.tasks)))}, index=self.tasks).to_parquet(
            meta / "tasks.parquet"
        )
        atomic.write_json(self._tmp / STATS_PATH, stats_to_json(self._stats.aggregate()), indent=4)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": self.robot_type,
            "total_episodes": len(self._episodes),
            "total_frames": self._frames,
            "total_tasks": len(self.tasks),
            "chunks_size": self.chunks_size,
            "data_files_size_in_mb": self.data_limit / 1024**2,
            "video_files_size_in_mb": self.video_limit / 1024**2,
            "fps": self.fps,
            "splits": {"train": f"0:{len(self._episodes)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.video else None,
            "features": self._features(),
        }
        atomic.write_json(self._tmp / INFO_PATH, info, indent=4)
        if self.root.exists():
            shutil.rmtree(self.root)
        os.replace(self._tmp, self.root)
        self._finished = True
        return self.root

    def abort(self) -> None:
        """Drop everything written so far."""
        if self._data["writer"] is not None:
            self._data["writer"].close()
        for v in self._videos.values():
            if v["encoder"] is not None:
                v["encoder"].close()
        shutil.rmtree(self._tmp, ignore_errors=True)
        self._finished = True

    def __enter__(self) -> LeRobotWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.finish()
        else:
            self.abort()


def _iter_frames(
    images: Mapping[str, np.ndarray] | Iterable[Mapping[str, np.ndarray]], cameras: tuple[str, ...], n: int
) -> Iterable[Mapping[str, np.ndarray]]:
    if isinstance(images, Mapping):
        if set(images) != set(cameras):
            raise ValueError(f"images must have the cameras {cameras}; got {sorted(images)}")
        for cam in cameras:
            if len(images[cam]) != n:
                raise ValueError(f"images[{cam!r}] has {len(images[cam])} frames but state has {n}")
        return ({cam: images[cam][f] for cam in cameras} for f in range(n))
    return images


def _width(dim: int | None, names: Any, what: str) -> int:
    if dim is not None:
        return int(dim)
    if isinstance(names, list):
        return len(names)
    raise ValueError(f"{what}_dim is needed when {what}_names is not a list (got {names!r})")


def _is_scalar(ft: Mapping[str, Any]) -> bool:
    return list(ft["shape"]) in ([], [1]) and not (isinstance(ft.get("names"), list) and ft["names"])


def _extra_type(ft: Mapping[str, Any]) -> Any:
    import pyarrow as pa

    value = pa.from_numpy_dtype(np.dtype(ft["dtype"]))
    return value if _is_scalar(ft) else pa.list_(value, int(np.prod(ft["shape"])))


def _hf_feature(t: Any) -> dict[str, Any]:
    """The `datasets` (4.x) feature description of an arrow type this writer uses."""
    import pyarrow as pa

    if pa.types.is_struct(t):
        return {"_type": "Image"}
    if pa.types.is_fixed_size_list(t):
        return {"feature": _hf_feature(t.value_type), "length": t.list_size, "_type": "List"}
    if pa.types.is_string(t):
        return {"dtype": "string", "_type": "Value"}
    return {"dtype": np.dtype(t.to_pandas_dtype()).name, "_type": "Value"}


def _png_bytes(im: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(im).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()
