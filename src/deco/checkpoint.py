"""Checkpoint and adapter directories: JSON + safetensors, atomic writes, content-hash binding.

    CKPT/config.json           {"format": "deco-checkpoint", "preset", "model", "train", "data", "weights_sha256"}
    CKPT/model.safetensors     the network's state dict (the EMA weights when training kept an EMA)
    CKPT/normalization.json    dataset statistics (deco.data.stats format)
    CKPT/training_state/       resume state, written by deco.train (optional)

    ADAPTER/adapter_config.json  {"format": "deco-adapter", "model", "base": {"path", "weights_sha256"}}
    ADAPTER/adapter.safetensors  only the plug-in parameters (tactile encoder, tactile K/V, adapters)
    ADAPTER/normalization.json

Nothing here unpickles: a checkpoint cannot run code.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from deco.config import ModelConfig, model_config_from_dict, to_dict
from deco.model.deco import DECO, is_plugin_parameter

CHECKPOINT_FORMAT = "deco-checkpoint"
ADAPTER_FORMAT = "deco-adapter"


class CheckpointError(ValueError):
    """A checkpoint or adapter directory that cannot be used as asked."""


def state_dict_hash(state: Mapping[str, torch.Tensor]) -> str:
    """sha256 over names, dtypes, shapes and bytes in sorted name order: independent of file layout."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _plain(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().contiguous() for k, v in state.items()}


def write_json(path: Path, data: Any) -> None:
    """Atomic JSON write: temp file in the same folder, fsync, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_safetensors(
    path: Path, state: Mapping[str, torch.Tensor], metadata: dict[str, str] | None = None
) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    save_file(_plain(state), tmp, metadata=metadata)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(f"missing file {path}")
    with open(path) as f:
        return json.load(f)


def commit_dir(tmp_dir: Path, final: Path) -> None:
    """Publish a fully written directory: rename over any previous one (old copy removed after)."""
    if final.exists():
        old = final.with_name(f".{final.name}.old")
        if old.exists():
            shutil.rmtree(old)
        os.replace(final, old)
        os.replace(tmp_dir, final)
        shutil.rmtree(old)
    else:
        os.replace(tmp_dir, final)
    _fsync_dir(final.parent)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def staging_dir(final: Path) -> Path:
    final.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp"))


def save_checkpoint(
    path: str | Path,
    model: DECO,
    *,
    stats: Mapping[str, Any] | None,
    preset: str | None = None,
    train: Mapping[str, Any] | None = None,
    data: Mapping[str, Any] | None = None,
    state: Mapping[str, torch.Tensor] | None = None,
    extra_dirs: Mapping[str, Path] | None = None,
) -> Path:
    """Write a checkpoint directory atomically (staged, then renamed into place).

    `state` overrides the weights written (e.g. the EMA weights); `extra_dirs` are moved in as
    sub-directories (e.g. training_state/) before the directory is published.
    """
    final = Path(path)
    tmp = staging_dir(final)
    weights = _plain(state if state is not None else model.state_dict())
    write_safetensors(tmp / "model.safetensors", weights)
    write_json(
        tmp / "config.json",
        {
            "format": CHECKPOINT_FORMAT,
            "version": 1,
            "preset": preset,
            "model": to_dict(model.cfg),
            "train": dict(train or {}),
            "data": dict(data or {}),
            "weights_sha256": state_dict_hash(weights),
        },
    )
    if stats is not None:
        write_json(tmp / "normalization.json", dict(stats))
    for name, src in (extra_dirs or {}).items():
        os.replace(src, tmp / name)
    commit_dir(tmp, final)
    return final


def read_checkpoint_config(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    cfg = read_json(path / "config.json")
    if cfg.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a deco checkpoint (config.json format={cfg.get('format')!r})")
    return cfg


def _check_keys(expected: Mapping[str, torch.Tensor], found: Mapping[str, torch.Tensor], where: str) -> None:
    missing = sorted(set(expected) - set(found))
    unexpected = sorted(set(found) - set(expected))
    shape = sorted(k for k in set(expected) & set(found) if tuple(expected[k].shape) != tuple(found[k].shape))
    if missing or unexpected or shape:
        lines = [f"{where} does not match the model:"]
        if missing:
            lines.append(f"  missing keys ({len(missing)}): {missing}")
        if unexpected:
            lines.append(f"  unexpected keys ({len(unexpected)}): {unexpected}")
        if shape:
            lines.append(
                "  shape mismatches: "
                + ", ".join(f"{k} {tuple(found[k].shape)} vs {tuple(expected[k].shape)}" for k in shape)
            )
        raise CheckpointError("\n".join(lines))


def load_model(
    path: str | Path, *, device: str | torch.device = "cpu"
) -> tuple[DECO, dict[str, Any], dict[str, Any]]:
    """Build the network of a checkpoint directory and load its weights strictly.

    Returns (model, config.json contents, statistics)."""
    path = Path(path)
    cfg = read_checkpoint_config(path)
    model = DECO(model_config_from_dict(cfg["model"]))
    weights = load_file(str(path / "model.safetensors"))
    _check_keys(model.state_dict(), weights, f"{path / 'model.safetensors'}")
    model.load_state_dict(weights)
    if not (path / "normalization.json").is_file():
        raise CheckpointError(
            f"{path} has no normalization.json: compute statistics with `deco stats DATASET --out "
            f"{path / 'normalization.json'}`"
        )
    stats = read_json(path / "normalization.json")
    return model.to(device), cfg, stats


def save_adapter(
    path: str | Path,
    model: DECO,
    *,
    base_path: str | Path,
    base_hash: str,
    stats: Mapping[str, Any],
    state: Mapping[str, torch.Tensor] | None = None,
) -> Path:
    """Write only the plug-in parameters, bound to the base checkpoint's weights hash."""
    final = Path(path)
    tmp = staging_dir(final)
    weights = state if state is not None else model.state_dict()
    adapter = {k: v for k, v in weights.items() if is_plugin_parameter(k)}
    write_safetensors(tmp / "adapter.safetensors", adapter)
    write_json(
        tmp / "adapter_config.json",
        {
            "format": ADAPTER_FORMAT,
            "version": 1,
            "model": to_dict(model.cfg),
            "base": {"path": str(base_path), "weights_sha256": base_hash},
            "adapter_sha256": state_dict_hash(adapter),
        },
    )
    write_json(tmp / "normalization.json", dict(stats))
    commit_dir(tmp, final)
    return final


def load_with_adapter(
    base: str | Path, adapter: str | Path, *, device: str | torch.device = "cpu"
) -> tuple[DECO, dict[str, Any], dict[str, Any]]:
    """Base checkpoint + adapter directory -> the plug-in model. Refused when the adapter was trained
    on a different base (weights hash mismatch) or the shapes disagree."""
    base, adapter = Path(base), Path(adapter)
    base_cfg = read_checkpoint_config(base)
    acfg = read_json(adapter / "adapter_config.json")
    if acfg.get("format") != ADAPTER_FORMAT:
        raise CheckpointError(f"{adapter} is not a deco adapter (format={acfg.get('format')!r})")
    base_weights = load_file(str(base / "model.safetensors"))
    found = state_dict_hash(base_weights)
    want = acfg["base"]["weights_sha256"]
    if found != want:
        raise CheckpointError(
            f"adapter {adapter} was trained on a base with weights sha256 {want[:16]}..., but {base} has "
            f"{found[:16]}... (trained from {acfg['base']['path']!r}); refusing to combine them"
        )
    model_cfg: ModelConfig = model_config_from_dict(acfg["model"])
    model = DECO(model_cfg)
    expected = model.state_dict()
    base_part = {k: v for k, v in expected.items() if not is_plugin_parameter(k)}
    _check_keys(base_part, base_weights, f"base {base / 'model.safetensors'}")
    adapter_weights = load_file(str(adapter / "adapter.safetensors"))
    _check_keys({k: v for k, v in expected.items() if is_plugin_parameter(k)}, adapter_weights, f"{adapter}")
    model.load_state_dict({**base_weights, **adapter_weights})
    stats = read_json(adapter / "normalization.json")
    cfg = dict(base_cfg, model=acfg["model"])
    return model.to(device), cfg, stats
