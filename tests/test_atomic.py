"""deco.atomic: whole files or nothing, and nothing left behind."""

from __future__ import annotations

import json

import pytest

from deco import atomic
from deco.checkpoint import remove_stale_staging


def test_writes_replace_whole_files_and_leave_no_staging(tmp_path):
    path = tmp_path / "sub" / "results.json"
    atomic.write_json(path, {"a": 1})
    atomic.write_json(path, {"a": 2}, durable=True)
    assert json.loads(path.read_text()) == {"a": 2}
    atomic.write_text(tmp_path / "t.md", "héllo\n")
    assert (tmp_path / "t.md").read_text(encoding="utf-8") == "héllo\n"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["results.json", "sub", "t.md"]


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "cell.json"
    atomic.write_json(path, {"done": True})

    def crash(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(atomic.os, "replace", crash)
    with pytest.raises(OSError, match="disk gone"):
        atomic.write_json(path, {"done": False})
    assert json.loads(path.read_text()) == {"done": True}
    assert [p.name for p in tmp_path.iterdir()] == ["cell.json"]  # the staging file is gone too


def test_what_a_killed_write_leaves_is_what_checkpoints_clear(tmp_path, monkeypatch):
    path = tmp_path / "latest.json"

    def killed(src, dst):  # the process dies between the write and the rename: no clean-up runs
        monkeypatch.setattr(atomic.os.path, "exists", lambda _: False)
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        atomic.write_json(path, {"step": 3})
    monkeypatch.undo()
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".latest.json.") and left[0].endswith(".tmp")
    remove_stale_staging(path)
    assert not list(tmp_path.iterdir())
