"""Damaged and untrusted checkpoints (issue 12, items 7-11): every one is refused with a CheckpointError that
names the file, `deco serve` says so in a line instead of a traceback, and loading never reads or fetches
anything but the checkpoint's own files. Also: killed writes leave nothing behind, and a resumed run's RNG
states equal an uninterrupted run's. The damaged files are the corpus under tests/corpus/checkpoints."""

import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from deco.checkpoint import CheckpointError, load_model, load_with_adapter, save_checkpoint, write_json
from deco.cli import main
from deco.policy import MAX_NUM_STEPS, DecoPolicy
from test_runtime import make_adapter, make_checkpoint

CORPUS = Path(__file__).parent / "corpus" / "checkpoints"
MANIFEST = json.loads((CORPUS / "manifest.json").read_text())


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    return make_checkpoint(tmp_path_factory.mktemp("ck") / "base")


@pytest.fixture(scope="module")
def adapter(base, tmp_path_factory) -> Path:
    return make_adapter(base, tmp_path_factory.mktemp("ad") / "adapter")


def copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def edit_json(path: Path, edits: dict) -> None:
    data = json.loads(path.read_text())
    for dotted, value in edits.items():
        *parents, last = dotted.split(".")
        node = data
        for key in parents:
            node = node[key]
        node[last] = value
    path.write_text(json.dumps(data))


def load(ckpt: Path, adapter: Path | None = None) -> DecoPolicy:
    return DecoPolicy.from_checkpoint(ckpt, adapter=adapter)


def assert_serve_refuses(capsys, ckpt: Path, adapter: Path | None = None) -> str:
    args = ["serve", str(ckpt)] + (["--adapter", str(adapter)] if adapter else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("deco serve: cannot load") and "Traceback" not in err, err
    return err


# ---- item 7: damaged files -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MANIFEST["safetensors"])
def test_a_damaged_model_file_is_a_checkpoint_error_naming_it(base, tmp_path, capsys, name):
    ck = copy(base, tmp_path / "ck")
    shutil.copy(CORPUS / f"{name}.safetensors", ck / "model.safetensors")
    with pytest.raises(CheckpointError, match="model.safetensors"):
        load_model(ck)
    assert "model.safetensors" in assert_serve_refuses(capsys, ck)


@pytest.mark.parametrize("name", MANIFEST["safetensors"])
def test_a_damaged_adapter_file_is_a_checkpoint_error_naming_it(base, adapter, tmp_path, capsys, name):
    ad = copy(adapter, tmp_path / "ad")
    shutil.copy(CORPUS / f"{name}.safetensors", ad / "adapter.safetensors")
    with pytest.raises(CheckpointError, match="adapter.safetensors"):
        load_with_adapter(base, ad)
    assert "adapter.safetensors" in assert_serve_refuses(capsys, base, ad)


@pytest.mark.parametrize("file", ["config.json", "normalization.json"])
@pytest.mark.parametrize("name", MANIFEST["json"])
def test_a_damaged_json_file_is_a_checkpoint_error_naming_it(base, tmp_path, capsys, name, file):
    ck = copy(base, tmp_path / "ck")
    shutil.copy(CORPUS / "json" / f"{name}.json", ck / file)
    with pytest.raises(CheckpointError, match=file):
        load_model(ck)
    assert file in assert_serve_refuses(capsys, ck)


@pytest.mark.parametrize("name", MANIFEST["json"])
def test_a_damaged_adapter_config_is_a_checkpoint_error(base, adapter, tmp_path, capsys, name):
    ad = copy(adapter, tmp_path / "ad")
    shutil.copy(CORPUS / "json" / f"{name}.json", ad / "adapter_config.json")
    with pytest.raises(CheckpointError, match="adapter_config.json"):
        load_with_adapter(base, ad)
    assert_serve_refuses(capsys, base, ad)


@pytest.mark.parametrize("name", sorted(MANIFEST["config_refused"]))
def test_config_edits_that_cannot_be_served_are_refused(base, tmp_path, capsys, name):
    ck = copy(base, tmp_path / "ck")
    edit_json(ck / "config.json", MANIFEST["config_refused"][name])
    with pytest.raises(ValueError) as info:  # CheckpointError is a ValueError, as is a bad num_steps
        load(ck)
    assert str(info.value).strip()
    assert_serve_refuses(capsys, ck)


@pytest.mark.parametrize("name", sorted(MANIFEST["adapter_refused"]))
def test_adapter_config_edits_are_refused(base, adapter, tmp_path, capsys, name):
    ad = copy(adapter, tmp_path / "ad")
    edit_json(ad / "adapter_config.json", MANIFEST["adapter_refused"][name])
    with pytest.raises(CheckpointError, match="adapter"):
        load(base, ad)
    assert_serve_refuses(capsys, base, ad)


# ---- item 8: dtypes, hashes, non-finite weights --------------------------------------------------------
def _tensor_edit(kind: str, state: dict) -> None:
    name = next(k for k, v in state.items() if v.dtype == torch.float32 and v.numel() > 1)
    t = state[name]
    if kind == "f16":
        state[name] = t.half()
    elif kind == "f64":
        state[name] = t.double()
    elif kind == "i64":
        state[name] = t.long()
    elif kind == "bool":
        state[name] = t > 0
    elif kind == "nan":
        state[name] = t.clone().view(-1).index_fill_(0, torch.tensor([0]), float("nan")).view(t.shape)
    elif kind == "inf":
        state[name] = t.clone().view(-1).index_fill_(0, torch.tensor([0]), float("inf")).view(t.shape)
    elif kind == "one_value_changed":  # a well-formed file whose bytes differ from what config.json records
        state[name] = t.clone().view(-1).index_fill_(0, torch.tensor([0]), 0.123).view(t.shape)
    elif kind == "missing":
        del state[name]
    elif kind == "extra":
        state["extra.weight"] = torch.zeros(2)
    elif kind == "reshaped":
        state[name] = t.reshape(1, *t.shape)


TENSOR_EDITS = [
    "f16",
    "f64",
    "i64",
    "bool",
    "nan",
    "inf",
    "one_value_changed",
    "missing",
    "extra",
    "reshaped",
]
EXPECT = {
    "f16": "dtype",
    "f64": "dtype",
    "i64": "dtype",
    "bool": "dtype",
    "nan": "NaN/inf",
    "inf": "NaN/inf",
    "one_value_changed": "does not match",
    "missing": "missing keys",
    "extra": "unexpected keys",
    "reshaped": "shape",
}


@pytest.mark.parametrize("kind", TENSOR_EDITS)
def test_model_tensors_of_the_wrong_dtype_or_with_nan_or_altered_are_refused(base, tmp_path, capsys, kind):
    ck = copy(base, tmp_path / "ck")
    state = load_file(str(ck / "model.safetensors"))
    _tensor_edit(kind, state)
    save_file(state, str(ck / "model.safetensors"))
    with pytest.raises(CheckpointError, match=EXPECT[kind]):
        load_model(ck)
    assert_serve_refuses(capsys, ck)


@pytest.mark.parametrize("kind", TENSOR_EDITS)
def test_adapter_tensors_of_the_wrong_dtype_or_with_nan_or_altered_are_refused(base, adapter, tmp_path, kind):
    ad = copy(adapter, tmp_path / "ad")
    state = load_file(str(ad / "adapter.safetensors"))
    _tensor_edit(kind, state)
    save_file(state, str(ad / "adapter.safetensors"))
    with pytest.raises(CheckpointError, match=EXPECT[kind]):
        load_with_adapter(base, ad)


def test_an_intact_checkpoint_and_adapter_still_load(base, adapter):
    assert load(base).num_steps == 5
    assert load(base, adapter).cfg.adapter_rank > 0


# ---- item 9: nothing outside the checkpoint is read or fetched ------------------------------------------
@pytest.mark.parametrize("name", sorted(MANIFEST["config_loads"]))
def test_model_pretrained_in_a_checkpoint_is_never_acted_on(base, tmp_path, monkeypatch, name):
    import torchvision

    def no_fetch(*a, **k):
        raise AssertionError("loading a checkpoint fetched pretrained weights")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", no_fetch)
    monkeypatch.setattr(torchvision.models._api.WeightsEnum, "get_state_dict", no_fetch)
    ck = copy(base, tmp_path / "ck")
    edit_json(ck / "config.json", MANIFEST["config_loads"][name])
    reference = load_model(base)[0].state_dict()
    model = load_model(ck)[0]
    assert all(torch.equal(v, reference[k]) for k, v in model.state_dict().items())


# ---- item 10: num_steps ----------------------------------------------------------------------------------
@pytest.mark.parametrize("steps", [0, -1, MAX_NUM_STEPS + 1, 10**7, 2.5, True, "5"])
def test_num_steps_outside_the_bounds_is_refused(base, steps):
    model, _, stats = load_model(base)
    with pytest.raises(ValueError, match="num_steps must be an integer"):
        DecoPolicy(model, stats, num_steps=steps)


def test_num_steps_within_the_bounds_is_accepted(base):
    model, _, stats = load_model(base)
    assert DecoPolicy(model, stats, num_steps=MAX_NUM_STEPS).num_steps == MAX_NUM_STEPS


# ---- item 11: staging leftovers ---------------------------------------------------------------------------
def test_leftovers_of_killed_writes_are_removed_by_the_next_write(base, tmp_path):
    model = load_model(base)[0]
    final = tmp_path / "step_0000002"
    stale_dir = tmp_path / ".step_0000002.k1ll3d.tmp"
    (stale_dir / "sub").mkdir(parents=True)
    (stale_dir / "model.safetensors").write_bytes(b"\x00" * 100)
    stale_file = tmp_path / ".latest.json.abc123.tmp"
    stale_file.write_text("{")
    other = tmp_path / ".step_0000004.k1ll3d.tmp"  # another path's staging: not this write's business
    other.mkdir()
    save_checkpoint(final, model, stats={})
    write_json(tmp_path / "latest.json", {"step": 2})
    assert not stale_dir.exists() and not stale_file.exists() and other.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".step_0000004.k1ll3d.tmp",
        "latest.json",
        "step_0000002",
    ]


# ---- item 11: RNG states of a resumed run ------------------------------------------------------------------
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def _deco(*args: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "deco", *args], capture_output=True, text=True, env=ENV, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]


def _rng(run: Path) -> tuple[torch.Tensor, dict]:
    ts = run / "checkpoints" / "step_0000004" / "training_state"
    meta = json.loads((ts / "state.json").read_text())
    return load_file(str(ts / "optimizer.safetensors"))["rng.torch_cpu"], meta


def test_a_resumed_run_saves_the_rng_states_of_an_uninterrupted_run_and_clears_dead_staging(tmp_path):
    from deco.data.synthetic import write_synthetic_deco50

    data = tmp_path / "d50"
    write_synthetic_deco50(data, [14, 12, 16, 10], tasks=[0, 1, 0, 1], height=48, width=64)
    common = ["--preset", "debug", "--data", str(data), "--steps", "4", "--no-progress", "--device", "cpu"]
    common += ["--set", "save_every=2", "--set", "val_fraction=0", "--set", "keep_last=5"]
    common += ["--set", "augment=false", "--set", "num_workers=0"]
    _deco("train", "--out", str(tmp_path / "full"), *common)
    _deco("train", "--out", str(tmp_path / "cut"), *common)
    shutil.rmtree(tmp_path / "cut" / "checkpoints" / "step_0000004")  # as if killed after step 2
    for dead in (".step_0000009.x1y2.tmp", ".training_state_0000003.tmp"):  # writes killed earlier
        (tmp_path / "cut" / "checkpoints" / dead / "sub").mkdir(parents=True)
    (tmp_path / "cut" / "checkpoints" / ".latest.json.q9.tmp").write_text("{")
    fast = ["--set", "augment=false", "--set", "num_workers=0", "--no-progress", "--device", "cpu"]
    _deco("train", "--resume", str(tmp_path / "cut"), *fast)
    assert not list((tmp_path / "cut" / "checkpoints").glob(".*.tmp")), "staging leftovers were kept"
    (torch_full, meta_full), (torch_cut, meta_cut) = _rng(tmp_path / "full"), _rng(tmp_path / "cut")
    assert torch.equal(torch_full, torch_cut), "the resumed run's torch RNG drifted"
    assert meta_full["numpy_rng"] == meta_cut["numpy_rng"]
    assert meta_full["python_rng"] == meta_cut["python_rng"]
    # and they were seeded: a run's numpy and Python streams start from the configured seed (0, rank 0)
    np.random.seed(0)
    random.seed(0)
    assert meta_full["numpy_rng"][1][:4] == np.random.get_state()[1][:4].tolist()
    assert meta_full["python_rng"][1][:4] == list(random.getstate()[1][:4])
