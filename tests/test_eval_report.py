"""Report numbers (Wilson interval, per-stage rates, failure kinds) and the tactile heat map."""

from __future__ import annotations

import json

import numpy as np
import pytest

from deco.constants import INSPIRE_HAND
from deco.eval.report import summarize, wilson_interval, write_report
from deco.eval.rollout import EpisodeResult
from deco.eval.video import compose_frame, tactile_heatmap

STAGES = ("a", "b", "c")


def _result(k: int, stage: int, failure: str | None) -> EpisodeResult:
    return EpisodeResult(k, k, stage == 3 and failure is None, stage, STAGES, failure, 100, 1.0)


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


def test_heatmap_places_each_pad():
    taxels = np.zeros(INSPIRE_HAND.num_taxels, dtype=np.float32)
    blank = tactile_heatmap(taxels, cell=1)
    sl = INSPIRE_HAND.pad_slice("palm")
    taxels[sl.start] = INSPIRE_HAND.max_raw  # the palm pad's first taxel at full scale
    img = tactile_heatmap(taxels, cell=1)
    diff = np.argwhere(np.any(img != blank, axis=-1))
    assert len(diff) == 1
    y, x = diff[0]
    assert y > img.shape[0] * 0.7  # the palm is drawn under the digits
    assert tuple(img[y, x]) == (255, 255, 255)
    with pytest.raises(ValueError, match="1062"):
        tactile_heatmap(np.zeros(10))


def test_compose_frame_has_even_size():
    obs = {
        "observation.images.left": np.zeros((47, 63, 3), np.uint8),
        "observation.images.right": np.zeros((47, 63, 3), np.uint8),
        "observation.tactile.left": np.zeros(1062, np.float32),
        "observation.tactile.right": np.zeros(1062, np.float32),
    }
    frame = compose_frame(obs)
    assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0 and frame.dtype == np.uint8
