"""Actions relative to the observed state (action_frame="state"): statistics, normaliser, training, sampling."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from deco.config import ModelConfig, get_preset
from deco.constants import ACTION, ACTION_RELATIVE, OBS_STATE
from deco.data import open_dataset
from deco.data.normalize import Normalizer
from deco.data.stats import compute_stats, relative_actions
from deco.data.synthetic import write_synthetic_deco50
from deco.train.trainer import latest_checkpoint
from helpers import identity_stats

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
FAST = ["--set", "augment=false", "--set", "num_workers=0", "--no-progress", "--device", "cpu"]


def deco(*args: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "deco", *args], capture_output=True, text=True, env=ENV, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "d50"
    write_synthetic_deco50(root, [14, 12, 16, 10], tasks=[0, 1, 0, 1], height=48, width=64)
    return root


def test_relative_statistics_are_over_every_frame_and_its_chunk(dataset):
    src = open_dataset(dataset)
    stats = compute_stats(src, relative_horizon=5)
    rel = stats[ACTION_RELATIVE]
    assert rel["horizon"] == 5 and len(rel["mean"]) == src.action_dim
    pairs = sum(sum(min(5, n - t) for t in range(n)) for n in src.episode_lengths)
    assert rel["count"] == pairs
    a = src.episode_arrays(0)
    diffs = relative_actions(a[OBS_STATE], a[ACTION], 5)
    np.testing.assert_allclose(diffs[1], a[ACTION][1] - a[OBS_STATE][0])  # frame 0, action 1
    np.testing.assert_allclose(diffs[5], a[ACTION][1] - a[OBS_STATE][1])  # frame 1, action 1
    assert ACTION_RELATIVE not in compute_stats(src)  # only when asked


def test_normaliser_subtracts_the_chunks_starting_state_and_adds_it_back():
    stats = identity_stats(3, 3, 0)
    stats[ACTION_RELATIVE] = {"mean": [0.1, -0.2, 0.0], "std": [0.5, 2.0, 1.0]}
    n = Normalizer(stats, 3, 3, action_frame="state")
    a, s = torch.randn(2, 4, 3), torch.randn(2, 3)
    z = n.normalize_action(a, s)
    torch.testing.assert_close(
        z, (a - s[:, None] - torch.tensor([0.1, -0.2, 0.0])) / torch.tensor([0.5, 2.0, 1.0])
    )
    torch.testing.assert_close(n.unnormalize_action(z, s), a)
    with pytest.raises(ValueError, match="pass the state"):
        n.normalize_action(a)
    with pytest.raises(KeyError, match="action.relative"):
        Normalizer(identity_stats(3, 3, 0), 3, 3, action_frame="state")
    with pytest.raises(ValueError, match="state_dim"):
        ModelConfig(state_dim=0, action_frame="state")


def test_relative_vision_and_plugin_train_and_predict_targets_near_the_state(dataset, tmp_path):
    base, plug = tmp_path / "rel", tmp_path / "rel-p"
    common = ["--data", str(dataset), "--steps", "3", *FAST]
    deco("train", "--preset", "debug-rel", "--out", str(base), *common)
    stats = json.loads((base / "stats.json").read_text())
    assert stats[ACTION_RELATIVE]["horizon"] == get_preset("debug-rel").model.chunk_size
    ckpt = latest_checkpoint(base)
    deco("train", "--preset", "debug-rel-p", "--out", str(plug), "--init-from", str(ckpt), *common)
    with pytest.raises(subprocess.CalledProcessError):  # an absolute plug-in on a relative base is refused
        subprocess.run(
            [
                sys.executable,
                "-m",
                "deco",
                "train",
                "--preset",
                "debug-p",
                "--out",
                str(tmp_path / "x"),
                "--init-from",
                str(ckpt),
                *common,
            ],
            check=True,
            capture_output=True,
            env=ENV,
            timeout=300,
        )
    from deco.policy import DecoPolicy
    from deco.runtime import PolicyRuntime

    src = open_dataset(dataset)
    arrays = src.episode_arrays(0)
    policy = DecoPolicy.from_checkpoint(ckpt, adapter=plug / "adapter")
    assert policy.cfg.action_frame == "state"
    rt = PolicyRuntime(policy)
    obs = {OBS_STATE: arrays[OBS_STATE][3], "task_index": 0}
    for name, image in src.read_images(0, 3).items():
        obs[f"observation.images.{name}"] = image
    for s in src.tactile_sensors:
        obs[f"observation.tactile.{s}"] = arrays[f"observation.tactile.{s}"][3]
    noise = torch.randn(
        1, policy.cfg.chunk_size, policy.cfg.action_dim, generator=torch.Generator().manual_seed(0)
    )
    batch = rt.to_batch(obs)
    chunk = rt.predict_batch([batch], noise)[0]
    # the runtime's targets are the network's relative actions, de-normalised by the relative statistics,
    # plus the state the observation carried
    rel = stats[ACTION_RELATIVE]
    with torch.inference_mode():
        net = policy.sample_chunk(batch, noise=noise)[0]
    want = net.numpy() * np.asarray(rel["std"]) + np.asarray(rel["mean"]) + arrays[OBS_STATE][3]
    np.testing.assert_allclose(chunk, want, atol=1e-4)
    assert np.abs(arrays[OBS_STATE][3]).max() > 0.01  # that state is far above the tolerance: not vacuous
