"""Statistics: `compute_stats` and `deco stats` against numpy; JSON round trip; the Normalizer reads them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from deco.cli import main
from deco.constants import ACTION, OBS_STATE, tactile_key
from deco.data import load_stats, open_dataset, save_stats
from deco.data.deco50 import tactile_path
from deco.data.normalize import Normalizer
from deco.data.stats import compute_stats
from deco.data.synthetic import write_synthetic_deco50


@pytest.fixture
def root(tmp_path):
    root = tmp_path / "ds"
    written = write_synthetic_deco50(root, [7, 5, 9], tasks=[0, 1, 0], height=16, width=16)
    return root, written


def _check_against_numpy(stats, written, episodes=None):
    eps = [written[i] for i in (episodes if episodes is not None else range(len(written)))]
    for key, field in ((OBS_STATE, "state"), (ACTION, "action")):
        x = np.concatenate([e[field] for e in eps]).astype(np.float64)
        np.testing.assert_allclose(stats[key]["mean"], x.mean(0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(stats[key]["std"], x.std(0), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(stats[key]["min"], x.min(0))
        np.testing.assert_array_equal(stats[key]["max"], x.max(0))
        np.testing.assert_allclose(stats[key]["q01"], np.quantile(x, 0.01, axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(stats[key]["q99"], np.quantile(x, 0.99, axis=0), rtol=1e-12, atol=1e-12)
        assert stats[key]["count"] == len(x)
    for s in ("left", "right"):
        t = np.concatenate([e["tactile"][s] for e in eps])
        assert stats[tactile_key(s)]["max"] == float(t.max()) and stats[tactile_key(s)]["min"] == float(
            t.min()
        )
    assert stats["num_frames"] == sum(len(e["state"]) for e in eps) and stats["num_episodes"] == len(eps)


def test_compute_stats_matches_numpy(root, tmp_path):
    path, written = root
    src = open_dataset(path)
    stats = compute_stats(src)
    _check_against_numpy(stats, written)
    assert compute_stats(src, workers=2) == stats
    _check_against_numpy(compute_stats(src, episodes=[2, 0]), written, episodes=[2, 0])
    out = save_stats(stats, tmp_path / "s" / "stats.json")
    assert load_stats(out) == stats
    norm = Normalizer(load_stats(out), 28, 28, tactile_sensors=("left", "right"))
    assert norm.tactile_max.tolist() == [
        stats[tactile_key("left")]["max"],
        stats[tactile_key("right")]["max"],
    ]


def _taxel_stats(left_max: float) -> dict:
    vec = {"mean": [0.0] * 28, "std": [1.0] * 28}
    return {OBS_STATE: vec, ACTION: vec, tactile_key("left"): {"max": left_max, "min": 0.0}}


def test_tactile_scales_by_max_or_by_log_and_stays_in_unit_range():
    import torch

    raw = torch.tensor([0.0, 45.0, 237.0, 4095.0, 5000.0])
    linear = Normalizer(_taxel_stats(4095.0), 28, 28, tactile_sensors=("left",))
    torch.testing.assert_close(linear.scale_tactile("left", raw), (raw / 4095.0).clamp(0, 1))
    log = Normalizer(_taxel_stats(4095.0), 28, 28, tactile_sensors=("left",), tactile_scale="log")
    got = log.scale_tactile("left", raw)
    want = torch.tensor([0.0, np.log1p(45) / np.log1p(4095), np.log1p(237) / np.log1p(4095), 1.0, 1.0])
    torch.testing.assert_close(got, want.float())
    # light contact (a plug on its seat spring) reads far from zero, a saturated grasp still reads 1
    assert got[1] > 0.4 and linear.scale_tactile("left", raw)[1] < 0.02
    zero = Normalizer(_taxel_stats(4095.0), 28, 28, tactile_sensors=("left",), tactile_scale="zero")
    assert not zero.scale_tactile("left", raw).any()
    with pytest.raises(ValueError, match="tactile scale"):
        Normalizer(_taxel_stats(4095.0), 28, 28, tactile_sensors=("left",), tactile_scale="sqrt")


def test_the_touch_blind_control_acts_the_same_whatever_the_pads_read():
    from deco.config import get_preset
    from deco.constants import TASK_INDEX, image_key
    from deco.model import DECO
    from deco.policy import DecoPolicy
    from helpers import wake

    torch = pytest.importorskip("torch")
    stats = {**_taxel_stats(4095.0), tactile_key("right"): {"max": 4095.0, "min": 0.0}}
    cfgs = {n: get_preset(n).model for n in ("debug-p", "debug-p-blind")}
    assert cfgs["debug-p-blind"] == dataclasses.replace(cfgs["debug-p"], tactile_scale="zero")
    g = torch.Generator().manual_seed(0)
    batch = {
        image_key(c): torch.randint(0, 256, (1, 3, 64, 64), generator=g, dtype=torch.uint8)
        for c in ("left", "right")
    }
    batch[OBS_STATE], batch[TASK_INDEX] = torch.randn(1, 28, generator=g), torch.zeros(1, dtype=torch.long)
    pressed = {tactile_key(s): torch.full((1, 1062), 3000.0) for s in ("left", "right")}
    untouched = {tactile_key(s): torch.zeros(1, 1062) for s in ("left", "right")}
    noise = torch.randn(1, 8, 28, generator=g)
    moved = {}
    for name, cfg in cfgs.items():
        torch.manual_seed(1)
        policy = DecoPolicy(wake(DECO(cfg), 1), stats, tactile_sensors=("left", "right")).eval()
        with torch.inference_mode():
            a, b = (policy.predict_action_chunk({**batch, **t}, noise=noise) for t in (pressed, untouched))
        moved[name] = float((a - b).abs().max())
    assert moved["debug-p"] > 1e-3 and moved["debug-p-blind"] == 0.0


def test_policies_take_the_tactile_scale_from_their_model_config():
    from deco.config import ModelConfig, get_preset
    from deco.model import DECO
    from deco.policy import DecoPolicy

    assert get_preset("deco-p").model.tactile_scale == "max"  # the DECO-50 recipe
    assert {get_preset(n).model.tactile_scale for n in ("sim-small-p", "sim-small-ds", "sim-small-dp-t")} == {
        "log"
    }
    cfg = ModelConfig(**{**get_preset("debug-ds").model.__dict__, "tactile_scale": "log"})
    stats = {**_taxel_stats(100.0), tactile_key("right"): {"max": 100.0, "min": 0.0}}
    policy = DecoPolicy(DECO(cfg), stats, tactile_sensors=("left", "right"))
    assert policy.normalizer.tactile_scale == "log"
    with pytest.raises(ValueError, match="tactile_scale"):
        ModelConfig(tactile_scale="sqrt")


def test_deco_stats_command(root, tmp_path, capsys):
    path, written = root
    out = tmp_path / "stats.json"
    assert main(["stats", str(path), "--out", str(out), "--workers", "2"]) == 0
    _check_against_numpy(json.loads(out.read_text()), written)
    assert "3 episodes, 21 frames" in capsys.readouterr().out

    np.save(tactile_path(path / "episode_000001", 2, "left"), np.full(1062, np.nan, np.float32))
    assert main(["stats", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "episode_000001" in err and "frame 2" in err and "--skip-bad" in err
    assert main(["stats", str(path), "--out", str(out), "--skip-bad"]) == 0
    stats = json.loads(out.read_text())
    _check_against_numpy(stats, written, episodes=[0, 2])
    assert len(stats["skipped"]) == 1 and "episode_000001" in stats["skipped"][0]
    assert "skipped episode_000001" in capsys.readouterr().out


def test_convert_and_viz_commands(root, tmp_path):
    path, written = root
    dst = tmp_path / "lr"
    assert main(["convert", str(path), str(dst)]) == 0
    assert main(["convert", str(path), str(dst)]) == 2  # exists
    lr = open_dataset(dst)
    np.testing.assert_array_equal(lr.episode_arrays(2)[ACTION], written[2]["action"])
    assert main(["stats", str(dst), "--out", str(tmp_path / "a.json")]) == 0
    assert main(["stats", str(path), "--out", str(tmp_path / "b.json")]) == 0
    a, b = json.loads((tmp_path / "a.json").read_text()), json.loads((tmp_path / "b.json").read_text())
    assert a[OBS_STATE] == b[OBS_STATE] and a[tactile_key("left")] == b[tactile_key("left")]

    video = tmp_path / "viz.mp4"
    assert main(["viz", str(dst), "--episode", "1", "--out", str(video), "--max-frames", "3"]) == 0
    import av

    with av.open(str(video)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == 3 and frames[0].shape[0] > 100
    assert main(["viz", str(dst), "--episode", "9", "--out", str(video)]) == 2
