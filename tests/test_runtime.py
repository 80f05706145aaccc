from pathlib import Path

import numpy as np
import pytest
import torch

from deco.checkpoint import read_checkpoint_config, save_adapter, save_checkpoint
from deco.config import get_preset
from deco.constants import OBS_STATE, TASK_INDEX, image_key, tactile_key
from deco.data.transforms import letterbox, resize
from deco.model.deco import DECO
from deco.policy import DecoPolicy
from deco.runtime import (
    RANGE_TOLERANCE,
    ObservationError,
    PolicyRuntime,
    TemporalEnsembler,
    select_actions,
    state_bounds,
)
from helpers import varied_stats, wake

DATA = {"cameras": ["left", "right"], "tactile_sensors": ["left", "right"], "fps": 30, "resize": "letterbox"}
CAMERA_HW = (48, 80)  # a camera size unlike the model's 64x64, so fitting matters


def make_checkpoint(path: Path, *, resize_mode: str = "letterbox", seed: int = 0) -> Path:
    torch.manual_seed(seed)
    model = wake(DECO(get_preset("debug").model), seed)
    return save_checkpoint(
        path,
        model,
        stats=varied_stats(),
        preset="debug",
        data={**DATA, "resize": resize_mode},
        train={"num_steps": 5, "schedule": "shifted"},
    )


def make_adapter(base: Path, path: Path) -> Path:
    torch.manual_seed(1)
    plugin = DECO(get_preset("debug-p").model)
    plugin.load_state_dict(_base_weights(base), strict=False)
    wake(plugin, 1)
    base_hash = read_checkpoint_config(base)["weights_sha256"]
    return save_adapter(path, plugin, base_path=base, base_hash=base_hash, stats=varied_stats())


def _base_weights(base: Path) -> dict:
    from safetensors.torch import load_file

    return load_file(str(base / "model.safetensors"))


def make_obs(seed: int = 0, *, tactile: bool = False, hw: tuple[int, int] = CAMERA_HW) -> dict:
    g = np.random.default_rng(seed)
    obs = {
        image_key("left"): g.integers(0, 256, (*hw, 3), dtype=np.uint8),
        image_key("right"): g.integers(0, 256, (*hw, 3), dtype=np.uint8),
        OBS_STATE: g.standard_normal(28).astype(np.float32),
        TASK_INDEX: int(g.integers(0, 2)),
    }
    if tactile:
        for s in ("left", "right"):
            obs[tactile_key(s)] = g.integers(0, 4096, 1062).astype(np.uint16)
    return obs


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory) -> Path:
    return make_checkpoint(tmp_path_factory.mktemp("runtime") / "ckpt")


def _training_batch(obs: dict, fit, size=(64, 64)) -> dict:
    """The batch the training pipeline builds for this frame (ChunkDataset: fitted HWC -> CHW uint8)."""
    batch = {
        k: torch.from_numpy(np.array(fit(v, size))).permute(2, 0, 1)[None]
        for k, v in obs.items()
        if k.startswith("observation.images.")
    }
    batch[OBS_STATE] = torch.from_numpy(obs[OBS_STATE])[None]
    batch[TASK_INDEX] = torch.tensor([obs[TASK_INDEX]])
    for k, v in obs.items():
        if k.startswith("observation.tactile."):
            batch[k] = torch.from_numpy(v.astype(np.float32))[None]
    return batch


@pytest.mark.parametrize("mode,fit", [("letterbox", letterbox), ("resize", resize)])
def test_chunk_equals_the_network_on_the_training_preprocessing(tmp_path, mode, fit):
    path = make_checkpoint(tmp_path / "ckpt", resize_mode=mode)
    policy = PolicyRuntime.from_checkpoint(path)
    obs = make_obs()
    noise = torch.randn(8, 28, generator=torch.Generator().manual_seed(5))
    chunk = policy.predict_action_chunk(obs, noise=noise)
    assert chunk.shape == (8, 28) and chunk.dtype == np.float32

    net = DecoPolicy.from_checkpoint(path)
    with torch.no_grad():
        want = net.predict_action_chunk(_training_batch(obs, fit), noise=noise[None])[0].numpy()
    np.testing.assert_allclose(chunk, want, rtol=0, atol=1e-5)
    # the other fitting gives other actions: the checkpoint's mode is really what ran
    other = resize if fit is letterbox else letterbox
    with torch.no_grad():
        wrong = net.predict_action_chunk(_training_batch(obs, other), noise=noise[None])[0].numpy()
    assert np.abs(chunk - wrong).max() > 1e-3


def test_actions_depend_on_every_input(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt)
    obs = make_obs()
    noise = torch.zeros(8, 28)
    base = policy.predict_action_chunk(obs, noise=noise)
    for key, value in [
        (image_key("right"), 255 - obs[image_key("right")]),
        (OBS_STATE, obs[OBS_STATE] + 1),
        (TASK_INDEX, 1 - obs[TASK_INDEX]),
    ]:
        assert np.abs(policy.predict_action_chunk({**obs, key: value}, noise=noise) - base).max() > 1e-4, key


def test_clamp_state_holds_the_state_to_the_datasets_range(ckpt, tmp_path):
    stats = varied_stats()
    lo = np.array(stats[OBS_STATE]["mean"], np.float32) - 1
    stats[OBS_STATE].update(min=lo.tolist(), max=(lo + 2).tolist())
    torch.manual_seed(0)
    model = wake(DECO(get_preset("debug").model), 0)
    path = save_checkpoint(tmp_path / "ckpt", model, stats=stats, preset="debug", data=DATA)
    clamped = PolicyRuntime.from_checkpoint(path, clamp_state=True)
    free = PolicyRuntime.from_checkpoint(path)
    noise = torch.zeros(8, 28)
    inside = {**make_obs(), OBS_STATE: lo + 1}
    beyond = {**inside, OBS_STATE: inside[OBS_STATE].copy()}
    beyond[OBS_STATE][[3, 26]] = [lo[3] - 5, lo[26] + 9]  # below the minimum and above the maximum
    edge = {**inside, OBS_STATE: inside[OBS_STATE].copy()}
    edge[OBS_STATE][[3, 26]] = [lo[3], lo[26] + 2]
    got = clamped.predict_action_chunk(beyond, noise=noise)
    np.testing.assert_allclose(got, free.predict_action_chunk(edge, noise=noise), rtol=0, atol=1e-6)
    assert np.abs(free.predict_action_chunk(beyond, noise=noise) - got).max() > 1e-3
    # inside the range nothing changes
    np.testing.assert_array_equal(
        clamped.predict_action_chunk(inside, noise=noise), free.predict_action_chunk(inside, noise=noise)
    )
    assert clamped.metadata["clamp_state"] is True and free.metadata["clamp_state"] is False
    with pytest.raises(ValueError, match="min and max"):  # stats with mean and std only
        PolicyRuntime.from_checkpoint(ckpt, clamp_state=True)


def test_a_dimension_that_never_moved_admits_what_contact_does_to_it():
    """The range guard catches units and garbage, not a flat finger bent by contact: a dimension constant
    in the data (every finger at 0) admits 1.3 rad and refuses 10 rad, 1e7 and 1e12."""
    stats = {OBS_STATE: {"min": [0.0] * 3 + [-0.5], "max": [0.0] * 3 + [0.5]}}
    lo, hi = state_bounds(stats, 4, RANGE_TOLERANCE)
    inside = lambda x: bool(np.all((lo <= x) & (x <= hi)))  # noqa: E731
    assert inside(np.array([1.3, -1.3, 0.0, 60.0]))
    assert not any(inside(np.array([v, 0.0, 0.0, 0.0])) for v in (10.0, 1e7, 1e12))
    assert not inside(np.array([0.0, 0.0, 0.0, 200.0]))  # 200 spans of a dimension that moved


def test_noise_scale_multiplies_the_starting_noise(ckpt):
    obs = make_obs()
    full, cold = PolicyRuntime.from_checkpoint(ckpt, seed=3), PolicyRuntime.from_checkpoint(ckpt, seed=3)
    half = PolicyRuntime.from_checkpoint(ckpt, seed=3, noise_scale=0.5)
    zero = PolicyRuntime.from_checkpoint(ckpt, seed=3, noise_scale=0.0)
    noise = full.draw_noise()
    assert torch.count_nonzero(noise) > 0
    torch.testing.assert_close(half.draw_noise(), 0.5 * noise, rtol=0, atol=0)  # the same stream, scaled
    assert torch.count_nonzero(zero.draw_noise()) == 0
    # at 0 every chunk is the chunk of zero noise, however far the stream has moved
    z = full.predict_action_chunk(obs, noise=torch.zeros(8, 28))
    for _ in range(2):
        np.testing.assert_allclose(zero.predict_action_chunk(obs), z, rtol=0, atol=1e-6)
    assert np.abs(cold.predict_action_chunk(obs) - z).max() > 1e-4  # scale 1 samples from the noise
    assert zero.metadata["noise_scale"] == 0.0 and full.metadata["noise_scale"] == 1.0
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="noise_scale"):
            PolicyRuntime.from_checkpoint(ckpt, noise_scale=bad)


def test_plugin_adapter_scales_taxels_like_training(ckpt, tmp_path):
    adapter = make_adapter(ckpt, tmp_path / "adapter")
    policy = PolicyRuntime.from_checkpoint(ckpt, adapter, seed=0)
    assert set(policy.features) >= {tactile_key("left"), tactile_key("right")}
    obs = make_obs(tactile=True)
    noise = torch.randn(8, 28, generator=torch.Generator().manual_seed(2))
    chunk = policy.predict_action_chunk(obs, noise=noise)
    net = DecoPolicy.from_checkpoint(ckpt, adapter=adapter)
    with torch.no_grad():
        want = net.predict_action_chunk(_training_batch(obs, letterbox), noise=noise[None])[0].numpy()
    np.testing.assert_allclose(chunk, want, rtol=0, atol=1e-5)
    touched = {**obs, tactile_key("left"): np.zeros(1062, np.uint16)}
    assert np.abs(policy.predict_action_chunk(touched, noise=noise) - chunk).max() > 1e-4
    meta = policy.metadata
    assert meta["features"][tactile_key("left")] == {"dtype": "float32", "shape": [1062]}
    assert (
        meta["adapter_sha256"] and meta["checkpoint_sha256"] == read_checkpoint_config(ckpt)["weights_sha256"]
    )
    with pytest.raises(ObservationError, match="missing key 'observation.tactile.right'"):
        policy.predict_action_chunk({k: v for k, v in obs.items() if k != tactile_key("right")})


def test_hide_touch_gives_the_network_zero_taxels_and_nothing_else(ckpt, tmp_path):
    adapter = make_adapter(ckpt, tmp_path / "adapter")
    hidden = PolicyRuntime.from_checkpoint(ckpt, adapter, hide_touch=True)
    seeing = PolicyRuntime.from_checkpoint(ckpt, adapter)
    obs = make_obs(tactile=True)
    zeros = {**obs, **{tactile_key(s): np.zeros(1062, np.uint16) for s in ("left", "right")}}
    noise = torch.randn(8, 28, generator=torch.Generator().manual_seed(2))
    chunk = hidden.predict_action_chunk(obs, noise=noise)
    np.testing.assert_array_equal(chunk, seeing.predict_action_chunk(zeros, noise=noise))
    assert np.abs(chunk - seeing.predict_action_chunk(obs, noise=noise)).max() > 1e-4
    assert hidden.metadata["hide_touch"] is True and seeing.metadata["hide_touch"] is False
    assert hidden.session().hide_touch
    with pytest.raises(ObservationError, match="missing key 'observation.tactile.right'"):  # still checked
        hidden.predict_action_chunk({k: v for k, v in obs.items() if k != tactile_key("right")})
    with pytest.raises(ValueError, match="reads no tactile sensor"):
        PolicyRuntime.from_checkpoint(ckpt, hide_touch=True)


def test_seeded_sampling_is_reproducible_and_reset_rewinds(ckpt):
    a, b = PolicyRuntime.from_checkpoint(ckpt, seed=3), PolicyRuntime.from_checkpoint(ckpt, seed=3)
    obs = make_obs()
    first, second = a.predict_action_chunk(obs), a.predict_action_chunk(obs)
    np.testing.assert_array_equal(first, b.predict_action_chunk(obs))
    assert np.abs(first - second).max() > 1e-3  # the stream moves on
    a.reset()
    np.testing.assert_array_equal(a.predict_action_chunk(obs), first)
    other = PolicyRuntime.from_checkpoint(ckpt, seed=4).predict_action_chunk(obs)
    assert np.abs(other - first).max() > 1e-3
    g = torch.Generator().manual_seed(3)
    np.testing.assert_array_equal(
        PolicyRuntime.from_checkpoint(ckpt).predict_action_chunk(obs, generator=g), first
    )


def test_sessions_share_the_network_but_not_the_action_state(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=0)
    s1, s2 = policy.session(), policy.session()
    assert s1.net is policy.net and s2.net is policy.net
    obs = make_obs()
    a = s1.select_action(obs)
    np.testing.assert_array_equal(s2.select_action(obs), a)  # s1's queue and stream did not touch s2's
    assert len(s1._queue) == len(s2._queue) == s1.n_action_steps - 1


def assert_select_actions_match_select_action(policy: PolicyRuntime, steps: int = 7) -> None:
    """select_actions on 3 sessions, the third a step behind the others (so the chunks fall due on other
    steps and the batches differ in size), gives each session's own select_action's actions."""
    together = [policy.session() for _ in range(3)]
    alone = [policy.session() for _ in range(3)]
    obs = [[make_obs(10 * k + t) for t in range(steps)] for k in range(3)]
    for t in range(steps):
        live = [k for k in range(3) if t >= (k == 2)]
        got = select_actions([together[k] for k in live], [obs[k][t - (k == 2)] for k in live])
        for k, action in zip(live, got):
            want = alone[k].select_action(obs[k][t - (k == 2)])
            np.testing.assert_allclose(action, want, rtol=1e-5, atol=1e-5, err_msg=f"session {k}, step {t}")


@pytest.mark.parametrize("queue", [{"n_action_steps": 3}, {"temporal_ensemble_coeff": 0.1}])
def test_select_actions_batches_sessions_as_their_own_select_action(ckpt, queue):
    assert_select_actions_match_select_action(PolicyRuntime.from_checkpoint(ckpt, seed=0, **queue))


def test_select_actions_refuses_what_cannot_share_a_forward(ckpt):
    one, other = PolicyRuntime.from_checkpoint(ckpt, seed=0), PolicyRuntime.from_checkpoint(ckpt, seed=0)
    with pytest.raises(ValueError, match="different networks"):
        select_actions([one, other], [make_obs(0), make_obs(1)])
    with pytest.raises(ValueError, match="2 sessions and 1 observations"):
        select_actions([one, one.session()], [make_obs(0)])
    assert select_actions([], []) == []


@pytest.mark.parametrize("stride", [1, 2])
def test_select_action_replans_every_n_action_steps_with_stride(ckpt, stride):
    n = 3
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=0, n_action_steps=n, action_stride=stride)
    ref = PolicyRuntime.from_checkpoint(ckpt, seed=0)
    obs = [make_obs(i) for i in range(2 * n)]
    got = np.stack([policy.select_action(o) for o in obs])  # [2n, A]
    # chunk 1 comes from obs[0], chunk 2 from obs[n]: the observations in between are not used
    want = np.concatenate(
        [ref.predict_action_chunk(obs[0])[::stride][:n], ref.predict_action_chunk(obs[n])[::stride][:n]]
    )
    np.testing.assert_array_equal(got, want)
    policy.reset()
    ref.reset()
    np.testing.assert_array_equal(policy.select_action(obs[1]), ref.predict_action_chunk(obs[1])[0])


def _act_ensemble(plans: list[np.ndarray], coeff: float) -> list[np.ndarray]:
    """ACT's definition: at step t, average every plan made at s <= t that covers t, oldest weight 1."""
    out = []
    for t in range(len(plans)):
        covering = [plans[s][t - s] for s in range(t + 1) if t - s < len(plans[s])]
        w = np.exp(-coeff * np.arange(len(covering)))
        out.append((w[:, None] * np.stack(covering)).sum(0) / w.sum())
    return out


def test_temporal_ensembler_matches_acts_definition():
    g = np.random.default_rng(0)
    plans = [g.standard_normal((4, 3)) for _ in range(9)]  # more steps than the horizon
    for coeff in (0.3, -0.5):  # negative: the newest prediction weighs most (an average of recent plans)
        ens = TemporalEnsembler(coeff, 4)
        got = [ens.update(p) for p in plans]
        for a, b in zip(got, _act_ensemble(plans, coeff)):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
    ens.reset()
    np.testing.assert_array_equal(ens.update(plans[3]), plans[3][0].astype(np.float32))


def test_select_action_with_temporal_ensembling(ckpt):
    coeff, stride = 0.1, 2
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=0, temporal_ensemble_coeff=coeff, action_stride=stride)
    ref = PolicyRuntime.from_checkpoint(ckpt, seed=0)
    obs = [make_obs(i) for i in range(6)]
    got = [policy.select_action(o) for o in obs]
    plans = [ref.predict_action_chunk(o)[::stride].astype(np.float64) for o in obs]
    for a, b in zip(got, _act_ensemble(plans, coeff)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)


def test_action_queue_settings_are_checked(ckpt):
    assert PolicyRuntime.from_checkpoint(ckpt).n_action_steps == 4  # half of the debug chunk of 8
    with pytest.raises(ValueError, match=r"n_action_steps must be in \[1, 4\]"):
        PolicyRuntime.from_checkpoint(ckpt, n_action_steps=5, action_stride=2)
    with pytest.raises(ValueError, match="must be 1"):
        PolicyRuntime.from_checkpoint(ckpt, n_action_steps=4, temporal_ensemble_coeff=0.1)
    with pytest.raises(ValueError, match="action_stride"):
        PolicyRuntime.from_checkpoint(ckpt, action_stride=0)


BAD = [
    ("missing", lambda o: {k: v for k, v in o.items() if k != OBS_STATE}, "missing key 'observation.state'"),
    ("unexpected", lambda o: {**o, "observation.images.wrist": o[image_key("left")]}, "unexpected key"),
    (
        "short state",
        lambda o: {**o, OBS_STATE: np.zeros(27, np.float32)},
        r"expected shape \[28\], got \[27\]",
    ),
    ("nan", lambda o: {**o, OBS_STATE: np.full(28, np.nan, np.float32)}, "NaN/inf at indices"),
    ("text state", lambda o: {**o, OBS_STATE: np.array(["a"] * 28)}, "numeric dtype"),
    ("float image", lambda o: {**o, image_key("left"): o[image_key("left")] / 255.0}, "uint8"),
    ("chw image", lambda o: {**o, image_key("left"): np.zeros((3, 48, 80), np.uint8)}, "channel-first"),
    ("gray image", lambda o: {**o, image_key("left"): np.zeros((48, 80), np.uint8)}, r"\[H, W, 3\]"),
    ("task range", lambda o: {**o, TASK_INDEX: 2}, r"task_index: expected an integer in \[0, 2\), got 2"),
    ("task float", lambda o: {**o, TASK_INDEX: 1.0}, "task_index: expected an integer, got float"),
    ("task bool", lambda o: {**o, TASK_INDEX: True}, "task_index: expected an integer, got bool"),
]


@pytest.mark.parametrize("name,corrupt,message", BAD, ids=[b[0] for b in BAD])
def test_bad_observations_say_what_was_expected_and_found(ckpt, name, corrupt, message):
    policy = PolicyRuntime.from_checkpoint(ckpt)
    with pytest.raises(ObservationError, match=message):
        policy.predict_action_chunk(corrupt(make_obs()))


def test_every_problem_is_reported_at_once_and_good_variants_pass(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt)
    obs = make_obs()
    bad = {**obs, OBS_STATE: np.zeros(3), TASK_INDEX: -1}
    del bad[image_key("left")]
    with pytest.raises(ObservationError) as info:
        policy.check_observation(bad)
    assert len(info.value.problems) == 3
    # numpy integer scalars, 1-element int arrays, float64 and integer states, lists and any camera size
    policy.check_observation({**obs, TASK_INDEX: np.int64(1)})
    policy.check_observation({**obs, TASK_INDEX: np.array([1])})
    policy.check_observation({**obs, OBS_STATE: obs[OBS_STATE].astype(np.float64).tolist()})
    policy.check_observation({**obs, image_key("left"): np.zeros((480, 640, 3), np.uint8)})
    with pytest.raises(ObservationError, match="expected a dict"):
        policy.check_observation([1, 2])


def test_metadata_describes_the_checkpoint(ckpt):
    meta = PolicyRuntime.from_checkpoint(ckpt, action_stride=2).metadata
    assert meta["checkpoint_sha256"] == read_checkpoint_config(ckpt)["weights_sha256"]
    assert meta["preset"] == "debug" and meta["fps"] == 30 and meta["chunk_size"] == 8
    assert meta["action_shape"] == [8, 28] and meta["cameras"] == ["left", "right"]
    assert meta["features"][image_key("left")] == {
        "dtype": "uint8",
        "shape": [None, None, 3],
        "fitted_to": [64, 64],
    }
    assert meta["features"][TASK_INDEX]["range"] == [0, 2]
    assert meta["n_action_steps"] == 2 and meta["action_stride"] == 2 and meta["resize"] == "letterbox"


def test_policy_module_does_not_import_the_runtime():
    """deco.policy (the network) and deco.runtime (its wrapper) must not import each other."""
    import subprocess
    import sys

    code = "import sys, deco.policy; assert 'deco.runtime' not in sys.modules; assert not hasattr(deco.policy, 'Policy')"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_training_the_same_network_after_serving_it_works(ckpt):
    """Rope2D caches its tables: built under the runtime's inference_mode, they must still be usable in a
    training step of the same network object (no 'Inference tensors cannot be saved for backward')."""
    from helpers import random_batch

    policy = PolicyRuntime.from_checkpoint(ckpt, seed=0)
    policy.predict_action_chunk(make_obs(0))  # first call: builds the RoPE tables under inference_mode
    net = policy.net.train()
    loss, _ = net.compute_loss(random_batch(net.cfg, b=2), generator=torch.Generator().manual_seed(0))
    loss.backward()
    grads = [p.grad for p in net.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads if g is not None)
    assert any(g is not None and g.abs().sum() > 0 for g in grads)
