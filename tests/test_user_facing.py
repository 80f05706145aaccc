"""What a user reads: preset descriptions, help texts, the server's start-up line."""

from __future__ import annotations

import logging

from deco.cli import build_parser
from deco.config import PRESETS
from deco.runtime import PolicyRuntime
from deco.serve.server import PolicyServer
from test_runtime import make_adapter, make_checkpoint


def test_every_preset_has_a_description(capsys):
    undescribed = [name for name, p in PRESETS.items() if not p.description.strip()]
    assert not undescribed, f"presets without a description: {undescribed}"
    from deco.cli import main

    assert main(["info", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(PRESETS)
    assert all(len(line.split(maxsplit=1)) == 2 for line in lines), lines


def test_viz_arguments_have_help():
    import argparse

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    viz = sub.choices["viz"]
    missing = [a.dest for a in viz._actions if a.dest != "help" and not a.help]
    assert not missing, f"`deco viz` arguments without help text: {missing}"


def test_server_names_the_adapter_it_serves(tmp_path, caplog):
    base = make_checkpoint(tmp_path / "ckpt")
    adapter = make_adapter(base, tmp_path / "adapter")
    policy = PolicyRuntime.from_checkpoint(base, adapter, seed=0)
    sha = policy.metadata["adapter_sha256"]
    with caplog.at_level(logging.INFO, logger="deco.serve"), PolicyServer(policy, port=0).run_in_thread():
        pass
    started = [r.getMessage() for r in caplog.records if r.getMessage().startswith("serving ")]
    assert started and started[0].startswith(f"serving debug + adapter {sha[:12]} on ws://127.0.0.1:")


def test_server_without_adapter_names_only_the_preset(tmp_path, caplog):
    policy = PolicyRuntime.from_checkpoint(make_checkpoint(tmp_path / "ckpt"), seed=0)
    with caplog.at_level(logging.INFO, logger="deco.serve"), PolicyServer(policy, port=0).run_in_thread():
        pass
    started = [r.getMessage() for r in caplog.records if r.getMessage().startswith("serving ")]
    assert started and started[0].startswith("serving debug on ws://")
