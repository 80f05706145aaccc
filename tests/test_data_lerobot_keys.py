"""LeRobot datasets that are not ours: other camera and tactile names, explicit key maps, and a conversion
that keeps names, robot type, fps and the features DECO does not train on."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from PIL import Image

from deco.constants import ACTION, OBS_STATE, tactile_key
from deco.data import ChunkDataset, DatasetError, open_dataset
from deco.data.convert import convert_to_lerobot

FPS = 30
H, W = 32, 48
NAMES = [f"joint_{i}" for i in range(28)]


def _png(im):
    buf = io.BytesIO()
    Image.fromarray(im).save(buf, format="PNG")
    return {"bytes": buf.getvalue(), "path": None}


def write_foreign(root, lengths=(4, 3)):
    """A v3.0 dataset as another project writes it: `observation.image` and `observation.images.wrist`
    (PNG in the parquet), tactile in `observation.state.tactile_left` and as `observation.images.tactile_right`
    images, `next.reward` / `next.done`, a string feature, robot_type koch, integer fps."""
    rng = np.random.default_rng(0)
    n_all = sum(lengths)
    tactile_right = rng.integers(0, 255, (n_all, H, W, 3), dtype=np.uint8)
    data = {
        "observation.image": [_png(rng.integers(0, 255, (H, W, 3), dtype=np.uint8)) for _ in range(n_all)],
        "observation.images.wrist": [
            _png(rng.integers(0, 255, (H, W, 3), dtype=np.uint8)) for _ in range(n_all)
        ],
        "observation.images.tactile_right": [_png(im) for im in tactile_right],
        "observation.state": rng.normal(size=(n_all, 28)).astype(np.float32),
        "action": rng.normal(size=(n_all, 28)).astype(np.float32),
        "observation.state.tactile_left": rng.integers(0, 4096, (n_all, 6)).astype(np.float32),
        "next.reward": rng.normal(size=n_all).astype(np.float32),
        "next.done": np.zeros(n_all, dtype=bool),
        "language": ["pick the cube"] * n_all,
    }
    ep = np.concatenate([np.full(n, i) for i, n in enumerate(lengths)])
    frame = np.concatenate([np.arange(n) for n in lengths])
    data["next.done"][np.cumsum(lengths) - 1] = True
    img = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    cols = {
        k: pa.array(v, type=img) if k.startswith("observation.image") else v
        for k, v in data.items()
        if not isinstance(v, np.ndarray) or v.ndim == 1
    }
    for k in ("observation.state", "action", "observation.state.tactile_left"):
        cols[k] = pa.FixedSizeListArray.from_arrays(pa.array(data[k].reshape(-1)), data[k].shape[1])
    cols["timestamp"] = pa.array((frame / FPS).astype(np.float32))
    cols["frame_index"] = pa.array(frame.astype(np.int64))
    cols["episode_index"] = pa.array(ep.astype(np.int64))
    cols["index"] = pa.array(np.arange(n_all, dtype=np.int64))
    cols["task_index"] = pa.array(np.zeros(n_all, dtype=np.int64))
    (root / "data/chunk-000").mkdir(parents=True)
    pq.write_table(pa.table(cols), root / "data/chunk-000/file-000.parquet")
    rows, start = [], 0
    for i, n in enumerate(lengths):
        rows.append(
            {
                "episode_index": i,
                "tasks": ["pick the cube"],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": start,
                "dataset_to_index": start + n,
            }
        )
        start += n
    (root / "meta/episodes/chunk-000").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")
    pd.DataFrame({"task_index": [0]}, index=pd.Index(["pick the cube"], name="task")).to_parquet(
        root / "meta/tasks.parquet"
    )
    image = {"dtype": "image", "shape": [H, W, 3], "names": ["height", "width", "channels"]}
    feats = {
        "observation.image": image,
        "observation.images.wrist": image,
        "observation.images.tactile_right": image,
        "observation.state": {"dtype": "float32", "shape": [28], "names": NAMES},
        "action": {"dtype": "float32", "shape": [28], "names": {"motors": NAMES}},
        "observation.state.tactile_left": {"dtype": "float32", "shape": [6], "names": None},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
        "language": {"dtype": "string", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        **{
            k: {"dtype": "int64", "shape": [1], "names": None}
            for k in ("frame_index", "episode_index", "index")
        },
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    info = {
        "codebase_version": "v3.0",
        "robot_type": "koch",
        "fps": FPS,
        "chunks_size": 1000,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": feats,
    }
    (root / "meta/info.json").write_text(json.dumps(info))
    return {**data, "tactile_right": tactile_right}


def test_other_camera_and_tactile_names_are_read_and_the_rest_reported(tmp_path):
    data = write_foreign(tmp_path / "ds")
    src = open_dataset(tmp_path / "ds")
    assert src.cameras == ("image", "wrist")  # the single-camera name is a camera too
    assert src.tactile_sensors == ("left",) and src.taxels == {"left": 6}
    np.testing.assert_array_equal(
        src.episode_arrays(1)[tactile_key("left")], data["observation.state.tactile_left"][4:]
    )
    assert src.tactile_images == ("right",)  # observation.images.tactile_right: tactile as images
    assert set(src.unused_features) == {"language"} and "not numeric" in src.unused_features["language"]
    assert set(src.extra_features) == {"next.reward", "next.done"}
    assert "not read: language" in src.describe()
    ds = ChunkDataset(src, [0, 1], 2, image_size=(32, 32))
    sample = ds[5]
    assert sample["observation.images.image"].shape == (3, 32, 32)
    assert sample["observation.images.wrist"].shape == (3, 32, 32)
    tac = sample[tactile_key("right")]
    assert tac.dtype == torch.uint8 and tac.shape == (3, H, W)
    np.testing.assert_array_equal(tac.permute(1, 2, 0).numpy(), data["tactile_right"][5])
    assert sample[tactile_key("left")].dtype == torch.float32
    fit = ChunkDataset(src, [0, 1], 2, image_size=(32, 32), tactile_image_size=(16, 24))
    assert fit[0][tactile_key("right")].shape == (3, 16, 24)


def test_explicit_key_maps(tmp_path):
    write_foreign(tmp_path / "ds")
    src = open_dataset(
        tmp_path / "ds",
        camera_keys="observation.images.wrist=left,observation.image=right",
        tactile_keys={"observation.state.tactile_left": "hand"},
    )
    assert src.cameras == ("left", "right") and src.tactile_sensors == ("hand",) and src.tactile_images == ()
    assert "observation.images.tactile_right" in src.unused_features
    with pytest.raises(DatasetError, match="does not have"):
        open_dataset(tmp_path / "ds", camera_keys="observation.images.top")
    with pytest.raises(DatasetError, match="not video or image"):
        open_dataset(tmp_path / "ds", camera_keys="next.reward")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run(
        [sys.executable, "-m", "deco", "stats", str(tmp_path / "ds"), "--out", str(tmp_path / "s.json")]
        + ["--camera-keys", "observation.image", "--tactile-keys", "observation.state.tactile_left=left"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    assert "not reading feature language" in r.stderr
    assert "not reading feature observation.images.wrist" in r.stderr
    assert tactile_key("left") in json.loads((tmp_path / "s.json").read_text())


def test_convert_keeps_names_robot_type_fps_and_extra_features(tmp_path):
    data = write_foreign(tmp_path / "ds")
    dst, _ = convert_to_lerobot(open_dataset(tmp_path / "ds"), tmp_path / "out", video=False)
    info = json.loads((dst / "meta/info.json").read_text())
    assert info["robot_type"] == "koch"
    assert info["fps"] == FPS and isinstance(info["fps"], int)
    assert info["features"][OBS_STATE]["names"] == NAMES
    assert info["features"][ACTION]["names"] == {"motors": NAMES}
    assert info["features"]["next.reward"]["dtype"] == "float32"
    assert info["features"]["next.done"]["dtype"] == "bool"
    out = open_dataset(dst)
    assert out.cameras == ("image", "wrist") and out.tactile_images == ("right",)
    np.testing.assert_array_equal(out.read_tactile_images(1, 2)["right"], data["tactile_right"][6])
    assert set(out.extra_features) == {"next.reward", "next.done"}
    extras = out.episode_extras(0)
    np.testing.assert_array_equal(extras["next.reward"], data["next.reward"][:4])
    assert extras["next.done"].tolist() == [False, False, False, True]
    table = pq.read_table(dst / "data/chunk-000/file-000.parquet")
    assert table.schema.field("next.done").type == pa.bool_()
    np.testing.assert_array_equal(out.episode_arrays(1)[OBS_STATE], data["observation.state"][4:])


def test_two_dimensional_taxel_grids_and_tactile_in_plural_states():
    from pathlib import Path

    from deco.data.lerobot import _column_array
    from deco.data.lerobot_keys import map_features

    grid = pa.array([[[1, 2, 3], [4, 5, 6]], [[7, 8, 9], [10, 11, 12]]], type=pa.list_(pa.list_(pa.int16())))
    np.testing.assert_array_equal(_column_array(grid, 6, "t", Path("x"), "e"), np.arange(1, 13).reshape(2, 6))
    with pytest.raises(DatasetError, match="must have 5 values per frame; found 6"):
        _column_array(grid, 5, "t", Path("x"), "e")
    fm = map_features(
        {
            "observation.states.tactile_depth": {"dtype": "float32", "shape": [16, 16, 1]},
            "observation.tactile.left": {"dtype": "int16", "shape": [6, 6]},
        }
    )
    assert fm.tactile == {"depth": "observation.states.tactile_depth", "left": "observation.tactile.left"}


def test_train_maps_camera_keys_of_a_foreign_dataset(tmp_path):
    """`deco train --camera-keys` reaches the reader: one camera of the foreign dataset is left out, the other
    becomes the view, so a one-view preset trains on it and the run records the mapping for --resume."""
    root = tmp_path / "foreign"
    write_foreign(root)
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "deco",
        "train",
        "--preset",
        "debug",
        "--data",
        str(root),
        "--out",
        str(out),
        "--steps",
        "1",
        "--set",
        "num_views=1",
        "--set",
        "num_tasks=1",
        "--set",
        "augment=false",
        "--set",
        "num_workers=0",
        "--no-progress",
        "--device",
        "cpu",
        "--camera-keys",
        "observation.images.wrist=left",
        "--tactile-keys",
        "observation.state.tactile_left=left",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    saved = json.loads((out / "config.json").read_text())
    assert saved["camera_keys"] == "observation.images.wrist=left"
    ckpt = json.loads(next((out / "checkpoints").glob("step_*/config.json")).read_text())
    assert ckpt["data"]["cameras"] == ["left"]
