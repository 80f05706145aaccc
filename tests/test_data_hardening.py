"""Datasets under hostile or broken input (issue #12, datasets): a crafted data.pkl must not crash the
process, legitimate pandas tables must load, and --skip-bad covers images, the validation split and
malformed cells with errors that name file, episode and frame."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from deco.constants import OBS_STATE, tactile_key
from deco.data import ChunkDataset, DatasetError, open_dataset
from deco.data.deco50 import color_path, tactile_path, write_episode
from deco.data.deco50_table import make_table
from deco.data.safe_pickle import safe_load_pickle
from deco.data.synthetic import synthetic_episode, write_synthetic_deco50

ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _deco(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "deco", *args], capture_output=True, text=True, env=ENV, timeout=timeout
    )


def _episode(tmp_path, n=3):
    ep = synthetic_episode(n, height=16, width=16)
    return ep, write_episode(tmp_path / "ds" / "episode_000000", **ep)


# ---- 12: admitted globals cannot build an array that crashes the reader ------------------------------


def test_pyarrow_array_with_offsets_past_its_buffer_is_refused_not_a_crash(tmp_path):
    _, d = _episode(tmp_path)
    good = np.array([0, 8, 16, 24, 32], dtype=np.int32).tobytes()
    data = pickle.dumps({"left_obs": pa.array(["abcdefgh"] * 4)}, protocol=4)
    assert data.count(good) == 1
    bad = np.array([0, 8, 16, 24, 1 << 30], dtype=np.int32).tobytes()  # the last string ends 1 GiB away
    (d / "data.pkl").write_bytes(data.replace(good, bad))
    # in a subprocess: on the unfixed reader this segfaults (return code -11)
    r = _deco("stats", str(tmp_path / "ds"), "--out", str(tmp_path / "s.json"))
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Offset invariant failure" in r.stderr and "episode_000000/data.pkl" in r.stderr
    r = _deco("stats", str(tmp_path / "ds"), "--out", str(tmp_path / "s.json"), "--skip-bad")
    assert r.returncode == 2 and "every episode is bad" in r.stderr


# ---- 13: tables that pandas itself reads -------------------------------------------------------------

_KINDS = """
import sys, pickle
if sys.argv[2] == "noarrow":
    sys.modules["pyarrow"] = None  # pandas 3 without pyarrow: string columns become NDArrayBacked
import numpy as np, pandas as pd
from deco.data.deco50_table import make_table
from deco.data.synthetic import synthetic_episode
ep = synthetic_episode(3, height=16, width=16)
base = make_table(ep["state"].astype(np.float64), ep["action"].astype(np.float64), 1)
extra = {
    "categorical": pd.Categorical(["a", "b", "a"]),
    "datetime": pd.date_range("2024-01-01", periods=3),
    "datetime_tz": pd.date_range("2024-01-01", periods=3, tz="UTC"),
    "timedelta": pd.to_timedelta([1, 2, 3], unit="s"),
    "Int64": pd.array([1, None, 3], dtype="Int64"),
    "Float64": pd.array([1.0, None, 3.0], dtype="Float64"),
    "boolean": pd.array([True, None, False], dtype="boolean"),
    "string_python": pd.array(["a", None, "c"], dtype="string[python]"),
    "object_str": ["x", "y", "z"],
}
if sys.argv[2] == "arrow":
    extra["string_pyarrow_na"] = pd.array(["a", pd.NA, "c"], dtype="string[pyarrow]")
for name, col in extra.items():
    for protocol in (2, 4, 5):
        df = base.assign(**{name: col})
        with open(f"{sys.argv[1]}/{sys.argv[2]}-{name}-{protocol}.pkl", "wb") as f:
            pickle.dump(df, f, protocol=protocol)
df = base.set_index(pd.date_range("2024-01-01", periods=3, name="time"))
with open(f"{sys.argv[1]}/{sys.argv[2]}-datetime_index-5.pkl", "wb") as f:
    pickle.dump(df, f, protocol=5)
"""


@pytest.fixture(scope="module")
def pandas_tables(tmp_path_factory):
    out = tmp_path_factory.mktemp("tables")
    for arrow in ("arrow", "noarrow"):
        r = subprocess.run(
            [sys.executable, "-c", _KINDS, str(out), arrow], capture_output=True, text=True, env=ENV
        )
        assert r.returncode == 0, r.stderr
    return sorted(out.glob("*.pkl"))


def test_legitimate_pandas_tables_load(pandas_tables, tmp_path):
    assert len(pandas_tables) == 3 * 10 + 3 * 9 + 2
    ep, d = _episode(tmp_path)
    for path in pandas_tables:
        obj = safe_load_pickle(path)
        pd.testing.assert_frame_equal(obj, pd.read_pickle(path))
        (d / "data.pkl").write_bytes(path.read_bytes())
        src = open_dataset(tmp_path / "ds")
        np.testing.assert_array_equal(src.episode_arrays(0)[OBS_STATE], ep["state"], err_msg=path.name)
        assert src.episode_tasks == [1], path.name


def test_our_own_writer_without_pyarrow_reads_back(tmp_path):
    script = (
        "import sys; sys.modules['pyarrow'] = None\n"
        "from deco.data.synthetic import write_synthetic_deco50\n"
        f"write_synthetic_deco50({str(tmp_path / 'ds')!r}, [3], height=16, width=16)\n"
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stderr
    assert open_dataset(tmp_path / "ds").episode_lengths == [3]


# ---- 14: --skip-bad covers images and the validation split; malformed cells name their frame --------


def test_skip_bad_covers_images_decoded_per_sample(tmp_path, capsys):
    root = tmp_path / "ds"
    write_synthetic_deco50(root, [3, 4, 2], height=16, width=16)
    color_path(root / "episode_000001", 2, 1).write_bytes(b"not a jpeg")
    strict = ChunkDataset(open_dataset(root), [0, 1, 2], 2, image_size=(16, 16))
    with pytest.raises(DatasetError, match="corrupt image") as info:
        strict[5]
    assert info.value.episode == "episode_000001" and info.value.frame == 2
    ds = ChunkDataset(open_dataset(root, skip_bad=True), [0, 1, 2], 2, image_size=(16, 16))
    sample = ds[5]  # episode 1, frame 2: replaced by the first frame of the next good episode
    assert int(sample["episode_index"]) == 2 and int(sample["frame_index"]) == 0
    assert [s.episode for s in ds.skipped] == ["episode_000001"] and "corrupt image" in ds.skipped[0].reason
    assert "skipping episode episode_000001" in capsys.readouterr().err
    assert int(ds[3]["episode_index"]) == 2  # the episode is not sampled again in this process
    assert int(ds[0]["episode_index"]) == 0


def test_a_bad_sole_validation_episode_does_not_stop_training(tmp_path):
    root = tmp_path / "ds"
    write_synthetic_deco50(root, [10, 12, 9], height=48, width=64)
    # split_episodes(3, 0.1, seed=42) holds out episode 2: give it a bad tactile file
    np.save(tactile_path(root / "episode_000002", 4, "left"), np.array(["a"] * 1062))
    common = ["--preset", "debug", "--data", str(root), "--steps", "2", "--no-progress", "--device", "cpu"]
    common += ["--set", "augment=false", "--set", "num_workers=0", "--set", "val_every=1"]
    with pytest.raises(DatasetError, match="tactile values must be numbers") as info:
        open_dataset(root).episode_arrays(2)
    assert info.value.episode == "episode_000002" and info.value.frame == 4
    r = _deco("train", *common, "--out", str(tmp_path / "run"), "--skip-bad")
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "run" / "config.json").is_file()


def test_string_tactile_file_names_file_episode_and_frame(tmp_path):
    root = tmp_path / "ds"
    write_synthetic_deco50(root, [3], height=16, width=16)
    path = tactile_path(root / "episode_000000", 1, "right")
    np.save(path, np.array(["x"] * 1062))
    src = open_dataset(root)
    with pytest.raises(DatasetError, match="tactile values must be numbers; found dtype <U1") as info:
        src.episode_arrays(0)
    assert info.value.frame == 1 and info.value.episode == "episode_000000" and str(path) in str(info.value)


@pytest.mark.parametrize(
    "cell,what",
    [
        ({"a": 1.0}, "a dict"),
        ("1.0 2.0", "a str"),
        (3.5, "13 values per row; found 1"),
        (None, "13 values per row; found 1"),
    ],
)
def test_malformed_cells_name_their_frame(tmp_path, cell, what):
    ep, d = _episode(tmp_path)
    table = make_table(ep["state"].astype(np.float64), ep["action"].astype(np.float64), 0)
    table.at[2, "left_obs"] = cell
    table.to_pickle(d / "data.pkl")
    with pytest.raises(DatasetError, match=what) as info:
        open_dataset(tmp_path / "ds")
    assert info.value.frame == 2 and info.value.episode == "episode_000000"
    assert str(d / "data.pkl") in str(info.value)


def test_non_iterable_column_is_an_error_not_a_traceback(tmp_path):
    _, d = _episode(tmp_path)
    table = {
        k: 7 if k == "left_obs" else v for k, v in pd.read_pickle(d / "data.pkl").to_dict("list").items()
    }
    with open(d / "data.pkl", "wb") as f:
        pickle.dump(table, f)
    with pytest.raises(DatasetError, match="column 'left_obs' must be a sequence of rows; found int"):
        open_dataset(tmp_path / "ds")


def test_tactile_of_every_kind_reads_as_numbers(tmp_path):
    ep, d = _episode(tmp_path)
    np.save(tactile_path(d, 0, "left"), ep["tactile"]["left"][0].astype(np.uint16))
    np.save(tactile_path(d, 1, "left"), ep["tactile"]["left"][1] > 0)
    src = open_dataset(tmp_path / "ds")
    t = src.episode_arrays(0)[tactile_key("left")]
    np.testing.assert_array_equal(t[0], ep["tactile"]["left"][0])
    np.testing.assert_array_equal(t[1], (ep["tactile"]["left"][1] > 0).astype(np.float32))
    assert Path(d).is_dir()
