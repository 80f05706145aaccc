"""DECO-50 as released: per-episode .tar.gz archives with six-digit frame ids, ~1280 px JPEGs, data.json
beside data.pkl, read in place by the reader, `deco stats`, `deco convert` and `deco train`."""

from __future__ import annotations

import io
import json
import os
import pickle
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from deco.constants import ACTION, OBS_STATE, TASK_INDEX, tactile_key
from deco.data import DatasetError, open_dataset
from deco.data.archive import ArchiveIndex, cache_dir
from deco.data.synthetic import write_released_deco50

LENGTHS = [3, 4, 2]


@pytest.fixture(autouse=True)
def index_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DECO_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def released(tmp_path):
    root = tmp_path / "DECO-50"
    written = write_released_deco50(root, LENGTHS, tasks=[0, 1, 1])
    return root, written


def _files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


def test_archives_are_read_in_place_with_six_digit_ids(released):
    root, written = released
    before = _files(root)
    assert "task1/data-t1-0/episode_0001.tar.gz" in before
    with tarfile.open(root / "task1/data-t1-0/episode_0001.tar.gz") as tar:
        names = tar.getnames()
    assert "episode_0001/colors/000003_color_1.jpg" in names and "episode_0001/data.json" in names
    src = open_dataset(root)
    assert src.episode_names == [
        "task0/data-t0-0/episode_0000",
        "task1/data-t1-0/episode_0001",
        "task1/data-t1-0/episode_0002",
    ]
    assert src.episode_lengths == LENGTHS and src.episode_tasks == [0, 1, 1]
    assert src.task_names == ["task0/data-t0-0", "task1/data-t1-0"]
    for i, e in enumerate(written):
        a = src.episode_arrays(i)
        np.testing.assert_array_equal(a[OBS_STATE], e["state"])
        np.testing.assert_array_equal(a[ACTION], e["action"])
        np.testing.assert_array_equal(a[tactile_key("right")], e["tactile"]["right"])
        assert a[TASK_INDEX].tolist() == [e["task_index"]] * LENGTHS[i]
    # full-size decode equals PIL's decode of the member; random access in any order
    with tarfile.open(root / "task1/data-t1-0/episode_0001.tar.gz") as tar:
        jpg = tar.extractfile("episode_0001/colors/000002_color_0.jpg").read()
    full = np.asarray(Image.open(io.BytesIO(jpg)).convert("RGB"))
    assert full.shape == (720, 1280, 3)
    for ep, f in [(2, 1), (1, 2), (0, 0), (1, 2)]:
        views = src.read_images(ep, f)
        assert views["left"].shape == (720, 1280, 3)
    np.testing.assert_array_equal(src.read_images(1, 2)["left"], full)
    assert _files(root) == before  # nothing was extracted


def test_reduced_decode_in_draft_mode(released):
    """A fit smaller than the frame decodes the JPEG DCT-scaled (1/8 here, still >= the 64 px target) and
    comes back letterboxed: the same pixels as letterboxing that reduced decode, close to a full one's."""
    from deco.data.transforms import letterbox, resize

    root, _ = released
    src = open_dataset(root)
    small = src.read_images(0, 1, fit=(64, 64))["right"]
    assert small.shape == (64, 64, 3) and small.flags.writeable
    with tarfile.open(root / "task0/data-t0-0/episode_0000.tar.gz") as tar:
        jpg = tar.extractfile("episode_0000/colors/000001_color_1.jpg").read()
    with Image.open(io.BytesIO(jpg)) as im:
        im.draft("RGB", (64, 36))
        reduced = np.asarray(im.convert("RGB"))
    assert reduced.shape == (720 // 8, 1280 // 8, 3)
    np.testing.assert_array_equal(small, letterbox(reduced, (64, 64)))
    full = src.read_images(0, 1)["right"]
    assert np.abs(letterbox(full, (64, 64)).astype(np.float64) - small).mean() < 4
    stretched = src.read_images(0, 1, fit=(48, 40), fit_mode="resize")["right"]
    assert stretched.shape == (48, 40, 3)
    assert np.abs(resize(full, (48, 40)).astype(np.float64) - stretched).mean() < 4
    with pytest.raises(ValueError, match="unknown resize mode"):
        src.read_images(0, 1, fit=(64, 64), fit_mode="crop")


def test_index_is_built_once_and_cached(released, index_cache, monkeypatch):
    root, written = released
    open_dataset(root)
    entries = sorted(p.suffix for p in cache_dir().iterdir())
    assert entries == [".gzidx"] * 3 + [".json"] * 3
    assert cache_dir().parent == index_cache

    def no_rebuild(*args, **kwargs):
        raise AssertionError("the archive was indexed again")

    monkeypatch.setattr(ArchiveIndex, "_build", classmethod(no_rebuild))
    src = open_dataset(root)
    np.testing.assert_array_equal(src.episode_arrays(2)[OBS_STATE], written[2]["state"])
    assert src.read_images(2, 1)["left"].shape == (720, 1280, 3)


def test_uncompressed_tar_and_unpadded_ids(tmp_path):
    root = tmp_path / "ds"
    written = write_released_deco50(root, [3, 12], height=64, width=96, compress=False, id_width=0)
    src = open_dataset(root)
    assert src.episode_lengths == [3, 12]
    np.testing.assert_array_equal(src.episode_arrays(1)[tactile_key("left")], written[1]["tactile"]["left"])
    assert src.read_images(1, 11)["left"].shape == (64, 96, 3)


class _RunsCode:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _rewrite_member(archive: Path, name: str, data: bytes | None) -> None:
    """Replace (or, with None, drop) one member of a .tar.gz."""
    with tarfile.open(archive) as tar:
        members = [(m, tar.extractfile(m).read() if m.isfile() else None) for m in tar.getmembers()]
    with tarfile.open(archive, "w:gz") as tar:
        for m, content in members:
            if m.name == name:
                if data is None:
                    continue
                content, m.size = data, len(data)
            tar.addfile(m, io.BytesIO(content) if content is not None else None)


def test_data_json_is_preferred_over_the_pickle(released, tmp_path):
    root, written = released
    archive = root / "task0/data-t0-0/episode_0000.tar.gz"
    marker = tmp_path / "pwned"
    _rewrite_member(archive, "episode_0000/data.pkl", pickle.dumps({"left_obs": [_RunsCode(marker)]}))
    src = open_dataset(root)  # data.json holds the table: the pickle is never opened
    np.testing.assert_array_equal(src.episode_arrays(0)[OBS_STATE], written[0]["state"])
    assert not marker.exists()
    _rewrite_member(archive, "episode_0000/data.json", json.dumps({"index": [0, 1, 2]}).encode())
    with pytest.raises(DatasetError, match=r"refused to unpickle global (posix|os)\.system") as info:
        open_dataset(root)  # data.json lacks the columns: the (malicious) pickle is tried, and refused
    assert "episode_0000.tar.gz:episode_0000/data.pkl" in str(info.value)
    assert not marker.exists()


def test_bad_archive_members_name_episode_and_frame(released):
    root, _ = released
    archive = root / "task1/data-t1-0/episode_0001.tar.gz"
    _rewrite_member(archive, "episode_0001/colors/000002_color_1.jpg", b"not a jpeg")
    src = open_dataset(root)
    with pytest.raises(DatasetError, match="corrupt image") as info:
        src.read_images(1, 2)
    assert info.value.frame == 2 and info.value.episode == "task1/data-t1-0/episode_0001"
    assert "episode_0001.tar.gz:episode_0001/colors/000002_color_1.jpg" in str(info.value)
    _rewrite_member(archive, "episode_0001/tactiles/000003_left_ee_tactile.npy", None)
    with pytest.raises(DatasetError, match="stream lengths disagree.*000003_left_ee_tactile.npy"):
        open_dataset(root)
    src = open_dataset(root, skip_bad=True)
    assert [s.episode for s in src.skipped] == ["task1/data-t1-0/episode_0001"]
    (root / "task0/data-t0-0/episode_0000.tar.gz").write_bytes(b"\x1f\x8b garbage")
    with pytest.raises(DatasetError, match="cannot read archive"):
        open_dataset(root)


def _deco(*args, env, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "deco", *args], capture_output=True, text=True, env=env, timeout=timeout
    )


def test_stats_convert_and_train_on_a_folder_of_archives(tmp_path, index_cache):
    root = tmp_path / "DECO-50"
    written = write_released_deco50(root, [6, 5, 7, 4], tasks=[0, 1, 0, 1], height=360, width=640)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "DECO_CACHE_DIR": str(index_cache)}
    r = _deco("stats", str(root), "--out", str(tmp_path / "stats.json"), env=env)
    assert r.returncode == 0, r.stderr
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["num_episodes"] == 4 and stats["num_frames"] == 22
    all_state = np.concatenate([e["state"] for e in written]).astype(np.float64)
    np.testing.assert_allclose(stats[OBS_STATE]["mean"], all_state.mean(0), rtol=1e-6, atol=1e-9)

    r = _deco("convert", str(root), str(tmp_path / "lr"), env=env)
    assert r.returncode == 0, r.stderr
    lr = open_dataset(tmp_path / "lr")
    assert lr.episode_lengths == [6, 7, 5, 4]  # sorted by path: task0's episodes 0 and 2, then task1's
    np.testing.assert_array_equal(lr.episode_arrays(1)[ACTION], written[2]["action"])

    run = tmp_path / "run"
    r = _deco(
        "train",
        *("--preset", "debug", "--data", str(root), "--out", str(run), "--steps", "2"),
        *("--set", "augment=false", "--set", "num_workers=0", "--no-progress", "--device", "cpu"),
        env=env,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert (run / "config.json").is_file()
    assert not any(p.name.endswith(".jpg") for p in root.rglob("*"))  # still only archives


def test_dataloader_workers_read_archives_with_their_own_handles(tmp_path):
    import torch

    from deco.data import ChunkDataset

    root = tmp_path / "ds"
    write_released_deco50(root, [3, 4], height=96, width=128)
    ds = ChunkDataset(open_dataset(root), [0, 1], 2, image_size=(32, 32))
    expected = [ds[i] for i in range(len(ds))]
    loader = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)
    got = list(loader)
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        for key in b:
            assert torch.equal(a[key], b[key]), key
