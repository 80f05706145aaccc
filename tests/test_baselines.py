"""The paper's baselines (DP, DP.t, ACT): parameter counts, overfitting, the observation horizon, and the
same checkpoint / runtime / server / eval path as DECO."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from deco.baselines.act import ACTPolicy
from deco.baselines.dp import DiffusionPolicy, add_noise, cosine_alphas_cumprod, ddim_sample, ddim_timesteps
from deco.baselines.policies import build_network, load_policy, make_policy
from deco.cli import main
from deco.config import get_preset, model_config_from_dict, to_dict
from deco.constants import OBS_STATE, image_key, tactile_key
from deco.data import ChunkDataset, open_dataset
from deco.data.stats import compute_stats
from deco.data.synthetic import write_synthetic_deco50
from deco.model import count_parameters, mark_trainable
from deco.runtime import PolicyRuntime
from deco.train.optim import make_optimizer
from helpers import ran_to_its_end
from test_runtime import assert_select_actions_match_select_action, make_obs

BASELINES = ("debug-dp", "debug-dp-t", "debug-act")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "d50"
    write_synthetic_deco50(root, [14, 12, 16, 10], tasks=[0, 1, 0, 1], height=48, width=64)
    return root


# ---- parameter counts -------------------------------------------------------------------------------
def _count(preset: str, **changes) -> int:
    cfg = dataclasses.replace(get_preset(preset).model, **changes)
    return count_parameters(build_network(cfg))


def test_dp_parameter_count_matches_the_papers_dp():
    # Source: the DECO paper's "Training Details" table, DP: 76.46 M (ModelSize = trainable). Its DP is
    # LeRobot's Diffusion Policy with the U-Net widths changed to [256, 512, 1024]: ResNet-18 with GroupNorm
    # and 32-keypoint spatial softmax (one trunk for both views), kernel 5, 8 groups, diffusion step
    # embedding 128, FiLM scale and bias, DECO-50 shapes (28-D state and action, chunk 32, 2 views).
    # The count is 76.46 M with one observation frame in the condition; the `dp` preset keeps DP's
    # observation horizon 2, which widens the condition by one frame (156 values) in every FiLM layer.
    assert _count("dp", obs_horizon=1) == 76_461_116
    assert round(76_461_116 / 1e6, 2) == 76.46
    assert _count("dp") == 78_697_532


def test_act_parameter_counts_match_the_original_and_the_paper():
    # Source 1: tonyzhaozh/act prints "number of parameters: 83.92M" for its default config: ResNet-18
    # (frozen BatchNorm), hidden 512, 8 heads, feed-forward 3200, 4 encoder, 7 decoder and 4 CVAE encoder
    # layers, latent 32, 14-D state and action, 100 queries. (Its is_pad_head, 513 parameters that no loss
    # reads, is left out here; 83.92 M either way.)
    original = _count("act", action_dim=14, state_dim=14, chunk_size=100, num_views=1, decoder_layers=7)
    assert original == 83_922_574 and f"{original / 1e6:.2f}M" == "83.92M"
    # Source 2: the DECO paper's table, ACT: 51.60 M: LeRobot's ACT (one decoder layer, as the original's
    # output reads only the first) at DECO-50 shapes, chunk 32; the paper truncates 51.607 to 51.60.
    assert _count("act") == 51_607_452
    assert int(51_607_452 / 1e4) / 100 == 51.60


def test_dp_t_parameter_count():
    # DP.t here encodes the taxels with DECO.p's taxel encoder (68 features per frame, 1.11 M parameters).
    # The paper's DP.t (78.30 M) used "several linear layers" of unstated widths, so only ours is pinned.
    assert _count("dp-t") == 81_757_294


def test_deco_info_prints_the_baseline_counts(capsys):
    for name, total in (("dp", 78_697_532), ("dp-t", 81_757_294), ("act", 51_607_452)):
        assert main(["info", "--preset", name, "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        assert info["total_params"] == total and info["policy"] == name.split("-")[0]
        assert info["model"]["policy"] == info["policy"]


def test_configs_round_trip_and_validate():
    for name in ("dp", "dp-t", "act", "sim-small-dp", "sim-small-dp-t", "sim-small-act", *BASELINES):
        cfg = get_preset(name).model
        assert model_config_from_dict(json.loads(json.dumps(to_dict(cfg)))) == cfg
    small, base = get_preset("sim-small-dp").model, get_preset("sim-small").model
    for p in ("sim-small-dp", "sim-small-dp-t", "sim-small-act"):
        m = get_preset(p).model
        assert (m.image_size, m.num_views, m.chunk_size) == (base.image_size, base.num_views, base.chunk_size)
    with pytest.raises(ValueError, match="divisible by 4"):
        dataclasses.replace(small, chunk_size=30)
    with pytest.raises(ValueError, match="obs_horizon must be 1"):
        dataclasses.replace(get_preset("act").model, obs_horizon=2)
    with pytest.raises(ValueError, match="adapters"):
        mark_trainable(build_network(get_preset("debug-dp").model), "plugin")


# ---- the observation horizon -------------------------------------------------------------------------
def test_chunk_dataset_stacks_the_previous_frame(dataset):
    src = open_dataset(dataset)
    one = ChunkDataset(src, [0], 8, image_size=(32, 32))
    two = ChunkDataset(src, [0], 8, image_size=(32, 32), obs_horizon=2)
    for frame in (0, 5):
        s1, s2 = one[frame], two[frame]
        prev = one[max(frame - 1, 0)]
        for key in (image_key("left"), OBS_STATE, tactile_key("right")):
            assert s2[key].shape == (2, *s1[key].shape)
            assert torch.equal(s2[key][1], s1[key]) and torch.equal(s2[key][0], prev[key])
        assert torch.equal(s2["action"], s1["action"]) and s2["task_index"].shape == ()


def test_runtime_keeps_the_last_frames_for_dp(dataset, tmp_path):
    torch.manual_seed(0)
    net = build_network(get_preset("debug-dp").model)
    policy = make_policy(net, compute_stats(open_dataset(dataset))).eval()
    runtime = PolicyRuntime(policy, seed=0, n_action_steps=2)
    obs = [make_obs(i) for i in range(4)]
    noise = torch.randn(8, 28)

    def direct(frames):
        batches = [runtime.to_batch(o) for o in frames]
        batch = {k: torch.stack([b[k] for b in batches], dim=1) for k in batches[0] if k != "task_index"}
        batch["task_index"] = batches[-1]["task_index"]
        with torch.no_grad():
            return policy.predict_action_chunk(batch, noise=noise[None])[0].numpy()

    # first frame of an episode: it repeats; then the last two frames
    np.testing.assert_allclose(
        runtime.predict_action_chunk(obs[0], noise=noise), direct([obs[0]] * 2), atol=1e-5
    )
    np.testing.assert_allclose(runtime.predict_action_chunk(obs[1], noise=noise), direct(obs[:2]), atol=1e-5)
    runtime.reset()
    for o in obs[:3]:  # chunk at obs 0, queued action at obs 1, new chunk at obs 2
        runtime.select_action(o)
    history = [h[OBS_STATE] for h in runtime._history]
    assert len(history) == 2 and all(
        torch.equal(h, runtime.to_batch(o)[OBS_STATE]) for h, o in zip(history, obs[1:3])
    )
    assert runtime.metadata["policy"] == "dp" and runtime.metadata["obs_horizon"] == 2


def test_batched_sessions_keep_their_own_frames_for_dp(dataset):
    torch.manual_seed(0)
    net = build_network(get_preset("debug-dp").model)
    policy = make_policy(net, compute_stats(open_dataset(dataset))).eval()
    assert_select_actions_match_select_action(PolicyRuntime(policy, seed=0, n_action_steps=2))


# ---- learning ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", BASELINES)
def test_baseline_overfits_one_batch(dataset, name):
    torch.manual_seed(0)
    preset = get_preset(name)
    src = open_dataset(dataset)
    ds = ChunkDataset(
        src,
        [0],
        preset.model.chunk_size,
        image_size=preset.model.image_size,
        obs_horizon=preset.model.obs_horizon,
    )
    batch = torch.utils.data.default_collate([ds[i] for i in (3, 9)])
    net = build_network(preset.model)
    for trunk in [m.trunk for m in getattr(net, "rgb", [])] + [getattr(net, "trunk", None)]:
        if trunk is not None:
            trunk.requires_grad_(False)  # keeps the test fast; the rest must still fit the batch
    policy = make_policy(net, compute_stats(src))
    opt = make_optimizer(
        [p for p in policy.parameters() if p.requires_grad], preset.train.__class__(lr=1e-3, lr_min=1e-6)
    )
    g = torch.Generator().manual_seed(0)
    noise, t = torch.randn(2, 8, 28, generator=g), torch.rand(2, generator=g)
    losses = []
    for _ in range(200):
        loss, _ = policy.compute_loss(batch, noise=noise, t=t, generator=torch.Generator().manual_seed(1))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])


def test_dp_with_rectified_flow_trains_and_samples(dataset):
    cfg = dataclasses.replace(get_preset("debug-dp").model, objective="flow")
    src = open_dataset(dataset)
    batch = torch.utils.data.default_collate(
        [ChunkDataset(src, [1], 8, image_size=(32, 32), obs_horizon=2)[i] for i in (0, 4)]
    )
    policy = make_policy(build_network(cfg), compute_stats(src), num_steps=3, time_sampling="logit_normal")
    loss, _ = policy.compute_loss(batch)
    loss.backward()
    assert torch.isfinite(loss) and policy.predict_action_chunk(batch).shape == (2, 8, 28)


def test_ddim_schedule_is_dps():
    a = cosine_alphas_cumprod(100)
    assert a.shape == (100,) and bool((a[1:] < a[:-1]).all()) and 0.99 < a[0] < 1 and a[-1] < 1e-3
    assert ddim_timesteps(100, 10) == [90, 80, 70, 60, 50, 40, 30, 20, 10, 0]
    with pytest.raises(ValueError, match="time_sampling must be 'uniform'"):
        DiffusionPolicy(
            build_network(get_preset("debug-dp").model), _identity(), time_sampling="logit_normal"
        )


def test_ddim_with_the_true_noise_lands_on_the_clean_sample():
    # An oracle for the noise (what a perfect network predicts) makes every clean-sample estimate exact,
    # so DDIM must end on x0 for any number of steps: this pins the update and the final alpha of 1.
    a = cosine_alphas_cumprod(100)
    x0, noise = torch.rand(2, 8, 3) * 2 - 1, torch.randn(2, 8, 3)
    x_k = add_noise(x0, noise, a[torch.tensor([37, 37])])
    assert torch.allclose((x_k - a[37].sqrt() * x0) / (1 - a[37]).sqrt(), noise, atol=1e-5)
    oracle = lambda x, k: (x - a[k].sqrt() * x0) / (1 - a[k]).sqrt()  # noqa: E731
    for steps in (1, 10, 100):
        assert torch.allclose(ddim_sample(oracle, noise, a, steps, clip=True), x0, atol=1e-4)


def _identity():
    from helpers import identity_stats

    return identity_stats()


# ---- checkpoint, runtime, server, eval -----------------------------------------------------------------
@pytest.fixture(scope="module")
def sim_demos(tmp_path_factory) -> Path:
    import deco.sim  # noqa: F401

    demos = tmp_path_factory.mktemp("sim") / "demos"
    args = ["sim", "record", "--task", "lid_press", "--episodes", "2", "--out", str(demos)]
    assert main([*args, "--image-size", "48", "64"]) == 0
    return demos


@pytest.mark.parametrize("name", BASELINES)
def test_checkpoint_serve_and_eval_round_trip(sim_demos, tmp_path, name):
    from deco.serve.client import PolicyClient
    from deco.serve.server import PolicyServer

    run, report = tmp_path / "run", tmp_path / "eval"
    train = ["train", "--preset", name, "--data", str(sim_demos), "--out", str(run), "--steps", "2"]
    assert main([*train, "--batch-size", "2", "--num-workers", "0", "--no-progress", "--device", "cpu"]) == 0
    (ckpt,) = sorted((run / "checkpoints").glob("step_*"))
    # checkpoint: the same format, the right policy class, the saved weights
    cls = ACTPolicy if name == "debug-act" else DiffusionPolicy
    policy = load_policy(ckpt)
    assert type(policy) is cls and policy.cfg == get_preset(name).model
    assert json.loads((ckpt / "config.json").read_text())["model"]["policy"] == policy.cfg.policy
    assert (ckpt / "normalization.json").is_file()
    # runtime and server: the served chunk is the local one
    obs = make_obs(0, tactile=policy.cfg.uses_tactile, hw=(48, 64))
    state = policy.normalizer.stats[OBS_STATE]  # a state inside the demos' range
    obs[OBS_STATE] = ((np.array(state["min"]) + np.array(state["max"])) / 2).astype(np.float32)
    obs["task_index"] = 1
    local = PolicyRuntime.from_checkpoint(ckpt, seed=0)
    want = local.predict_action_chunk(obs)
    assert want.shape == (8, 28) and np.isfinite(want).all()
    if name == "debug-act":  # ACT's temporal ensembling is the runtime's default for its checkpoints
        assert (local.temporal_ensemble_coeff, local.n_action_steps) == (0.01, 1)
    served = PolicyServer(PolicyRuntime.from_checkpoint(ckpt, seed=0), port=0)
    with served.run_in_thread() as server, PolicyClient("127.0.0.1", server.port) as client:
        assert client.metadata["policy"] == policy.cfg.policy
        np.testing.assert_allclose(client.infer(obs)["actions"], want, atol=1e-5)
    # eval: the trained policy runs every step of an episode
    args = ["eval", "--checkpoint", str(ckpt), "--task", "lid_press", "--episodes", "1", "--max-steps", "2"]
    assert main([*args, "--n-videos", "0", "--out", str(report)]) == 0
    (episode,) = json.loads((report / "eval_info.json").read_text())["episodes"]
    assert ran_to_its_end(episode, 2), episode
    # the sampler's steps can be overridden where there is a sampler (DP's DDIM), and ACT says it has none
    override = [
        *args,
        "--n-videos",
        "0",
        "--out",
        str(report),
        "--sampling-steps",
        "3",
        "--n-action-steps",
        "2",
    ]
    if name == "debug-act":
        with pytest.raises(ValueError, match="one pass"):
            load_policy(ckpt, num_steps=3)
        with pytest.raises(SystemExit, match="one pass"):
            main(override)
    else:
        assert load_policy(ckpt, num_steps=3).num_steps == 3
        assert main(override) == 0
        info = json.loads((report / "eval_info.json").read_text())
        assert (info["sampling_steps"], info["n_action_steps"], info["noise_seed"]) == (3, 2, 0)


@pytest.mark.parametrize("name", ["debug-dp", "debug-act"])
def test_baselines_bound_the_sampler_steps_like_deco(name):
    """A checkpoint's num_steps sets the cost of every request: baselines refuse 10**7 as DECO does."""
    from helpers import identity_stats

    model = build_network(get_preset(name).model)
    with pytest.raises(ValueError, match="num_steps must be an integer"):
        make_policy(model, identity_stats(), num_steps=10**7)


def test_dp_takes_at_most_its_training_timesteps_as_ddim_steps():
    from helpers import identity_stats

    cfg = dataclasses.replace(get_preset("debug-dp").model, num_train_timesteps=20)
    assert make_policy(build_network(cfg), identity_stats(), num_steps=20).num_steps == 20
    with pytest.raises(ValueError, match="at most the 20 training timesteps"):
        make_policy(build_network(cfg), identity_stats(), num_steps=21)
