import json
import subprocess
import sys

import pytest
import torch

from deco.checkpoint import (
    CheckpointError,
    load_model,
    load_with_adapter,
    read_checkpoint_config,
    save_adapter,
    save_checkpoint,
    state_dict_hash,
)
from deco.config import get_preset
from deco.model import DECO
from deco.model.reference import export_reference_state_dict
from helpers import identity_stats


def _model(name="debug", seed=0):
    torch.manual_seed(seed)
    return DECO(get_preset(name).model)


def test_checkpoint_round_trip_is_exact(tmp_path):
    model = _model()
    save_checkpoint(tmp_path / "ck", model, stats=identity_stats(), preset="debug")
    loaded, cfg, stats = load_model(tmp_path / "ck")
    assert cfg["preset"] == "debug" and stats == identity_stats()
    for k, v in model.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k]), k
    assert cfg["weights_sha256"] == state_dict_hash(model.state_dict())
    assert not list(tmp_path.glob(".*tmp"))  # no staging leftovers


def test_adapter_loads_onto_its_base_and_is_refused_on_another(tmp_path):
    base = _model("debug", seed=0)
    save_checkpoint(tmp_path / "base", base, stats=identity_stats(), preset="debug")
    plugin = _model("debug-p", seed=1)
    plugin.load_state_dict(base.state_dict(), strict=False)
    for n, p in plugin.named_parameters():
        if "_ad." in n:
            p.data.normal_()
    base_hash = read_checkpoint_config(tmp_path / "base")["weights_sha256"]
    save_adapter(
        tmp_path / "adapter", plugin, base_path=tmp_path / "base", base_hash=base_hash, stats=identity_stats()
    )
    combined, _, _ = load_with_adapter(tmp_path / "base", tmp_path / "adapter")
    for k, v in plugin.state_dict().items():
        assert torch.equal(v, combined.state_dict()[k]), k

    other = _model("debug", seed=2)
    save_checkpoint(tmp_path / "other", other, stats=identity_stats(), preset="debug")
    with pytest.raises(CheckpointError, match="refusing to combine"):
        load_with_adapter(tmp_path / "other", tmp_path / "adapter")


def test_load_refuses_mismatched_weights(tmp_path):
    save_checkpoint(tmp_path / "ck", _model("debug"), stats=identity_stats(), preset="debug")
    cfg = json.loads((tmp_path / "ck" / "config.json").read_text())
    cfg["model"]["depth"] = 3
    (tmp_path / "ck" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=r"missing keys \(\d+\): \['blocks\.2\."):
        load_model(tmp_path / "ck")


def _run(*args):
    return subprocess.run([sys.executable, "-m", "deco", *args], capture_output=True, text=True)


def test_import_reference_round_trip_and_rejection(tmp_path):
    model = _model("debug-p", seed=3)
    ref = export_reference_state_dict(model)
    assert (
        "mmattn.0.img_bais.linear.weight" in ref
        and "pos_tac_embedd.1.weight" in ref
        and "gated.weight" in ref
    )
    torch.save({"model": ref}, tmp_path / "best.pth")
    (tmp_path / "stats.json").write_text(json.dumps(identity_stats()))
    r = _run(
        "import-reference",
        str(tmp_path / "best.pth"),
        str(tmp_path / "ck"),
        "--preset",
        "debug-p",
        "--stats",
        str(tmp_path / "stats.json"),
    )
    assert r.returncode == 0, r.stderr
    loaded, _, _ = load_model(tmp_path / "ck")
    for k, v in model.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k]), k

    bad = dict(ref)
    bad["mmattn.0.extra.weight"] = bad.pop("mmattn.0.act_qkv.weight")
    bad["linear.weight"] = torch.zeros(3, 3)
    torch.save(bad, tmp_path / "bad.pth")
    r = _run("import-reference", str(tmp_path / "bad.pth"), str(tmp_path / "ck2"), "--preset", "debug-p")
    assert r.returncode == 2
    for key in ("mmattn.0.act_qkv.weight", "mmattn.0.extra.weight", "linear.weight"):
        assert key in r.stderr
    assert not (tmp_path / "ck2").exists()


def test_info_json_through_the_cli():
    r = _run("info", "--preset", "deco-p", "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["total_params"] == 91_019_278 and info["trainable_params"] == 7_966_386
    assert info["tokens"] == {"image": 128, "image_per_view": 64, "action": 32, "tactile": 68, "state": 0}


def test_help_lists_the_verbs():
    r = _run("--help")
    assert r.returncode == 0
    for verb in ("info", "import-reference"):
        assert verb in r.stdout
