"""The whole loop on a CPU: expert demos -> `deco train` (tiny preset) -> `deco eval` writes its report."""

from __future__ import annotations

import json

import pytest

import deco.sim  # noqa: F401
from deco.cli import main
from helpers import ran_to_its_end


def test_record_train_eval(tmp_path):
    demos, run, report = tmp_path / "demos", tmp_path / "run", tmp_path / "eval"
    size = ["48", "64"]
    assert (
        main(
            [
                "sim",
                "record",
                "--task",
                "lid_press",
                "--episodes",
                "2",
                "--out",
                str(demos),
                "--image-size",
                *size,
            ]
        )
        == 0
    )
    train = ["train", "--preset", "debug", "--data", str(demos), "--out", str(run), "--steps", "2"]
    assert main([*train, "--batch-size", "2", "--num-workers", "0", "--no-progress", "--device", "cpu"]) == 0
    checkpoints = sorted((run / "checkpoints").glob("step_*"))
    assert checkpoints, f"no checkpoint in {run}"
    args = ["eval", "--checkpoint", str(checkpoints[-1]), "--task", "lid_press", "--episodes", "1"]
    assert main([*args, "--max-steps", "4", "--n-videos", "1", "--out", str(report)]) == 0
    info = json.loads((report / "eval_info.json").read_text())
    # Trained on lid_press (task index 1) and evaluated on it: the checkpoint says so, and no warning.
    assert json.loads((checkpoints[-1] / "normalization.json").read_text())["task_indices"] == [1]
    assert info["warnings"] == [] and info["adapter"] is None  # no adapter: JSON null, not "None"
    (episode,) = info["episodes"]
    assert ran_to_its_end(episode, 4)
    assert episode["failure"] != "error" and (report / "summary.md").is_file()  # the task's own outcome
    assert len(list((report / "videos").glob("*.mp4"))) == 1
    assert (info["n_action_steps"], info["sampling_steps"], info["noise_seed"]) == (None, None, 0)
    # overrides out of range stop before any episode, with the reason
    with pytest.raises(SystemExit, match="n_action_steps must be in"):
        main([*args, "--n-videos", "0", "--out", str(report), "--n-action-steps", "0"])
    with pytest.raises(SystemExit, match="num_steps must be an integer"):
        main([*args, "--n-videos", "0", "--out", str(report), "--sampling-steps", "0"])
    # the state clamped to the training data's range (its normalization.json has the min and max)
    clamped = tmp_path / "eval_clamped"
    assert main([*args, "--max-steps", "4", "--n-videos", "0", "--out", str(clamped), "--clamp-state"]) == 0
    info = json.loads((clamped / "eval_info.json").read_text())
    assert info["clamp_state"] is True and ran_to_its_end(info["episodes"][0], 4)
    assert info["noise_scale"] == 1.0
    with pytest.raises(SystemExit, match="noise_scale must be"):
        main([*args, "--n-videos", "0", "--out", str(report), "--noise-scale", "-1"])
    assert info["hide_touch"] is False
    with pytest.raises(SystemExit, match="reads no tactile sensor"):  # a vision policy has no touch to hide
        main([*args, "--n-videos", "0", "--out", str(report), "--hide-touch"])
    # ACT's temporal ensemble, as `deco serve` offers it: a chunk every step
    ensembled = tmp_path / "eval_ensembled"
    te = ["--temporal-ensemble-coeff", "0.01"]
    assert main([*args, "--max-steps", "3", "--n-videos", "0", "--out", str(ensembled), *te]) == 0
    info = json.loads((ensembled / "eval_info.json").read_text())
    assert info["temporal_ensemble_coeff"] == 0.01 and ran_to_its_end(info["episodes"][0], 3)
    with pytest.raises(SystemExit, match="replans every step"):
        main([*args, "--n-videos", "0", "--out", str(report), *te, "--n-action-steps", "4"])


def test_eval_threads_follow_the_flag_then_omp_num_threads_then_the_cpus(monkeypatch):
    """Two `deco eval` runs side by side on a 2-core machine each took cpu_count // workers threads, 4 on 2
    cores; OMP_NUM_THREADS=1, which the rest of the package's torch jobs follow, now gives them 1 each."""
    from deco.eval.commands import eval_threads

    monkeypatch.setattr("os.cpu_count", lambda: 8)
    assert eval_threads(3, workers=1, environ={"OMP_NUM_THREADS": "1"}) == 3
    assert eval_threads(None, workers=1, environ={"OMP_NUM_THREADS": "1"}) == 1
    assert eval_threads(None, workers=2, environ={}) == 4
    assert eval_threads(None, workers=16, environ={"OMP_NUM_THREADS": "many"}) == 1
    with pytest.raises(SystemExit, match="--threads"):
        eval_threads(0, workers=1, environ={})
