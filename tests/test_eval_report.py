"""Report numbers (Wilson interval, per-stage rates, failure kinds) and the tactile heat map."""

from __future__ import annotations

import json

import numpy as np
import pytest

from deco.eval.report import paired_outcomes, summarize, wilson_interval, write_report
from deco.eval.rollout import EpisodeResult
from deco.eval.video import compose_frame

STAGES = ("a", "b", "c")


def _result(k: int, stage: int, failure: str | None) -> EpisodeResult:
    return EpisodeResult(k, k, stage == 3 and failure is None, stage, STAGES, failure, 100, 1.0)


def test_paired_outcomes_split_the_seeds_and_give_the_exact_mcnemar_p():
    a = {s: s < 34 for s in range(100)}  # seeds 0-33
    b = {s: s < 19 for s in range(100)}  # seeds 0-18: a wins 15 seeds, loses none
    r = paired_outcomes(a, b)
    assert (r["seeds"], r["both"], r["only_a"], r["only_b"]) == (100, 19, 15, 0)
    assert r["p_mcnemar"] == pytest.approx(2 / 2**15)
    # c: 17 seeds shared with a, 15 of its own; a has 17 of its own
    c = {s: s < 17 or 50 <= s < 65 for s in range(100)}
    r = paired_outcomes(a, c)
    assert (r["both"], r["only_a"], r["only_b"]) == (17, 17, 15)
    assert r["p_mcnemar"] == pytest.approx(0.860, abs=1e-3)  # scipy.stats.binomtest(15, 32).pvalue
    assert paired_outcomes(a, a)["p_mcnemar"] == 1.0
    with pytest.raises(ValueError, match="same seeds"):
        paired_outcomes(a, {s: True for s in range(1, 101)})


def test_wilson_interval_known_values():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_summary_counts_stages_and_failures(tmp_path):
    results = [_result(0, 3, None), _result(1, 1, "timeout"), _result(2, 2, "drop"), _result(3, 0, "timeout")]
    s = summarize(results, "t")
    assert s["successes"] == 1 and s["success_rate"] == 0.25
    assert [p["reached"] for p in s["per_stage"]] == [3, 2, 1]
    assert s["failures"] == {"drop": 1, "timeout": 2}
    assert "| success | 1/4 | 25.0% |" in s["table"] and "stage 2 (b)" in s["table"]
    paths = write_report(results, tmp_path / "rep", task="t", extra={"checkpoint": "c"})
    info = json.loads(paths["eval_info"].read_text())
    assert info["checkpoint"] == "c" and info["summary"]["ci95"] == pytest.approx(list(wilson_interval(1, 4)))
    assert info["episodes"][2]["failure"] == "drop" and info["episodes"][0]["stages"] == list(STAGES)
    assert paths["summary"].read_text().startswith("## t: 1/4")


def test_summary_counts_the_episodes_the_joint_speed_limit_slowed():
    from dataclasses import replace

    results = [replace(_result(0, 3, None), rate_limited_steps=4), _result(1, 1, "timeout")]
    s = summarize(results, "t")
    assert s["rate_limited_steps"] == 4 and s["rate_limited_episodes"] == 1
    assert "| joint targets slowed to the servos' speed | 1/2 episodes, 4 steps | 50.0% |" in s["table"]


def test_summary_gives_the_first_touch_and_peak_pad_force_medians():
    from dataclasses import replace

    touch = {"hand": "right", "step": 50}
    results = [
        replace(
            _result(0, 3, None),
            first_touch={**touch, "speed": 0.4, "force": 0.6},
            peak_pad_force={"left": 0.0, "right": 3.0},
        ),
        replace(
            _result(1, 1, "broken"),
            first_touch={**touch, "speed": 6.0, "force": 5.0},
            peak_pad_force={"left": 9.0, "right": 17.0},
        ),
        replace(_result(2, 0, "timeout"), peak_pad_force={"left": 0.0, "right": 0.0}),  # never touched
    ]
    c = summarize(results, "t")["contact"]
    assert c["touched_episodes"] == 2
    assert c["first_touch_speed_median"] == pytest.approx(3.2) and c[
        "first_touch_force_median"
    ] == pytest.approx(2.8)
    assert c["peak_pad_force_median"] == 3.0 and c["peak_pad_force_max"] == 17.0
    table = summarize(results, "t")["table"]
    assert (
        "| first touch (either hand) | 2/3 episodes | median palm speed 3.20 mm/step, pads read 2.80 N |"
        in table
    )
    assert "| peak pad force (either hand) | median 3.0 N, max 17.0 N |" in table
    # Results from a simulator that reports no contact (or written before it did): no contact entry.
    assert "contact" not in summarize([_result(0, 3, None)], "t")


def test_stages_are_counted_from_their_own_conditions():
    # pick_place-like: the block was knocked upward (stage 2 held) while the plate never moved (stage 1 did
    # not); the cumulative stage is 0. Counted from its own condition, stage 2 is reached and stage 1 is not.
    knocked = EpisodeResult(0, 0, False, 0, STAGES, "timeout", 100, 1.0, stages_reached=(False, True, False))
    cumulative = _result(1, 1, "timeout")  # no stages_reached: the old cumulative count stands
    s = summarize([knocked, cumulative], "t")
    assert [p["reached"] for p in s["per_stage"]] == [1, 1, 0]
    assert knocked.to_json()["stages_reached"] == [False, True, False]
    assert cumulative.to_json()["stages_reached"] == [True, False, False]


def test_compose_frame_has_even_size():
    obs = {
        "observation.images.left": np.zeros((47, 63, 3), np.uint8),
        "observation.images.right": np.zeros((47, 63, 3), np.uint8),
        "observation.tactile.left": np.zeros(1062, np.float32),
        "observation.tactile.right": np.zeros(1062, np.float32),
    }
    frame = compose_frame(obs)
    assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0 and frame.dtype == np.uint8
