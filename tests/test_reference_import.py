"""`deco import-reference` against the real reference state dicts, as the reference's training script
saves them. tests/data/reference-state-dict/ holds their names and shapes (no values), one list per
shape preset, as listed from the reference code."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from deco.checkpoint import load_model
from deco.config import get_preset
from deco.model import DECO
from deco.model.reference import (
    ReferenceImportError,
    detect_preset,
    import_reference_state_dict,
    read_reference_state_dict,
)
from helpers import identity_stats

LISTS = Path(__file__).resolve().parent / "data" / "reference-state-dict"
NAMES = ("deco", "libero", "univtac-p")


def _read_list(name: str) -> dict[str, tuple[int, ...]]:
    shapes = {}
    for line in (LISTS / f"{name}.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        key, shape = line.split("\t")
        shapes[key] = tuple(int(x) for x in shape.strip("[]").split(",") if x.strip())
    return shapes


def _fake_state_dict(shapes: dict[str, tuple[int, ...]]) -> dict[str, torch.Tensor]:
    """A tensor of each listed shape, each filled with its own value (so a swap of two same-shaped
    tensors is caught); expanded from one element so that 100 M parameters cost a few bytes on disk."""
    out = {}
    for i, (key, shape) in enumerate(shapes.items()):
        if key.endswith("num_batches_tracked"):
            out[key] = torch.tensor(i, dtype=torch.int64)
        else:
            out[key] = torch.full((1,), (i % 251) / 64.0 - 1.0).expand(shape) if shape else torch.tensor(0.5)
    return out


def _save_and_read(sd: dict[str, torch.Tensor], path: Path, layout: str) -> dict[str, torch.Tensor]:
    if layout == "ddp":
        obj = {f"module.{k}": v for k, v in sd.items()}
    elif layout == "last_weights":
        obj = {"model": {f"module.{k}": v for k, v in sd.items()}, "epoch": 7, "optimizer": {"lr": 1e-4}}
    else:
        obj = sd
    torch.save(obj, path)
    return dict(read_reference_state_dict(path))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("layout", ["bare", "ddp", "last_weights"])
def test_real_reference_key_lists_import_and_name_their_preset(name, layout, tmp_path):
    shapes = _read_list(name)
    ref = _save_and_read(_fake_state_dict(shapes), tmp_path / "best.pth", layout)
    assert set(ref) == set(shapes)
    assert detect_preset(ref) == name
    with torch.device("meta"):
        model = DECO(get_preset(name).model)
    weights = import_reference_state_dict(model, ref)
    assert set(weights) == set(model.state_dict())
    assert all(tuple(weights[k].shape) == tuple(v.shape) for k, v in model.state_dict().items())
    assert weights["blocks.0.img_mod.lin.weight"] is not None  # the adaLN `*_bais.linear` tensors map


def test_adaln_keys_use_the_reference_attribute_name():
    shapes = _read_list("deco")
    assert "mmattn.0.img_bais.linear.weight" in shapes
    with torch.device("meta"):
        model = DECO(get_preset("deco").model)
    ref = {k: torch.empty(s, device="meta") for k, s in shapes.items()}
    weights = import_reference_state_dict(model, ref)
    assert weights["blocks.5.act_mod.lin.bias"].shape == (3072,)


def test_import_reference_cli_finds_the_preset_and_keeps_every_value(tmp_path):
    shapes = _read_list("libero")
    sd = _fake_state_dict(shapes)
    torch.save(
        {"model": {f"module.{k}": v for k, v in sd.items()}, "epoch": 3}, tmp_path / "last_weights.pth"
    )
    (tmp_path / "stats.json").write_text(json.dumps(identity_stats(state_dim=8, action_dim=7)))
    args = ["import-reference", str(tmp_path / "last_weights.pth"), str(tmp_path / "ck")]
    r = subprocess.run(
        [sys.executable, "-m", "deco", *args, "--stats", str(tmp_path / "stats.json")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "preset libero (found from the shapes of 379 tensors)" in r.stdout
    model, cfg, _ = load_model(tmp_path / "ck")
    assert cfg["preset"] == "libero"
    ours = model.state_dict()
    assert torch.equal(ours["blocks.3.img_mod.lin.weight"], sd["mmattn.3.img_bais.linear.weight"])
    assert torch.equal(ours["final.bias"], sd["linear.bias"])
    assert torch.equal(ours["img_tokens.trunk.1.running_var"], sd["img_encoder.1.running_var"])


def test_unknown_shapes_name_the_closest_presets(tmp_path):
    shapes = _read_list("deco")
    shapes["linear.weight"] = (5, 512)
    with pytest.raises(ReferenceImportError, match=r"closest: deco \(1 keys differ\)"):
        detect_preset(_fake_state_dict(shapes))


def test_a_file_without_a_state_dict_is_refused_with_its_keys(tmp_path):
    torch.save({"epoch": 3, "notes": "x"}, tmp_path / "odd.pth")
    with pytest.raises(ReferenceImportError, match=r"not a state dict.*'epoch'"):
        read_reference_state_dict(tmp_path / "odd.pth")
