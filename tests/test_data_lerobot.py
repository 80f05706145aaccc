"""LeRobot v3.0 / v2.1 reading (datasets laid out by hand, not by our writer) and our v3.0 writer."""

from __future__ import annotations

import json
from fractions import Fraction

import av
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from deco.constants import ACTION, OBS_STATE, TASK_INDEX, image_key, tactile_key
from deco.data import DatasetError, LeRobotWriter, open_dataset
from deco.data.convert import convert_to_lerobot
from deco.data.lerobot import LeRobotSource
from deco.data.synthetic import synthetic_episode, write_synthetic_deco50

FPS = 10
H, W = 64, 96


def _psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


def _mp4(path, frames, codec):
    """Encode with PyAV directly (LeRobot's default is AV1 through libsvtav1)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as c:
        s = c.add_stream(codec, rate=Fraction(FPS))
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.options = {"crf": "10"} if codec == "libx264" else {"crf": "20", "preset": "8", "g": "2"}
        for i, f in enumerate(frames):
            vf = av.VideoFrame.from_ndarray(f, format="rgb24").reformat(format="yuv420p", threads=1)
            vf.pts = i
            for p in s.encode(vf):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def _episodes(lengths, k=6):
    return [
        synthetic_episode(n, height=H, width=W, seed=10 + i, task_index=i % 2) for i, n in enumerate(lengths)
    ]


def _data_table(eps, first_episode, first_index, k):
    cols = {
        c: []
        for c in (
            "observation.state",
            "action",
            "observation.tactile.left",
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        )
    }
    index = first_index
    for j, e in enumerate(eps):
        n = len(e["state"])
        cols["observation.state"] += e["state"].tolist()
        cols["action"] += e["action"].tolist()
        cols["observation.tactile.left"] += e["tactile"]["left"][:, :k].tolist()
        cols["timestamp"] += (np.arange(n) / FPS).tolist()
        cols["frame_index"] += list(range(n))
        cols["episode_index"] += [first_episode + j] * n
        cols["index"] += list(range(index, index + n))
        cols["task_index"] += [e["task_index"]] * n
        index += n
    # variable-size lists, as HF datasets writes `Sequence` features without a length
    types = {
        "timestamp": pa.float32(),
        "frame_index": pa.int64(),
        "episode_index": pa.int64(),
        "index": pa.int64(),
        "task_index": pa.int64(),
    }
    return pa.table({c: pa.array(v, type=types.get(c, pa.list_(pa.float32()))) for c, v in cols.items()})


def _info(version, k, video_path, data_path):
    feats = {
        "observation.images.left": {
            "dtype": "video",
            "shape": [H, W, 3],
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": [28], "names": None},
        "action": {"dtype": "float32", "shape": [28], "names": None},
        "observation.tactile.left": {"dtype": "float32", "shape": [k], "names": None},
        **{
            c: {"dtype": "int64", "shape": [1], "names": None}
            for c in ("frame_index", "episode_index", "index", "task_index")
        },
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    }
    return {
        "codebase_version": version,
        "fps": FPS,
        "chunks_size": 1000,
        "data_path": data_path,
        "video_path": video_path,
        "features": feats,
    }


def write_v3_by_hand(root, lengths, k=6, codec="libsvtav1"):
    """Five episodes: 0-2 in data file-000 and video file-000, 3-4 in data file-001 and video file-001."""
    eps = _episodes(lengths, k)
    groups = [(0, [0, 1, 2]), (1, [3, 4])]
    rows = []
    index = 0
    for file_index, members in groups:
        table = _data_table([eps[i] for i in members], members[0], index, k)
        path = root / f"data/chunk-000/file-{file_index:03d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)
        frames = np.concatenate([eps[i]["images"]["left"] for i in members])
        _mp4(root / f"videos/observation.images.left/chunk-000/file-{file_index:03d}.mp4", frames, codec)
        t = 0.0
        for i in members:
            n = lengths[i]
            rows.append(
                {
                    "episode_index": i,
                    "tasks": [["wipe", "stack"][eps[i]["task_index"]]],
                    "length": n,
                    "data/chunk_index": 0,
                    "data/file_index": file_index,
                    "dataset_from_index": index,
                    "dataset_to_index": index + n,
                    "videos/observation.images.left/chunk_index": 0,
                    "videos/observation.images.left/file_index": file_index,
                    "videos/observation.images.left/from_timestamp": t,
                    "videos/observation.images.left/to_timestamp": t + n / FPS,
                    "stats/action/mean": [0.0] * 28,
                }
            )
            t += n / FPS
            index += n
    (root / "meta/episodes/chunk-000").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")
    pd.DataFrame({"task_index": [0, 1]}, index=pd.Index(["wipe", "stack"], name="task")).to_parquet(
        root / "meta/tasks.parquet"
    )
    info = _info(
        "v3.0",
        k,
        "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
    )
    (root / "meta/info.json").write_text(json.dumps(info))
    return eps


@pytest.mark.parametrize("codec", ["libsvtav1", "libx264"])
def test_reads_v3_with_several_episodes_per_file(tmp_path, codec):
    lengths = [5, 7, 4, 6, 3]
    eps = write_v3_by_hand(tmp_path, lengths, codec=codec)
    src = open_dataset(tmp_path)
    assert isinstance(src, LeRobotSource)
    assert src.episode_lengths == lengths and src.episode_tasks == [0, 1, 0, 1, 0]
    assert src.task_names == ["wipe", "stack"] and src.cameras == ("left",) and src.taxels == {"left": 6}
    for i, e in enumerate(eps):
        a = src.episode_arrays(i)
        np.testing.assert_array_equal(a[OBS_STATE], e["state"])
        np.testing.assert_array_equal(a[ACTION], e["action"])
        np.testing.assert_array_equal(a[tactile_key("left")], e["tactile"]["left"][:, :6])
        np.testing.assert_array_equal(a[TASK_INDEX], np.full(lengths[i], e["task_index"]))
    # sequential reads, then random order across episodes and files
    order = [(i, f) for i in range(5) for f in range(lengths[i])]
    order += [(4, 2), (0, 0), (3, 5), (1, 6), (1, 0), (2, 3)]
    for i, f in order:
        im = src.read_images(i, f)["left"]
        assert im.shape == (H, W, 3) and im.dtype == np.uint8
        assert _psnr(im, eps[i]["images"]["left"][f]) > 30, (i, f)
    np.testing.assert_array_equal(src.read_tactile(3, 4)["left"], eps[3]["tactile"]["left"][4, :6])


def test_sequential_decoding_does_not_seek(tmp_path):
    write_v3_by_hand(tmp_path, [5, 7, 4, 6, 3], codec="libx264")
    src = open_dataset(tmp_path)
    for i in range(3):  # episodes 0-2 share one mp4
        for f in range(src.episode_lengths[i]):
            src.read_images(i, f)
    decoders = src._proc_cache()["decoders"]._decoders
    assert len(decoders) == 1 and next(iter(decoders.values())).seeks == 1  # the first open only
    src.read_images(0, 1)  # backwards: one seek
    assert next(iter(decoders.values())).seeks == 2


def test_random_access_to_key_frames_decodes_one_frame_each(tmp_path):
    """Timestamps a hair before their frame's (float32, as LeRobot tables hold them) must not seek to the
    key frame before: with every frame a key frame, one random access decodes one frame."""
    from deco.data.video import VideoDecoder, VideoEncoder

    frames = [np.full((H, W, 3), 4 * i, np.uint8) for i in range(40)]
    with VideoEncoder(tmp_path / "v.mp4", fps=30, width=W, height=H, gop=1) as enc:
        for f in frames:
            enc.add(f)
    dec = VideoDecoder(tmp_path / "v.mp4")
    order = np.random.default_rng(0).permutation(40)
    for i in order:
        im = dec.frame_at(float(np.float32(i / 30)))
        assert abs(int(im.mean()) - 4 * int(i)) <= 2, i
    assert dec.seeks == 40 - sum(int(b) == int(a) + 1 for a, b in zip(order, order[1:]))
    assert dec.decoded == 40
    dec.close()
    with VideoEncoder(tmp_path / "g8.mp4", fps=30, width=W, height=H, gop=8) as enc:  # key frames 0, 8, ...
        for f in frames:
            enc.add(f)
    dec = VideoDecoder(tmp_path / "g8.mp4")
    if dec._key_pts is None:
        pytest.skip("this PyAV does not expose the container's index")
    assert len(dec._key_pts) == 5
    dec.frame_at(1 / 30)  # seek to 0, decode 0-1
    dec.frame_at(float(np.float32(6 / 30)))  # no key frame in 2-6: decode forward
    assert (dec.seeks, dec.decoded) == (1, 7)
    dec.frame_at(float(np.float32(19 / 30)))  # key frame 16 ahead: seek to it, decode 16-19
    assert (dec.seeks, dec.decoded) == (2, 11)
    dec.frame_at(float(np.float32(17 / 30)))  # backwards: seek to 16, decode 16-17
    assert (dec.seeks, dec.decoded) == (3, 13)
    dec.close()


@pytest.mark.parametrize("codec", ["libsvtav1", "libx264"])
def test_frames_fit_to_a_smaller_input_are_scaled_while_converted(tmp_path, codec):
    """`fit` scales in FFmpeg's YUV->RGB pass; the sample matches a full decode run through prepare_image
    to within a few grey levels, in both fit modes, and a chunk dataset gets the same tensors either way."""
    from deco.data import ChunkDataset
    from deco.data.transforms import letterbox, prepare_image, resize

    write_v3_by_hand(tmp_path, [5, 7, 4, 6, 3], codec=codec)
    src = open_dataset(tmp_path)
    for (i, f), size in [((0, 0), (32, 32)), ((3, 5), (24, 40)), ((1, 6), (48, 48))]:
        full = src.read_images(i, f)["left"]
        for mode, reference in (("letterbox", letterbox), ("resize", resize)):
            fitted = src.read_images(i, f, fit=size, fit_mode=mode)["left"]
            assert fitted.shape == (*size, 3) and fitted.dtype == np.uint8
            assert prepare_image(fitted, size, mode) is fitted  # nothing left for prepare_image to do
            diff = np.abs(fitted.astype(np.int16) - reference(full, size).astype(np.int16))
            assert diff.mean() < 4 and _psnr(fitted, reference(full, size)) > 34, (
                i,
                f,
                size,
                mode,
            )  # seen: 1.2-2.8, 37-43 dB
    letterboxed = src.read_images(0, 0, fit=(32, 32))["left"]  # 64x96 -> 21x32, centred, grey above/below
    assert (
        (letterboxed[:5] == 128).all()
        and (letterboxed[-6:] == 128).all()
        and (letterboxed[6:26] != 128).any()
    )
    assert src.read_images(0, 0, fit=(128, 128))["left"].shape == (H, W, 3)  # larger than the frame: as is
    with pytest.raises(ValueError, match="unknown resize mode"):
        src.read_images(0, 0, fit=(32, 32), fit_mode="crop")
    ds = ChunkDataset(src, list(range(5)), 4, image_size=(32, 32))
    view = ds[3][image_key("left")]
    assert view.shape == (3, 32, 32)
    np.testing.assert_array_equal(view.permute(1, 2, 0).numpy(), src.read_images(0, 3, fit=(32, 32))["left"])


def test_reads_v21(tmp_path):
    lengths = [4, 6]
    eps = _episodes(lengths)
    for i, e in enumerate(eps):
        path = tmp_path / f"data/chunk-000/episode_{i:06d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(_data_table([e], i, sum(lengths[:i]), 6), path)
        _mp4(
            tmp_path / f"videos/chunk-000/observation.images.left/episode_{i:06d}.mp4",
            e["images"]["left"],
            "libx264",
        )
    meta = tmp_path / "meta"
    meta.mkdir()
    (meta / "episodes.jsonl").write_text(
        "".join(
            json.dumps({"episode_index": i, "tasks": ["t"], "length": n}) + "\n"
            for i, n in enumerate(lengths)
        )
    )
    (meta / "tasks.jsonl").write_text(
        json.dumps({"task_index": 0, "task": "wipe"})
        + "\n"
        + json.dumps({"task_index": 1, "task": "stack"})
        + "\n"
    )
    info = _info(
        "v2.1",
        6,
        "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
    )
    (meta / "info.json").write_text(json.dumps(info))
    src = open_dataset(tmp_path)
    assert (
        src.episode_lengths == lengths and src.task_names == ["wipe", "stack"] and src.episode_tasks == [0, 1]
    )
    np.testing.assert_array_equal(src.episode_arrays(1)[OBS_STATE], eps[1]["state"])
    assert _psnr(src.read_images(1, 5)["left"], eps[1]["images"]["left"][5]) > 30


def test_bad_lerobot_input(tmp_path):
    write_v3_by_hand(tmp_path, [5, 7, 4, 6, 3], codec="libx264")
    meta_path = tmp_path / "meta/episodes/chunk-000/file-000.parquet"
    rows = pq.read_table(meta_path).to_pylist()
    rows[1]["length"] = 8  # metadata and data disagree
    pq.write_table(pa.Table.from_pylist(rows), meta_path)
    with pytest.raises(DatasetError, match="stream lengths disagree.*8 frames.*has 7") as info:
        open_dataset(tmp_path)
    assert "episode_000001" in str(info.value)
    src = open_dataset(tmp_path, skip_bad=True)
    assert src.num_episodes == 4 and [s.episode for s in src.skipped] == ["episode_000001"]

    rows[1]["length"] = 7
    pq.write_table(pa.Table.from_pylist(rows), meta_path)
    data_path = tmp_path / "data/chunk-000/file-001.parquet"
    table = pq.read_table(data_path).to_pydict()
    table["observation.state"][8][3] = float("nan")  # episode 4 (3 frames after episode 3's 6): frame 2
    table["observation.tactile.left"][1] = [1.0] * 5  # episode 3, frame 1: 5 taxels instead of 6
    pq.write_table(pa.table(table, schema=pq.read_schema(data_path)), data_path)
    src = open_dataset(tmp_path)
    with pytest.raises(
        DatasetError, match="observation.state has a non-finite value nan.*episode_000004, frame 2"
    ):
        src.episode_arrays(4)
    with pytest.raises(DatasetError, match="must have 6 values per frame; found 5.*episode_000003, frame 1"):
        src.episode_arrays(3)

    (tmp_path / "videos/observation.images.left/chunk-000/file-001.mp4").unlink()
    with pytest.raises(DatasetError, match="missing video file"):
        open_dataset(tmp_path)


def test_writer_round_trip_and_layout(tmp_path):
    eps = [synthetic_episode(n, height=H, width=W, seed=i, task_index=i % 2) for i, n in enumerate([6, 9, 5])]
    root = tmp_path / "lr"
    with LeRobotWriter(root, fps=FPS, tasks=["wipe", "stack"]) as w:
        for e in eps:
            w.add_episode(**e, task=e["task_index"])
    files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    assert files == [
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "videos/observation.images.left/chunk-000/file-000.mp4",
        "videos/observation.images.right/chunk-000/file-000.mp4",
    ]
    assert not list(tmp_path.glob(".*"))  # the temporary folder was renamed away
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 3 and info["total_frames"] == 20
    assert info["features"]["observation.tactile.left"] == {
        "dtype": "float32",
        "shape": [1062],
        "names": None,
        "fps": FPS,
    }
    assert info["features"]["observation.images.left"]["shape"] == [H, W, 3]
    assert info["features"]["observation.images.left"]["info"]["video.codec"] == "h264"
    meta = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert meta["dataset_from_index"] == [0, 6, 15] and meta["dataset_to_index"] == [6, 15, 20]
    assert meta["videos/observation.images.left/from_timestamp"] == [0.0, 0.6, 1.5]
    assert meta["tasks"] == [["wipe"], ["stack"], ["wipe"]]
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    assert data.schema.field("observation.tactile.right").type == pa.list_(pa.float32(), 1062)
    assert data["index"].to_pylist() == list(range(20))
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert list(tasks.index) == ["wipe", "stack"] and tasks["task_index"].tolist() == [0, 1]
    stats = json.loads((root / "meta/stats.json").read_text())
    all_state = np.concatenate([e["state"] for e in eps]).astype(np.float64)
    np.testing.assert_allclose(stats["observation.state"]["mean"], all_state.mean(0), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(stats["observation.state"]["std"], all_state.std(0), rtol=1e-5, atol=1e-7)
    assert stats["observation.state"]["count"] == [20]
    assert np.asarray(stats["observation.images.left"]["mean"]).shape == (3, 1, 1)

    src = open_dataset(root)
    for i, e in enumerate(eps):
        a = src.episode_arrays(i)
        np.testing.assert_array_equal(a[OBS_STATE], e["state"])
        np.testing.assert_array_equal(a[tactile_key("right")], e["tactile"]["right"])
        for f in range(len(e["state"])):
            for cam in ("left", "right"):
                assert _psnr(src.read_images(i, f)[cam], e["images"][cam][f]) > 35


def test_writer_rotates_files(tmp_path):
    eps = [synthetic_episode(n, height=H, width=W, seed=i) for i, n in enumerate([4, 5, 6])]
    root = tmp_path / "lr"
    with LeRobotWriter(
        root, fps=FPS, data_files_size_in_mb=1e-6, video_files_size_in_mb=1e-6, chunks_size=2
    ) as w:
        for e in eps:
            w.add_episode(**e)
    assert sorted(p.relative_to(root).as_posix() for p in (root / "data").rglob("*.parquet")) == [
        "data/chunk-000/file-000.parquet",
        "data/chunk-000/file-001.parquet",
        "data/chunk-001/file-000.parquet",
    ]
    src = open_dataset(root)
    np.testing.assert_array_equal(src.episode_arrays(2)[ACTION], eps[2]["action"])
    assert _psnr(src.read_images(2, 5)["left"], eps[2]["images"]["left"][5]) > 35


def test_writer_png_and_aborts_on_error(tmp_path):
    e = synthetic_episode(4, height=H, width=W)
    with LeRobotWriter(tmp_path / "png", fps=FPS, video=False) as w:
        w.add_episode(**e)
    src = open_dataset(tmp_path / "png")
    np.testing.assert_array_equal(src.read_images(0, 3)["right"], e["images"]["right"][3])  # PNG is lossless
    with pytest.raises(ValueError, match="state/action"), LeRobotWriter(tmp_path / "bad", fps=FPS) as w:
        w.add_episode(**dict(e, state=e["state"][:3]))
    assert not (tmp_path / "bad").exists() and not list(tmp_path.glob(".bad*"))


def test_convert_deco50_round_trip(tmp_path):
    written = write_synthetic_deco50(
        tmp_path / "d50", [5, 8, 3], tasks=[0, 1, 1], subtask_folders=True, height=H, width=W
    )
    d50 = open_dataset(tmp_path / "d50")
    dst, skipped = convert_to_lerobot(d50, tmp_path / "lr")
    assert skipped == []
    lr = open_dataset(dst)
    assert lr.episode_lengths == d50.episode_lengths and lr.task_names == d50.task_names
    assert lr.episode_tasks == d50.episode_tasks
    for i in range(d50.num_episodes):
        a, b = d50.episode_arrays(i), lr.episode_arrays(i)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
        for f in range(d50.episode_lengths[i]):
            ja, vb = d50.read_images(i, f), lr.read_images(i, f)
            for cam in ("left", "right"):
                assert _psnr(vb[cam], ja[cam]) > 35
    assert len(written) == 3


def test_convert_skip_bad(tmp_path):
    write_synthetic_deco50(tmp_path / "d50", [3, 4], height=H, width=W)
    jpg = tmp_path / "d50/episode_000000/colors/001_color_0.jpg"
    jpg.write_bytes(b"not a jpeg")
    with pytest.raises(DatasetError, match="corrupt image"):
        convert_to_lerobot(tmp_path / "d50", tmp_path / "lr")
    assert not (tmp_path / "lr").exists()
    dst, skipped = convert_to_lerobot(tmp_path / "d50", tmp_path / "lr", skip_bad=True)
    assert [s.episode for s in skipped] == ["episode_000000"]
    assert open_dataset(dst).episode_lengths == [4]


@pytest.mark.parametrize("codec,lengths", [("h264", [1, 2, 3, 6]), ("av1", [3, 30])])
def test_writer_short_first_episodes(tmp_path, codec, lengths):
    # The encoders buffer their first frames: the video file may not exist yet after a short episode.
    eps = [synthetic_episode(n, height=H, width=W, seed=i) for i, n in enumerate(lengths)]
    with LeRobotWriter(tmp_path / "lr", fps=FPS, codec=codec) as w:
        for e in eps:
            w.add_episode(**e)
    src = open_dataset(tmp_path / "lr")
    assert src.episode_lengths == lengths
    for i, e in enumerate(eps):
        for f in range(lengths[i]):
            assert _psnr(src.read_images(i, f)["right"], e["images"]["right"][f]) > 30, (i, f)


def test_writer_image_stats_weight_episodes_by_frames(tmp_path):
    def solid(n, value):
        e = synthetic_episode(n, height=16, width=16)
        e["images"] = {c: np.full((n, 16, 16, 3), value, dtype=np.uint8) for c in ("left", "right")}
        return e

    with LeRobotWriter(tmp_path / "lr", fps=FPS, video=False) as w:
        w.add_episode(**solid(2, 0))
        w.add_episode(**solid(64, 255))
    stats = json.loads((tmp_path / "lr/meta/stats.json").read_text())
    mean = np.asarray(stats["observation.images.left"]["mean"]).reshape(3)
    np.testing.assert_allclose(mean, 64 / 66, rtol=1e-9)  # the frame-weighted mean of 0 and 1
    assert stats["observation.images.left"]["count"] == [66]
    meta = pq.read_table(tmp_path / "lr/meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert meta["stats/observation.images.left/count"] == [[2], [64]]


def test_writer_parquet_carries_huggingface_features(tmp_path):
    e = synthetic_episode(3, height=16, width=16)
    with LeRobotWriter(tmp_path / "png", fps=FPS, video=False) as w:
        w.add_episode(**e)
    schema = pq.read_schema(tmp_path / "png/data/chunk-000/file-000.parquet")
    hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["observation.images.left"] == {"_type": "Image"}
    assert hf["observation.state"] == {
        "feature": {"dtype": "float32", "_type": "Value"},
        "length": 28,
        "_type": "List",
    }
    assert hf["observation.tactile.right"]["length"] == 1062
    assert hf["timestamp"] == {"dtype": "float32", "_type": "Value"}
    assert hf["task_index"] == {"dtype": "int64", "_type": "Value"}
    assert set(hf) == set(schema.names)
