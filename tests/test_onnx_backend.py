"""The inference backends other than eager torch: `deco export --format onnx`, OnnxPolicy (ONNX Runtime),
OpenVinoPolicy, the torch-compile sampler and PolicyRuntime(backend=...)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from deco.backends import MissingBackendError
from deco.backends.onnx_export import ENCODE_FILE, SPEC_FILE, VELOCITY_FILE
from deco.backends.openvino_policy import OpenVinoPolicy
from deco.backends.ort import OnnxPolicy, exported_folder, import_onnxruntime
from deco.checkpoint import read_checkpoint_config, save_adapter, save_checkpoint
from deco.cli import main
from deco.config import get_preset
from deco.constants import OBS_STATE, TASK_INDEX, image_key, tactile_key
from deco.model.deco import DECO
from deco.observation import observation_features
from deco.policy import DecoPolicy
from deco.runtime import PolicyRuntime
from helpers import identity_stats, ran_to_its_end, varied_stats, wake

TOLERANCE = 1e-4  # max abs action difference to eager fp32 PyTorch for the same noise
# Each exported runtime, as a class and options: both fp32, so both held to TOLERANCE.
RUNTIMES = {"onnxruntime": (OnnxPolicy, {}), "openvino": (OpenVinoPolicy, {"precision": "fp32"})}
DATA = {"cameras": ["left", "right"], "tactile_sensors": ["left", "right"], "fps": 30}


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, tuple[Path, Path | None]]:
    """debug: a checkpoint; debug-p: an adapter trained on that checkpoint. Both random, both saved."""
    root = tmp_path_factory.mktemp("onnx")
    torch.manual_seed(0)
    base = save_checkpoint(
        root / "debug",
        wake(DECO(get_preset("debug").model), 0),
        stats=varied_stats(),
        preset="debug",
        data=DATA,
        train={"num_steps": 5, "schedule": "shifted"},
    )
    torch.manual_seed(1)
    plugin = DECO(get_preset("debug-p").model)
    from safetensors.torch import load_file

    plugin.load_state_dict(load_file(str(base / "model.safetensors")), strict=False)
    wake(plugin, 1)
    base_hash = read_checkpoint_config(base)["weights_sha256"]
    adapter = save_adapter(
        root / "adapter", plugin, base_path=base, base_hash=base_hash, stats=varied_stats()
    )
    return {"debug": (base, None), "debug-p": (base, adapter)}


@pytest.fixture(scope="module")
def exports(checkpoints, tmp_path_factory) -> dict[str, Path]:
    """Both checkpoints exported through the real `deco export` entry point."""
    root = tmp_path_factory.mktemp("exports")
    out = {}
    for name, (ckpt, adapter) in checkpoints.items():
        argv = ["export", str(ckpt)] + (["--adapter", str(adapter)] if adapter else [])
        assert main(argv + ["--format", "onnx", str(root / name)]) == 0
        out[name] = root / name
    return out


def _batch(policy: DecoPolicy, b: int, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    h, w = policy.cfg.image_size
    batch = {
        image_key(c): torch.randint(0, 256, (b, 3, h, w), generator=g, dtype=torch.uint8)
        for c in policy.cameras
    }
    batch[OBS_STATE] = torch.randn(b, policy.cfg.state_dim, generator=g)
    batch[TASK_INDEX] = torch.randint(0, policy.cfg.num_tasks, (b,), generator=g)
    for s in policy.tactile_sensors:
        if policy.cfg.tactile == "images":
            th, tw = policy.cfg.tactile_image_size
            batch[tactile_key(s)] = torch.randint(0, 256, (b, 3, th, tw), generator=g, dtype=torch.uint8)
        else:
            batch[tactile_key(s)] = torch.rand(b, 1062, generator=g) * 4095
    return batch


def test_cli_export_writes_the_graphs_and_their_description(exports, checkpoints):
    for name, folder in exports.items():
        assert {p.name for p in folder.iterdir()} == {ENCODE_FILE, VELOCITY_FILE, SPEC_FILE}
        spec = json.loads((folder / SPEC_FILE).read_text())
        ckpt, adapter = checkpoints[name]
        torch_policy = DecoPolicy.from_checkpoint(ckpt, adapter=adapter)
        features = observation_features(torch_policy)
        assert [i["name"] for i in spec["encode"]["inputs"]] == list(features)
        assert spec["checkpoint_config"]["weights_sha256"] == read_checkpoint_config(ckpt)["weights_sha256"]
        assert spec["checkpoint_config"]["model"]["adapter_rank"] == torch_policy.cfg.adapter_rank
        assert spec["schedule"] == torch_policy.schedule().tolist()
        assert spec["stats"] == torch_policy.normalizer.stats
        n_cross = sum(2 * len(blk.cross) for blk in torch_policy.model.blocks)
        assert [o["name"] for o in spec["encode"]["outputs"]][:2] == ["img", "cond"]
        assert len(spec["encode"]["outputs"]) == 2 + n_cross
        assert [i["name"] for i in spec["velocity"]["inputs"]][-2:] == ["x_t", "t"]
    assert "tac" in json.dumps(json.loads((exports["debug-p"] / SPEC_FILE).read_text())["encode"]["outputs"])


@pytest.mark.parametrize("runtime", sorted(RUNTIMES))
@pytest.mark.parametrize("name", ["debug", "debug-p"])
def test_exported_actions_match_torch_for_the_same_noise(name, runtime, exports, checkpoints):
    ckpt, adapter = checkpoints[name]
    torch_policy = DecoPolicy.from_checkpoint(ckpt, adapter=adapter)
    cls, options = RUNTIMES[runtime]
    ort_policy = cls(exports[name], threads=1, **options)
    assert ort_policy.cfg == torch_policy.cfg
    for b in (1, 3):  # the batch axis is dynamic: neither is the batch the graphs were traced with
        batch = _batch(torch_policy, b, seed=b)
        noise = torch.randn(b, torch_policy.cfg.chunk_size, torch_policy.cfg.action_dim)
        with torch.inference_mode():
            want = torch_policy.predict_action_chunk(batch, noise=noise).numpy()
        got = ort_policy.predict_action_chunk(batch, noise=noise).numpy()
        assert got.shape == want.shape == (b, torch_policy.cfg.chunk_size, torch_policy.cfg.action_dim)
        assert np.abs(got - want).max() < TOLERANCE
        # the network moved the chunk away from the de-normalised noise: the comparison is not vacuous
        noise_only = torch_policy.normalizer.unnormalize_action(noise).numpy()
        assert np.abs(want - noise_only).max() > 0.1
    if adapter is not None:  # the adapter and the tactile inputs reach the exported graphs
        batch = _batch(torch_policy, 2, seed=7)
        noise = torch.randn(2, torch_policy.cfg.chunk_size, torch_policy.cfg.action_dim)
        touched = dict(batch, **{tactile_key(s): torch.zeros(2, 1062) for s in torch_policy.tactile_sensors})
        a = ort_policy.predict_action_chunk(batch, noise=noise)
        assert (a - ort_policy.predict_action_chunk(touched, noise=noise)).abs().max() > 1e-3


@pytest.mark.parametrize("variant", ["debug-cs", "debug-permuted", "tactile-images"])
def test_every_tactile_pathway_exports_with_a_dynamic_batch(variant, tmp_path):
    from deco.backends.onnx_export import export_policy

    cfg = (
        dataclasses.replace(get_preset("debug").model, tactile="images", tactile_image_size=(64, 96))
        if variant == "tactile-images"
        else get_preset(variant).model
    )
    torch.manual_seed(0)
    torch_policy = DecoPolicy(wake(DECO(cfg), 0), varied_stats()).eval()
    ort_policy = OnnxPolicy(export_policy(torch_policy, tmp_path / variant), threads=1)
    for b in (1, 3):  # traced at batch 2
        batch = _batch(torch_policy, b, seed=b)
        noise = torch.randn(b, cfg.chunk_size, cfg.action_dim)
        with torch.inference_mode():
            want = torch_policy.predict_action_chunk(batch, noise=noise)
        assert (ort_policy.predict_action_chunk(batch, noise=noise) - want).abs().max() < TOLERANCE


def test_runtime_onnxruntime_backend_exports_once_and_matches_torch(checkpoints):
    ckpt, _ = checkpoints["debug"]
    obs = {
        image_key("left"): np.random.default_rng(0).integers(0, 256, (48, 80, 3), dtype=np.uint8),
        image_key("right"): np.random.default_rng(1).integers(0, 256, (48, 80, 3), dtype=np.uint8),
        OBS_STATE: np.random.default_rng(2).standard_normal(28).astype(np.float32),
        TASK_INDEX: 1,
    }
    torch_rt = PolicyRuntime.from_checkpoint(ckpt, seed=3)
    ort_rt = PolicyRuntime.from_checkpoint(ckpt, seed=3, backend="onnxruntime")
    assert isinstance(ort_rt.net, OnnxPolicy)
    assert ort_rt.metadata == torch_rt.metadata
    for _ in range(2):  # the seeded streams draw the same noise on both backends
        diff = np.abs(ort_rt.predict_action_chunk(obs) - torch_rt.predict_action_chunk(obs)).max()
        assert diff < TOLERANCE
    # the export went into the cache, and the next load finds it there
    folder = ort_rt.net.folder
    assert (folder / SPEC_FILE).is_file()
    mtime = (folder / ENCODE_FILE).stat().st_mtime_ns
    assert exported_folder(ckpt) == folder
    assert (folder / ENCODE_FILE).stat().st_mtime_ns == mtime
    # an exported folder loads as it is; an adapter on top of one is refused
    assert exported_folder(folder) == folder
    with pytest.raises(ValueError, match="is an ONNX export"):
        exported_folder(folder, adapter=checkpoints["debug-p"][1])


# The bf16 half of the test below, in a process of its own: OpenVINO runs one precision per process
# (deco.backends.openvino_policy), and this one already runs fp32. argv: checkpoint, adapter; stdin: the
# observation as JSON; stdout: the action chunk as JSON.
BF16_CHILD = """
import json, sys
import numpy as np
from deco.backends.openvino_policy import OpenVinoPolicy
from deco.runtime import PolicyRuntime
obs = {k: np.asarray(v, dtype=np.uint8 if k.startswith("observation.images") else None) if isinstance(v, list)
       else v for k, v in json.loads(sys.stdin.read()).items()}
rt = PolicyRuntime.from_checkpoint(sys.argv[1], adapter=sys.argv[2], seed=4, backend="openvino-bf16")
assert isinstance(rt.net, OpenVinoPolicy) and rt.net.precision == "bf16"
print(json.dumps(rt.predict_action_chunk(obs).tolist()))
"""


def test_openvino_backends_run_the_export_in_fp32_and_in_bf16(checkpoints):
    import subprocess

    ckpt, adapter = checkpoints["debug-p"]
    torch_rt = PolicyRuntime.from_checkpoint(ckpt, adapter=adapter, seed=4)
    obs = {
        image_key("left"): np.random.default_rng(0).integers(0, 256, (48, 80, 3), dtype=np.uint8),
        image_key("right"): np.random.default_rng(1).integers(0, 256, (48, 80, 3), dtype=np.uint8),
        OBS_STATE: np.random.default_rng(2).standard_normal(28).astype(np.float32),
        TASK_INDEX: 1,
        **{tactile_key(s): np.random.default_rng(3).uniform(0, 4095, 1062) for s in ("left", "right")},
    }
    want = torch_rt.predict_action_chunk(obs)
    moved = np.abs(want - torch_rt.net.normalizer.unnormalize_action(torch.zeros(1, 1)).numpy()).max()
    rt = PolicyRuntime.from_checkpoint(ckpt, adapter=adapter, seed=4, backend="openvino")
    assert isinstance(rt.net, OpenVinoPolicy) and rt.net.precision == "fp32"
    assert rt.metadata == torch_rt.metadata
    assert np.abs(rt.predict_action_chunk(obs) - want).max() < TOLERANCE
    # This process runs OpenVINO in fp32 now: bf16 here is refused, saying why and where to run it.
    with pytest.raises(
        RuntimeError, match="already runs OpenVINO in fp32; OpenVINO in bf16 must run in another"
    ):
        PolicyRuntime.from_checkpoint(ckpt, adapter=adapter, seed=4, backend="openvino-bf16")
    # bf16 (or f32 where the CPU has no bf16) in its own process: close to torch, far from a wrong network.
    wire = json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in obs.items()})
    child = subprocess.run(
        [sys.executable, "-c", BF16_CHILD, str(ckpt), str(adapter)],
        input=wire,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == 0, child.stderr[-3000:]
    diff = np.abs(np.asarray(json.loads(child.stdout.strip().splitlines()[-1])) - want).max()
    assert diff < 0.1 * moved, (diff, moved)
    with pytest.raises(ValueError, match="unknown OpenVINO precision 'int8'"):
        OpenVinoPolicy(exported_folder(ckpt), precision="int8")


def test_without_openvino_its_backend_says_how_to_install(checkpoints, monkeypatch):
    ckpt, _ = checkpoints["debug"]
    monkeypatch.setitem(sys.modules, "openvino", None)
    for backend in ("openvino", "openvino-bf16"):
        with pytest.raises(MissingBackendError, match=r"pip install openvino .*deco-policy\[openvino\]"):
            PolicyRuntime.from_checkpoint(ckpt, backend=backend)


def test_an_unknown_backend_is_a_clear_error(checkpoints, exports, capsys):
    ckpt, _ = checkpoints["debug"]
    with pytest.raises(
        ValueError, match="unknown inference backend 'tensorrt'; choose one of torch, onnxruntime"
    ):
        PolicyRuntime.from_checkpoint(ckpt, backend="tensorrt")
    with pytest.raises(ValueError, match="runs on the CPU"):
        PolicyRuntime.from_checkpoint(ckpt, backend="onnxruntime", device="cuda")
    with pytest.raises(ValueError, match="is an ONNX export .* backend 'onnxruntime'"):
        PolicyRuntime.from_checkpoint(exports["debug"])  # the torch backend
    with pytest.raises(SystemExit) as exit_info:
        main(["serve", str(ckpt), "--backend", "tensorrt"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'tensorrt'" in capsys.readouterr().err


def test_without_onnxruntime_torch_works_and_the_backend_says_how_to_install(checkpoints, monkeypatch):
    ckpt, _ = checkpoints["debug"]
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # what `import onnxruntime` sees without it
    with pytest.raises(MissingBackendError, match=r"pip install onnxruntime"):
        import_onnxruntime()
    with pytest.raises(MissingBackendError, match=r"pip install onnxruntime"):
        PolicyRuntime.from_checkpoint(ckpt, backend="onnxruntime")
    rt = PolicyRuntime.from_checkpoint(ckpt)  # the torch backend never imports it
    assert isinstance(rt.net, DecoPolicy)


def test_the_export_refuses_inputs_it_was_not_made_for(exports, checkpoints):
    policy = OnnxPolicy(exports["debug"], threads=1)
    batch = _batch(DecoPolicy.from_checkpoint(checkpoints["debug"][0]), 1, seed=0)
    with pytest.raises(KeyError, match="batch has no 'observation.state'"):
        policy.predict_action_chunk({k: v for k, v in batch.items() if k != OBS_STATE})
    with pytest.raises(
        ValueError, match=r"observation.images.left: expected \[B, 3, 64, 64\], got \[1, 3, 32, 64\]"
    ):
        policy.predict_action_chunk(dict(batch, **{image_key("left"): batch[image_key("left")][:, :, :32]}))
    with pytest.raises(ValueError, match="expected uint8 images"):
        policy.predict_action_chunk(dict(batch, **{image_key("left"): batch[image_key("left")].float()}))


def test_the_export_never_replaces_a_folder_that_is_not_an_export(checkpoints, capsys):
    ckpt, _ = checkpoints["debug"]
    before = sorted(p.name for p in ckpt.iterdir())
    assert main(["export", str(ckpt), "--format", "onnx", str(ckpt)]) == 2
    assert "is not an ONNX export" in capsys.readouterr().err
    assert sorted(p.name for p in ckpt.iterdir()) == before


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
def test_eval_runs_a_checkpoint_on_an_exported_backend(backend, checkpoints, tmp_path):
    import deco.sim  # noqa: F401  (MuJoCo, as `deco eval` needs it)

    ckpt, _ = checkpoints["debug"]
    args = ["eval", "--checkpoint", str(ckpt), "--task", "lid_press", "--episodes", "1", "--max-steps", "3"]
    assert main([*args, "--n-videos", "0", "--out", str(tmp_path), "--backend", backend]) == 0
    info = json.loads((tmp_path / "eval_info.json").read_text())
    assert info["backend"] == backend
    (episode,) = info["episodes"]
    assert ran_to_its_end(episode, 3)


@pytest.mark.filterwarnings("ignore:connect\\(\\) must be used as a context manager:DeprecationWarning")
def test_server_on_onnxruntime_answers_the_torch_policys_actions(exports, checkpoints):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from deco.serve.server import PolicyServer

    ckpt, _ = checkpoints["debug"]
    obs = [
        {
            image_key("left"): np.random.default_rng(i).integers(0, 256, (48, 80, 3), dtype=np.uint8),
            image_key("right"): np.random.default_rng(i + 10).integers(0, 256, (48, 80, 3), dtype=np.uint8),
            OBS_STATE: np.random.default_rng(i + 20).standard_normal(28).astype(np.float32),
            TASK_INDEX: i % 2,
        }
        for i in range(2)
    ]
    local = PolicyRuntime.from_checkpoint(ckpt, seed=5)
    want = [local.predict_action_chunk(o) for o in obs]
    runtime = PolicyRuntime.from_checkpoint(exports["debug"], seed=5, backend="onnxruntime")
    with PolicyServer(runtime, port=0).run_in_thread() as running:
        client = WebsocketClientPolicy(host="127.0.0.1", port=running.port)
        assert (
            client.get_server_metadata()["checkpoint_sha256"]
            == read_checkpoint_config(ckpt)["weights_sha256"]
        )
        for o, w in zip(obs, want):
            assert np.abs(client.infer(o)["actions"] - w).max() < TOLERANCE
        client._ws.close()


def test_a_damaged_export_description_is_refused_with_what_is_wrong(exports, tmp_path):
    import shutil

    from deco.checkpoint import CheckpointError

    folder = shutil.copytree(exports["debug"], tmp_path / "copy")
    spec = json.loads((folder / SPEC_FILE).read_text())
    (folder / SPEC_FILE).write_text(json.dumps({**spec, "num_steps": "5"}))
    with pytest.raises(CheckpointError, match="'num_steps' must be int, got str"):
        OnnxPolicy(folder)
    (folder / SPEC_FILE).write_text(json.dumps({**spec, "version": 99}))
    with pytest.raises(CheckpointError, match="not a deco ONNX export of version 1"):
        OnnxPolicy(folder)
    (folder / SPEC_FILE).write_text(json.dumps(spec))
    (folder / VELOCITY_FILE).unlink()
    with pytest.raises(CheckpointError, match="no velocity.onnx"):
        OnnxPolicy(folder)


def test_torch_compile_backend_is_compiled_at_load_and_matches_eager(checkpoints):
    from torch._dynamo.utils import counters

    from deco.backends.compiled import compile_sampler
    from deco.baselines.policies import build_network, make_policy

    ckpt, adapter = checkpoints["debug-p"]
    eager = DecoPolicy.from_checkpoint(ckpt, adapter=adapter)
    runtime = PolicyRuntime.from_checkpoint(ckpt, adapter, backend="torch-compile")
    net = runtime.net
    assert isinstance(net, DecoPolicy) and net.compiled_sampler is not None
    graphs = counters["stats"]["unique_graphs"]
    assert graphs >= 1  # the load compiled the sampler
    batch = _batch(eager, 1, seed=3)
    noise = torch.randn(1, eager.cfg.chunk_size, eager.cfg.action_dim)
    with torch.inference_mode():
        want = eager.predict_action_chunk(batch, noise=noise)
    got = torch.from_numpy(runtime.predict_batch([batch], noise))
    assert counters["stats"]["unique_graphs"] == graphs  # the first real chunk paid no compilation
    assert (got - want).abs().max() < TOLERANCE
    assert (want - eager.normalizer.unnormalize_action(noise)).abs().max() > 0.1  # not vacuous
    touched = dict(batch, **{tactile_key(s): torch.zeros(1, 1062) for s in eager.tactile_sensors})
    assert (got - torch.from_numpy(runtime.predict_batch([touched], noise))).abs().max() > 1e-3
    dp = make_policy(build_network(get_preset("debug-dp").model), identity_stats())
    with pytest.raises(ValueError, match="torch backend"):
        compile_sampler(dp)


def test_relative_actions_export_and_match_torch(tmp_path):
    """action_frame="state": the exported policy adds the observed state back as DecoPolicy does."""
    from deco.constants import ACTION_RELATIVE

    stats = varied_stats()
    stats[ACTION_RELATIVE] = {**stats["action"], "horizon": get_preset("debug-rel").model.chunk_size}
    torch.manual_seed(2)
    ckpt = save_checkpoint(
        tmp_path / "rel",
        wake(DECO(get_preset("debug-rel").model), 2),
        stats=stats,
        preset="debug-rel",
        data=DATA,
        train={"num_steps": 5, "schedule": "shifted"},
    )
    assert main(["export", str(ckpt), "--format", "onnx", str(tmp_path / "export")]) == 0
    torch_policy = DecoPolicy.from_checkpoint(ckpt)
    ort_policy = OnnxPolicy(tmp_path / "export", threads=1)
    assert ort_policy.cfg.action_frame == "state"
    batch = _batch(torch_policy, 2, seed=3)
    noise = torch.randn(2, torch_policy.cfg.chunk_size, torch_policy.cfg.action_dim)
    with torch.inference_mode():
        want = torch_policy.predict_action_chunk(batch, noise=noise)
    got = ort_policy.predict_action_chunk(batch, noise=noise)
    assert (got - want).abs().max() < TOLERANCE
    # the chunk is the network's (de-normalised) relative actions plus the state the batch observed
    norm = ort_policy.normalizer
    relative = ort_policy.sample_chunk(batch, noise=noise) * norm.action_scale + norm.action_loc
    torch.testing.assert_close(got - batch[OBS_STATE][:, None], relative)
    assert batch[OBS_STATE].abs().max() > 0.5  # and that state is not nothing
