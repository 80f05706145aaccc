"""Demonstrations: recorded by the experts, read back by the dataset readers with the expected shapes."""

from __future__ import annotations

import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.cli import main
from deco.constants import ACTION, OBS_STATE, TASK_INDEX, tactile_key
from deco.data import open_dataset
from deco.data.viz import task_label
from deco.sim.record import record_demos

SIZE = (48, 64)


def _check_source(src, episodes: int, task_index: int) -> np.ndarray:
    """Shapes and content of what a reader returns for recorded demos; returns episode 0's tactile."""
    assert src.num_episodes == episodes
    assert src.cameras == ("left", "right") and src.tactile_sensors == ("left", "right")
    arrays = src.episode_arrays(0)
    n = src.episode_lengths[0]
    assert 60 < n <= 200
    assert arrays[OBS_STATE].shape == (n, 28) and arrays[ACTION].shape == (n, 28)
    assert np.all(arrays[TASK_INDEX] == task_index) and src.episode_tasks == [task_index] * episodes
    for im in src.read_images(0, n // 2).values():
        assert im.shape == (*SIZE, 3) and im.dtype == np.uint8
    tac = arrays[tactile_key("right")]
    assert tac.shape == (n, 1062) and np.all(tac == np.round(tac)) and tac.max() <= 4095
    assert tac.sum(axis=1).max() > 0  # the press was felt
    return tac


def test_record_deco50_round_trip(tmp_path):
    out = tmp_path / "demos"
    summary = record_demos("lid_press", 2, out, fmt="deco50", seed=0, image_size=SIZE)
    assert summary["episodes"] == 2 and summary["failed_seeds"] == []
    assert sorted(p.name for p in out.iterdir()) == ["episode_000000", "episode_000001", "tasks.json"]
    src = open_dataset(out)
    _check_source(src, 2, task_index=1)
    # The task is named, not numbered, where `deco viz` and `deco eval` show it.
    assert src.task_names == ["pick_place", "lid_press"]  # up to the highest index recorded
    assert task_label(src, 1) == "lid_press (task 1)"
    arrays = src.episode_arrays(1)
    # Actions lead the state: the commanded palm goes down before the measured one follows.
    assert np.abs(arrays[ACTION] - arrays[OBS_STATE]).max() > 1e-3
    with pytest.raises(FileExistsError):
        record_demos("lid_press", 1, out, seed=0, image_size=SIZE)


def test_record_lerobot_through_the_cli(tmp_path):
    out = tmp_path / "lerobot"
    code = main(["sim", "record", "--task", "lid_press", "--episodes", "1", "--out", str(out),
                 "--format", "lerobot", "--image-size", *map(str, SIZE)])  # fmt: skip
    assert code == 0
    assert (out / "meta" / "info.json").is_file()
    _check_source(open_dataset(out), 1, task_index=1)


def test_task_names_that_disagree_are_an_error(tmp_path):
    from deco.data.deco50 import Deco50Source, write_episode, write_task_names
    from deco.data.errors import DatasetError

    n = 3
    arrays = dict(
        images={c: np.zeros((n, 8, 8, 3), np.uint8) for c in ("left", "right")},
        state=np.zeros((n, 28)),
        action=np.zeros((n, 28)),
        tactile={s: np.zeros((n, 1062)) for s in ("left", "right")},
    )
    for group in ("a", "b"):
        write_episode(tmp_path / group / "episode_000000", task_index=0, **arrays)
    write_task_names(tmp_path / "a", ["press"])
    assert Deco50Source(tmp_path).task_names == ["press"]
    write_task_names(tmp_path / "b", ["insert"])
    with pytest.raises(DatasetError, match="task 0 is 'press'"):
        Deco50Source(tmp_path)
    (tmp_path / "b" / "tasks.json").write_text("[1, 2]")
    with pytest.raises(DatasetError, match="unreadable task names"):
        Deco50Source(tmp_path)
