"""DECO-50 layout: write/read round trip, task assignment, the restricted unpickler, bad input."""

from __future__ import annotations

import json
import os
import pickle

import numpy as np
import pandas as pd
import pytest

from deco.constants import ACTION, OBS_STATE, TASK_INDEX, tactile_key
from deco.data import DatasetError, open_dataset
from deco.data.deco50 import Deco50Source, color_path, tactile_path, write_episode
from deco.data.safe_pickle import safe_load_pickle
from deco.data.synthetic import synthetic_episode, write_synthetic_deco50


def test_write_episode_round_trip(tmp_path):
    ep = synthetic_episode(6, height=40, width=56, seed=3, task_index=2)
    ep_dir = write_episode(tmp_path / "ds" / "episode_000000", **ep)
    assert sorted(os.listdir(ep_dir)) == ["colors", "data.pkl", "tactiles"]
    assert (ep_dir / "colors" / "005_color_1.jpg").is_file()
    assert (ep_dir / "tactiles" / "005_right_ee_tactile.npy").is_file()
    table = pd.read_pickle(ep_dir / "data.pkl")
    assert list(table.columns) == [
        "index",
        "left_action",
        "right_action",
        "head_action",
        "left_obs",
        "right_obs",
        "head_obs",
        "condition_indx",
    ]
    assert [len(table[c][0]) for c in ("left_obs", "right_obs", "head_obs")] == [13, 13, 2]

    src = open_dataset(tmp_path / "ds")
    assert isinstance(src, Deco50Source)
    assert src.num_episodes == 1 and src.episode_lengths == [6] and src.episode_tasks == [2]
    assert src.cameras == ("left", "right") and src.taxels == {"left": 1062, "right": 1062}
    arrays = src.episode_arrays(0)
    np.testing.assert_array_equal(arrays[OBS_STATE], ep["state"])
    np.testing.assert_array_equal(arrays[ACTION], ep["action"])
    for s in ("left", "right"):
        np.testing.assert_array_equal(arrays[tactile_key(s)], ep["tactile"][s])
        np.testing.assert_array_equal(src.read_tactile(0, 4)[s], ep["tactile"][s][4])
    np.testing.assert_array_equal(arrays[TASK_INDEX], np.full(6, 2))
    images = src.read_images(0, 5)
    for cam in ("left", "right"):
        assert images[cam].dtype == np.uint8 and images[cam].shape == (40, 56, 3)
        err = np.abs(images[cam].astype(int) - ep["images"][cam][5].astype(int)).mean()
        assert err < 3.0  # JPEG quality 90 on a smooth pattern


def test_write_episode_refuses_overwrite_and_bad_shapes(tmp_path):
    ep = synthetic_episode(2, height=16, width=16)
    write_episode(tmp_path / "e", **ep)
    with pytest.raises(FileExistsError):
        write_episode(tmp_path / "e", **ep)
    write_episode(tmp_path / "e", **ep, overwrite=True)
    bad = dict(ep, state=ep["state"][:, :27])
    with pytest.raises(ValueError, match="28"):
        write_episode(tmp_path / "f", **bad)
    assert not (tmp_path / "f").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["e"]  # no temporary folders left behind


def test_tasks_from_subtask_folders_and_condition_indx(tmp_path):
    written = write_synthetic_deco50(
        tmp_path, [3, 4, 5], tasks=[1, 0, 1], subtask_folders=True, height=16, width=16
    )
    src = open_dataset(tmp_path)
    # condition_indx present in every episode: it defines the task; names come from the folders
    assert src.episode_tasks == [0, 1, 1]  # sorted walk: task_0/episode_000001 first
    assert src.task_names == ["task_0", "task_1"]
    np.testing.assert_array_equal(src.episode_arrays(0)[OBS_STATE], written[1]["state"])

    # without condition_indx the sub-task folders (sorted) define the tasks
    for d in sorted(tmp_path.glob("*/episode_*")):
        table = pd.read_pickle(d / "data.pkl").drop(columns=["condition_indx"])
        table.to_pickle(d / "data.pkl")
    src = open_dataset(tmp_path)
    assert src.episode_tasks == [0, 1, 1] and src.task_names == ["task_0", "task_1"]
    np.testing.assert_array_equal(src.episode_arrays(2)[TASK_INDEX], np.ones(5))


def test_dict_of_lists_table_and_numpy_cells(tmp_path):
    ep = synthetic_episode(3, height=16, width=16)
    d = write_episode(tmp_path / "ep", **ep)
    s, a = ep["state"].astype(np.float64), ep["action"].astype(np.float64)
    table = {
        "index": list(range(3)),
        "left_obs": [np.asarray(r) for r in s[:, :13]],
        "right_obs": [np.asarray(r) for r in s[:, 13:26]],
        "head_obs": [np.asarray(r) for r in s[:, 26:]],
        "left_action": a[:, :13].tolist(),
        "right_action": a[:, 13:26].tolist(),
        "head_action": a[:, 26:].tolist(),
    }
    for protocol in (2, 5):
        with open(d / "data.pkl", "wb") as f:
            pickle.dump(table, f, protocol=protocol)
        src = open_dataset(d)  # an episode folder is itself a one-episode dataset
        np.testing.assert_array_equal(src.episode_arrays(0)[OBS_STATE], ep["state"])
        assert src.episode_tasks == [0]


class _RunsCode:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_pickle_that_runs_code_is_refused(tmp_path):
    ep = synthetic_episode(2, height=16, width=16)
    d = write_episode(tmp_path / "ds" / "episode_000000", **ep)
    marker = tmp_path / "pwned"
    with open(d / "data.pkl", "wb") as f:
        pickle.dump({"left_obs": [_RunsCode(marker)]}, f)
    with pytest.raises(DatasetError, match=r"refused to unpickle global (posix|os)\.system") as info:
        open_dataset(tmp_path / "ds")
    assert "data.pkl" in str(info.value) and "episode_000000" in str(info.value)
    assert not marker.exists()
    with pytest.raises(DatasetError, match="refused"):
        with open(d / "data.pkl", "wb") as f:
            pickle.dump(_RunsCode(marker), f)
        safe_load_pickle(d / "data.pkl")
    assert not marker.exists()
    with pytest.raises(DatasetError, match="every episode is bad"):
        open_dataset(tmp_path / "ds", skip_bad=True)


def test_pandas_dataframe_pickles_load(tmp_path):
    df = pd.DataFrame({"index": np.arange(3), "x": [[1.0, 2.0]] * 3, "y": [np.float32(1)] * 3})
    for protocol in (2, 4, 5):
        path = tmp_path / f"t{protocol}.pkl"
        with open(path, "wb") as f:
            pickle.dump(df, f, protocol=protocol)
        out = safe_load_pickle(path)
        pd.testing.assert_frame_equal(out, df)


@pytest.fixture
def two_episodes(tmp_path):
    root = tmp_path / "ds"
    write_synthetic_deco50(root, [4, 5], height=16, width=16)
    return root


def _bad(root, match, frame=None):
    with pytest.raises(DatasetError, match=match) as info:
        src = open_dataset(root)
        for ep in range(src.num_episodes):
            src.episode_arrays(ep)
            for f in range(src.episode_lengths[ep]):
                src.read_images(ep, f)
    msg = str(info.value)
    assert "episode_000001" in msg
    if frame is not None:
        assert f"frame {frame}" in msg and info.value.frame == frame
    return info.value


def test_corrupt_jpeg(two_episodes):
    path = color_path(two_episodes / "episode_000001", 2, 1)
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 3])
    err = _bad(two_episodes, "corrupt image", frame=2)
    assert err.path.endswith("002_color_1.jpg")


def test_missing_tactile_file(two_episodes):
    tactile_path(two_episodes / "episode_000001", 3, "left").unlink()
    err = _bad(two_episodes, "stream lengths disagree.*first missing frame 3", frame=3)
    assert err.path.endswith("003_left_ee_tactile.npy")


def test_wrong_taxel_count(two_episodes):
    np.save(tactile_path(two_episodes / "episode_000001", 1, "right"), np.zeros(1061, np.float32))
    _bad(two_episodes, "expected 1062 taxels, found 1061", frame=1)


def test_nan_in_tactile_and_state(two_episodes):
    t = np.zeros(1062, np.float32)
    t[7] = np.nan
    np.save(tactile_path(two_episodes / "episode_000001", 2, "left"), t)
    _bad(two_episodes, "NaN", frame=2)

    table = pd.read_pickle(two_episodes / "episode_000001" / "data.pkl")
    row = list(table.at[3, "right_obs"])
    row[4] = float("inf")
    table.at[3, "right_obs"] = row
    table.to_pickle(two_episodes / "episode_000001" / "data.pkl")
    _bad(two_episodes, "non-finite value inf", frame=3)


def test_stream_length_mismatch(two_episodes):
    ep_dir = two_episodes / "episode_000001"
    color_path(ep_dir, 4, 0).unlink()
    color_path(ep_dir, 4, 1).unlink()  # images stop one frame early
    _bad(two_episodes, "data.pkl has 5 rows but colors/\\*_color_0.jpg has 4 files", frame=4)


def test_skip_bad_skips_and_reports(two_episodes):
    np.save(tactile_path(two_episodes / "episode_000001", 0, "right"), np.zeros(5, np.float32))
    with pytest.raises(DatasetError, match="expected 1062 taxels"):
        open_dataset(two_episodes).episode_arrays(1)
    src = open_dataset(two_episodes, skip_bad=True)
    # with skip_bad every episode's arrays are read when the dataset opens: the bad taxel count leaves
    # the episode out before anything splits the dataset
    assert src.episode_names == ["episode_000000"] and src.episode_lengths == [4]
    assert len(src.skipped) == 1 and src.skipped[0].episode == "episode_000001"
    assert "expected 1062 taxels" in src.skipped[0].reason
    (two_episodes / "episode_000000" / "colors" / "001_color_0.jpg").unlink()  # a structural problem
    with pytest.raises(DatasetError, match="every episode is bad"):
        open_dataset(two_episodes, skip_bad=True)


def test_source_pickles(two_episodes):
    src = open_dataset(two_episodes)
    src.read_images(0, 0)
    clone = pickle.loads(pickle.dumps(src))
    np.testing.assert_array_equal(clone.episode_arrays(1)[ACTION], src.episode_arrays(1)[ACTION])


@pytest.mark.parametrize("orient", ["list", "columns", "index", "records", "split"])
def test_data_json_in_every_pandas_orient_is_read_without_the_pickle(tmp_path, orient):
    from deco.data.deco50_table import make_table

    ep = synthetic_episode(4, height=16, width=16, task_index=1)
    d = write_episode(tmp_path / "ds" / "episode_000000", **ep)
    table = make_table(ep["state"].astype(np.float64), ep["action"].astype(np.float64), 1)
    if orient == "list":
        text = json.dumps(table.to_dict("list"), default=int)
    else:
        text = table.to_json(orient=orient, double_precision=15)
    (d / "data.json").write_text(text)
    (d / "data.pkl").write_bytes(b"not a pickle")  # never opened while data.json holds the table
    src = open_dataset(tmp_path / "ds")
    np.testing.assert_array_equal(src.episode_arrays(0)[OBS_STATE], ep["state"])
    assert src.episode_tasks == [1]
    bad = {**table.to_dict("list"), "left_obs": [[0.0] * 12] * 4}  # holds the table, but wrongly
    (d / "data.json").write_text(json.dumps(bad, default=int))
    with pytest.raises(DatasetError, match="must hold 13 values per row; found 12"):
        open_dataset(tmp_path / "ds")  # an error of data.json, not a silent fall-back to the pickle
