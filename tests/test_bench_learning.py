"""`deco bench learning` end to end on a tiny recipe: cells, caching, resume, results."""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import replace
from pathlib import Path

import pytest

from deco.bench.commands import make_recipe, select_policies
from deco.bench.learning import Interrupted, LearningBenchmark, PolicySpec, Recipe, select_cells
from deco.cli import build_parser, main

TINY = [
    "--family",
    "debug",
    "--tasks",
    "lid_press",
    "--demos",
    "1",
    "--eval-episodes",
    "1",
    "--steps",
    "2",
    "--image-size",
    "64",
    "64",
]


def test_cells_pull_in_what_they_need():
    recipe = Recipe(
        tasks=("lid_press",),
        policies=(PolicySpec("DECO", "debug", 2), PolicySpec("DECO.p", "debug-p", 1, base="DECO")),
    )
    assert select_cells(recipe, ["eval:DECO.p:*"]) == [
        "record:lid_press",
        "train:DECO",
        "train:DECO.p",
        "eval:DECO.p:lid_press",
    ]
    with pytest.raises(ValueError, match="match no cell"):
        select_cells(recipe, ["eval:DP:*"])
    with pytest.raises(ValueError, match="not in the recipe"):
        Recipe(policies=(PolicySpec("DECO.p", "debug-p", 1, base="DECO"),))
    # The touch-hidden control: on the strongly tactile tasks only, after the policy's training.
    hidden = replace(recipe, tasks=("pick_place", "lid_press"), touch_hidden=("DECO.p",))
    assert select_cells(hidden, ["eval-hidden:*"]) == [
        "record:pick_place",
        "record:lid_press",
        "train:DECO",
        "train:DECO.p",
        "eval-hidden:DECO.p:lid_press",
    ]
    with pytest.raises(ValueError, match=r"touch_hidden names \['DECO.q'\]"):
        replace(recipe, touch_hidden=("DECO.q",))


def test_touch_hidden_defaults_to_the_adapters_and_refuses_policies_that_read_no_touch():
    parse = build_parser().parse_args
    recipe = make_recipe(
        parse(["bench", "learning", *TINY, "--policies", "DECO", "DECO.p", "DECO.p@1", "DP.t"])
    )
    assert recipe.touch_hidden == ("DECO.p", "DECO.p@1")
    recipe = make_recipe(
        parse(["bench", "learning", *TINY, "--policies", "DECO", "DECO.p", "--touch-hidden"])
    )
    assert recipe.touch_hidden == ()
    args = ["bench", "learning", *TINY, "--policies", "DECO", "DECO.p-blind", "DP.t", "--touch-hidden"]
    assert make_recipe(parse([*args, "DP.t"])).touch_hidden == ("DP.t",)
    for blind in ("DECO", "DECO.p-blind"):
        with pytest.raises(ValueError, match=f"{blind}.*read no touch"):
            make_recipe(parse([*args, blind]))
    with pytest.raises(ValueError, match="not among the recipe's policies"):
        make_recipe(parse([*args, "ACT"]))
    with pytest.raises(ValueError, match="read no touch"):  # the Recipe itself refuses, not only the CLI
        Recipe(policies=(PolicySpec("DECO", "debug", 2),), touch_hidden=("DECO",))


def test_clamp_state_is_part_of_the_recipe_and_reaches_every_evaluation(tmp_path, monkeypatch):
    """--clamp-state is recorded in the recipe, and each evaluation's policy clamps the observed state."""
    import deco.eval.rollout as rollout

    parse = build_parser().parse_args
    assert make_recipe(parse(["bench", "learning", *TINY])).clamp_state is False
    recipe = make_recipe(parse(["bench", "learning", *TINY, "--clamp-state"]))
    assert recipe.clamp_state is True
    bench = LearningBenchmark(tmp_path, recipe)
    trained = {"base_checkpoint": None, "checkpoint": "C", "adapter": None}
    monkeypatch.setattr(bench, "result", lambda cell: trained)
    seen = {}

    def no_episodes(factory, *args, **kwargs):
        seen.update(factory.keywords)
        raise Interrupted

    monkeypatch.setattr(rollout, "run_episodes", no_episodes)
    with pytest.raises(Interrupted):
        bench.evaluate("DECO", "lid_press")
    assert seen["clamp_state"] is True and seen["hide_touch"] is False


def test_n_action_steps_is_part_of_the_recipe_and_fits_every_chunk():
    parse = build_parser().parse_args
    assert make_recipe(parse(["bench", "learning", *TINY])).n_action_steps == 4
    recipe = make_recipe(parse(["bench", "learning", *TINY, "--n-action-steps", "1"]))
    assert recipe.n_action_steps == 1
    for bad in ("0", "9"):  # the debug presets predict chunks of 8
        with pytest.raises(ValueError, match="n_action_steps must be between 1 and the shortest chunk"):
            make_recipe(parse(["bench", "learning", *TINY, "--n-action-steps", bad]))


def test_contact_weight_is_part_of_the_recipe_and_older_folders_read_as_its_default(tmp_path):
    parse = build_parser().parse_args
    assert make_recipe(parse(["bench", "learning", *TINY])).contact_weight == 1.0
    recipe = make_recipe(parse(["bench", "learning", *TINY, "--contact-weight", "4"]))
    assert recipe.contact_weight == 4.0
    with pytest.raises(ValueError, match="contact_weight must be positive"):
        make_recipe(parse(["bench", "learning", *TINY, "--contact-weight", "0"]))
    # A folder written before the field existed holds no contact_weight: it ran with the default, 1.
    plain = replace(recipe, contact_weight=1.0)
    LearningBenchmark(tmp_path, plain).check_folder()
    written = json.loads((tmp_path / "recipe.json").read_text())
    assert written["contact_weight"] == 1.0
    del written["contact_weight"]
    (tmp_path / "recipe.json").write_text(json.dumps(written))
    LearningBenchmark(tmp_path, plain).check_folder()
    with pytest.raises(ValueError, match="another recipe"):
        LearningBenchmark(tmp_path, recipe).check_folder()


def test_episode_noise_is_on_and_a_folder_from_before_it_reads_as_the_same_noise(tmp_path):
    """Evaluations draw each episode's noise of its own unless --same-noise; a folder written before the
    field existed evaluated with the same noise every episode, and only --same-noise may add to it."""
    parse = build_parser().parse_args
    recipe = make_recipe(parse(["bench", "learning", *TINY]))
    same = make_recipe(parse(["bench", "learning", *TINY, "--same-noise"]))
    assert recipe.episode_noise and not same.episode_noise
    LearningBenchmark(tmp_path, same).check_folder()
    written = json.loads((tmp_path / "recipe.json").read_text())
    assert written["episode_noise"] is False
    del written["episode_noise"]
    (tmp_path / "recipe.json").write_text(json.dumps(written))
    LearningBenchmark(tmp_path, same).check_folder()
    with pytest.raises(ValueError, match="another recipe"):
        LearningBenchmark(tmp_path, recipe).check_folder()


def test_action_noise_reaches_the_recording_and_is_part_of_the_recipe(tmp_path, monkeypatch):
    import deco.sim.record

    parse = build_parser().parse_args
    assert make_recipe(parse(["bench", "learning", *TINY])).action_noise == 0.0
    recipe = make_recipe(
        parse(["bench", "learning", *TINY, "--action-noise", "0.002", "--n-action-steps", "2"])
    )
    with pytest.raises(ValueError, match="action_noise must be a non-negative"):
        make_recipe(parse(["bench", "learning", *TINY, "--action-noise", "-0.1"]))
    calls = []
    monkeypatch.setattr(
        deco.sim.record, "record_demos", lambda *a, **k: calls.append(k) or {"episodes": 1, "frames": 2}
    )
    LearningBenchmark(tmp_path, recipe).record(recipe.tasks[0])
    assert (calls[0]["action_noise"], calls[0]["noise_hold"]) == (0.002, 2)  # held over a chunk's actions
    LearningBenchmark(tmp_path, recipe).check_folder()
    with pytest.raises(ValueError, match="another recipe"):  # a noiseless recipe may not reuse its demos
        LearningBenchmark(tmp_path, replace(recipe, action_noise=0.0)).check_folder()


def test_plugin_steps_set_only_the_plug_in_policies():
    parse = build_parser().parse_args
    recipe = make_recipe(
        parse(["bench", "learning", *TINY, "--policies", "DECO", "DECO.p", "DECO.p@1", "--plugin-steps", "7"])
    )
    assert [(p.name, p.steps) for p in recipe.policies] == [("DECO", 2), ("DECO.p", 7), ("DECO.p@1", 7)]
    with pytest.raises(ValueError, match="--plugin-steps must be at least 1"):
        make_recipe(parse(["bench", "learning", *TINY, "--plugin-steps", "0"]))


def test_one_action_per_chunk_with_relative_actions_warns():
    relative = (PolicySpec("DECO", "sim-small-rel", 2),)
    with pytest.warns(UserWarning, match="relative to the state"):
        Recipe(policies=relative, n_action_steps=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Recipe(policies=relative, n_action_steps=4)
        Recipe(policies=(PolicySpec("DECO", "sim-small", 2),), n_action_steps=1)


def test_replicates_are_named_by_their_seed_and_train_after_their_base():
    policies = list(Recipe().policies)
    chosen = select_policies(policies, ["DECO.p@2", "DECO.p", "DECO", "DECO.p@1"])
    assert [(p.name, p.seed, p.base) for p in chosen] == [
        ("DECO", 0, None),
        ("DECO.p", 0, "DECO"),
        ("DECO.p@1", 1, "DECO"),
        ("DECO.p@2", 2, "DECO"),
    ]
    assert chosen[3].preset == chosen[1].preset and chosen[3].steps == chosen[1].steps
    with pytest.raises(ValueError, match="unknown policy 'DECO.x@1'"):
        select_policies(policies, ["DECO.x@1"])
    with pytest.raises(ValueError, match="non-negative integer"):
        select_policies(policies, ["DECO.p@one"])
    with pytest.raises(ValueError, match="is DECO.p itself"):
        select_policies(policies, ["DECO.p@0"])


def test_a_resumed_training_cell_counts_the_time_of_its_interrupted_runs(tmp_path, monkeypatch):
    """The cell bookkeeping only: recording and training are replaced by stand-ins that take time (the
    real cells run in the end-to-end test below)."""
    import time

    recipe = Recipe(
        tasks=("lid_press",), demos=1, eval_episodes=1, policies=(PolicySpec("DECO", "debug", 2),)
    )
    bench = LearningBenchmark(tmp_path, recipe, log=lambda *_: None)
    runs = []

    def train(name):
        runs.append(name)
        time.sleep(0.2)
        if len(runs) == 1:
            raise Interrupted("stopped")
        return {"line": "trained"}

    monkeypatch.setattr(bench, "record", lambda task: {"line": "recorded"})
    monkeypatch.setattr(bench, "train", train)
    with pytest.raises(Interrupted):
        bench.run(["train:DECO"])
    assert bench.result("train:DECO") is None
    monkeypatch.setattr(bench, "write_results", dict)
    bench.run(["train:DECO"])
    cell = bench.result("train:DECO")
    assert runs == ["DECO", "DECO"] and cell["runs"] == 2 and cell["wall_s"] >= 0.4
    assert "runs" not in bench.result("record:lid_press")  # other cells run once


def test_cells_record_the_commit_their_process_started_with(tmp_path, monkeypatch):
    """A training takes an hour; the checkout may move on meanwhile. Its cell names the code that ran."""
    import deco.bench.learning as learning

    recipe = Recipe(
        tasks=("lid_press",), demos=1, eval_episodes=1, policies=(PolicySpec("DECO", "debug", 2),)
    )
    bench = LearningBenchmark(tmp_path, recipe, log=lambda *_: None)
    heads = iter(["aaaa", "bbbb", "cccc"])
    monkeypatch.setattr(learning, "code_version", lambda: next(heads))
    monkeypatch.setattr(bench, "record", lambda task: {"line": "recorded"})
    monkeypatch.setattr(bench, "train", lambda name: {"line": "trained"})
    monkeypatch.setattr(bench, "write_results", dict)
    bench.run(["train:DECO"])
    assert bench.result("record:lid_press")["commit"] == bench.result("train:DECO")["commit"] == "aaaa"


def test_tiny_benchmark_runs_resumes_and_reports(tmp_path, capsys):
    out = tmp_path / "bench"
    # DECO.p@1: a replicate of the adapter, trained with seed 1 on the same base
    args = ["bench", "learning", "--out", str(out), *TINY, "--policies", "DECO.p@1", "DECO", "DECO.p"]
    assert main(args) == 0
    results = json.loads((out / "results.json").read_text())
    assert [r["policy"] for r in results["rows"]] == [
        "DECO",
        "DECO.p",
        "DECO.p, touch hidden",
        "DECO.p@1",
        "DECO.p@1, touch hidden",
    ]
    rows = {(r["policy"], r["task"]): r for r in results["rows"]}
    for r in rows.values():
        assert r["eval"]["episodes"] == 1 and 0 <= r["eval"]["successes"] <= 1
        assert [s["name"] for s in r["eval"]["per_stage"]] == ["lid_down", "latched", "released"]
        assert r["train_cpu_s"] > 0
    # The adapter trains a small part of what the vision policy trains.
    assert rows["DECO.p", "lid_press"]["trainable_params"] < rows["DECO", "lid_press"]["trainable_params"]
    assert (out / "results.png").stat().st_size > 1000
    table = (out / "results.md").read_text()
    assert "| DECO.p | `lid_press` |" in table
    main_table, _, paired_part = table.partition("\n\n")
    header, _, *body = main_table.splitlines()
    assert "mean steps" in header and "steps slowed" in header and "first touch" in header
    for line in body:  # every evaluation reports the share of steps the simulator's joint-speed limit slowed
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert len(cells) == 10 and cells[6].endswith("%") and 0 <= float(cells[6][:-1]) <= 100
        # and how the hands met the lid: a median speed and peak force, or that they never touched it
        assert cells[7] == "no touch" or re.fullmatch(r"\d+\.\d mm/step, peak \d+\.\d N", cells[7]), cells[7]
    trained = {
        n: json.loads((out / "cells" / f"train__{n}.json").read_text())
        for n in ("DECO", "DECO.p", "DECO.p@1")
    }
    assert (
        trained["DECO.p"]["base_checkpoint"]
        == trained["DECO.p@1"]["base_checkpoint"]
        == trained["DECO"]["checkpoint"]
    )
    assert [trained[n]["seed"] for n in ("DECO", "DECO.p", "DECO.p@1")] == [0, 0, 1]
    adapters = [
        json.loads((Path(trained[n]["adapter"]) / "adapter_config.json").read_text())
        for n in ("DECO.p", "DECO.p@1")
    ]
    assert adapters[0]["adapter_sha256"] != adapters[1]["adapter_sha256"]  # the seed reached the training
    # How the evaluation ran (episodes side by side, the default) is recorded in its cell, not in the recipe.
    assert json.loads((out / "cells" / "eval__DECO__lid_press.json").read_text())["batch"] == 8
    # The control with the taxels hidden from the adapter ran as its own cell, into its own folder.
    hidden = json.loads((out / "cells" / "eval-hidden__DECO.p__lid_press.json").read_text())
    assert hidden["hide_touch"] is True
    info = json.loads((out / "evals" / "DECO.p-touch-hidden" / "lid_press" / "eval_info.json").read_text())
    assert info["hide_touch"] is True and info["policy"] == "DECO.p"
    assert info["episode_noise"] is True  # each episode's sampler noise its own
    assert "| DECO.p, touch hidden | `lid_press` |" in table
    # Each adapter paired on the same seeds with its base and with itself with the touch hidden.
    assert [(r["a"], r["b"]) for r in results["paired"]] == [
        ("DECO.p", "DECO"),
        ("DECO.p", "DECO.p, touch hidden"),
        ("DECO.p@1", "DECO"),
        ("DECO.p@1", "DECO.p@1, touch hidden"),
    ]
    for r in results["paired"]:
        a, b = rows[r["a"], "lid_press"]["eval"], rows[r["b"], "lid_press"]["eval"]
        assert r["seeds"] == 1 and r["both"] + r["only_a"] == a["successes"]
        assert r["both"] + r["only_b"] == b["successes"]
    assert "| `lid_press` | DECO.p | DECO.p, touch hidden | 1 |" in paired_part
    # Everything is cached: a second run redoes nothing; --list says so.
    capsys.readouterr()
    assert main(args) == 0
    assert capsys.readouterr().out.count("done before, kept") == 9
    assert main([*args, "--list"]) == 0
    assert all(line.startswith("done") for line in capsys.readouterr().out.splitlines())
    # A policy trained with one seed is not taken for another.
    recipe = make_recipe(build_parser().parse_args(args))
    reseeded = tuple(replace(p, seed=2) if p.name == "DECO.p" else p for p in recipe.policies)
    bench = LearningBenchmark(out, replace(recipe, policies=reseeded), log=lambda *_: None)
    with pytest.raises(ValueError, match="with seed 0, the recipe asks .* with seed 2"):
        bench.run(["eval:DECO.p:*"])
    # Another recipe into the same folder is refused.
    assert main(["bench", "learning", "--out", str(out), *TINY[:-3], "--image-size", "48", "64"]) == 2


def test_takeovers_come_from_a_policy_trained_elsewhere_and_join_what_every_policy_trains_on(
    tmp_path, monkeypatch
):
    import deco.sim.record

    parse = build_parser().parse_args
    plug = [*TINY[:2], "--tasks", "plug_insert", *TINY[4:]]
    source = tmp_path / "first"
    recipe = make_recipe(
        parse(
            ["bench", "learning", *plug, "--takeover-from", f"{source}:DECO.p", "--takeover-episodes", "3"]
            + ["--takeover-delay", "20"]
        )
    )
    assert (recipe.takeover_from, recipe.takeover_episodes, recipe.takeover_delay) == (
        f"{source}:DECO.p",
        3,
        20,
    )
    with pytest.raises(ValueError, match="takeover_delay >= 0"):
        replace(recipe, takeover_delay=-1)
    assert select_cells(recipe, ["train:DECO"]) == [
        "record:plug_insert",
        "takeover:plug_insert",
        "train:DECO",
    ]
    with pytest.raises(ValueError, match=r"experts of \['pick_place'\] have no resume script"):
        make_recipe(parse(["bench", "learning", *TINY[:2], "--takeover-from", f"{source}:DECO.p"]))
    with pytest.raises(ValueError, match="FOLDER:POLICY"):
        make_recipe(parse(["bench", "learning", *plug, "--takeover-from", "DECO.p"]))
    bench = LearningBenchmark(tmp_path / "second", recipe)
    with pytest.raises(FileNotFoundError, match="no trained DECO.p there"):
        bench.takeover("plug_insert")
    cell = {"checkpoint": "ckpt/step", "base_checkpoint": "base/step", "adapter": "ada"}
    (source / "cells").mkdir(parents=True)
    (source / "cells" / "train__DECO.p.json").write_text(json.dumps(cell))
    calls = []

    def record(factory, task, episodes, out, **kw):
        calls.append((factory, task, episodes, Path(out), kw))
        return {"episodes": episodes, "frames": 30, "takeover_steps": [5, 7, 6]}

    monkeypatch.setattr(deco.sim.record, "record_takeovers", record)
    result = bench.takeover("plug_insert")
    factory, task, episodes, out, kw = calls[0]
    # the source's base and adapter, executing the recipe's actions per chunk, on seeds of their own
    assert factory.args == ("base/step", "ada") and factory.keywords["n_action_steps"] == 4
    assert (task, episodes, out) == ("plug_insert", 3, bench.demos() / "plug_insert-takeover")
    assert (kw["seed"], kw["max_delay"]) == (400_000, 20) and "step 6 (median)" in result["line"]
    bench.check_folder()
    with pytest.raises(ValueError, match="another recipe"):  # other takeovers may not share the folder
        LearningBenchmark(tmp_path / "second", replace(recipe, takeover_from=None)).check_folder()
