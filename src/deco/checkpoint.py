"""Checkpoint and adapter directories: JSON + safetensors, atomic writes, content-hash binding.

    CKPT/config.json           {"format": "deco-checkpoint", "preset", "model", "train", "data", "weights_sha256"}
    CKPT/model.safetensors     the network's state dict (the EMA weights when training kept an EMA)
    CKPT/normalization.json    dataset statistics (deco.data.stats format)
    CKPT/training_state/       resume state, written by deco.train (optional)

    ADAPTER/adapter_config.json  {"format": "deco-adapter", "model", "base": {"path", "weights_sha256"}}
    ADAPTER/adapter.safetensors  only the plug-in parameters (tactile encoder, tactile K/V, adapters)
    ADAPTER/normalization.json

Nothing here unpickles: a checkpoint cannot run code. Loading reads only the files above, checks every
tensor's name, shape and dtype, verifies the content hashes and refuses non-finite weights; every damaged
file is a CheckpointError that names it. `model.pretrained` is ignored at load (the trunk's weights are in
model.safetensors), so a checkpoint never makes the loader download or read anything else.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from deco import atomic
from deco.config import model_config_from_dict, to_dict
from deco.model.deco import DECO, is_plugin_parameter
from deco.model.networks import build_network  # DECO, or a baseline (DP, ACT) by cfg.policy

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


def remove_stale_staging(final: Path) -> None:
    """Remove what killed writes of `final` left behind: `.NAME.*.tmp` files and folders next to it.

    Only one process writes a given path (rank 0 of a run), so any such entry is dead."""
    if not final.parent.is_dir():
        return
    for entry in final.parent.glob(f".{glob.escape(final.name)}.*.tmp"):
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)


def clear_staging(folder: Path) -> None:
    """Remove every `.*.tmp` file and folder of `folder`: call it where one process owns the folder (a
    run's checkpoints/, before a save), so that writes killed at any step leave nothing behind."""
    if not folder.is_dir():
        return
    for entry in folder.glob(".*.tmp"):
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)


def write_json(path: Path, data: Any) -> None:
    """Durable atomic JSON write (fsync, rename), clearing what killed writes of `path` left."""
    remove_stale_staging(path)
    atomic.write_json(path, data, durable=True)


def write_safetensors(
    path: Path, state: Mapping[str, torch.Tensor], metadata: dict[str, str] | None = None
) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    save_file(_plain(state), tmp, metadata=metadata)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_json(path: Path, *, finite: bool = False) -> dict[str, Any]:
    """A JSON object from a file; CheckpointError naming the file when it is missing, not JSON or not
    an object (or, with `finite`, holds NaN or Infinity: never valid in a config or in statistics)."""
    if not path.is_file():
        raise CheckpointError(f"missing file {path}")
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f, parse_constant=_refuse_constant if finite else None)
    except (ValueError, OSError) as err:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise CheckpointError(f"{path} is not valid JSON ({type(err).__name__}: {err})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number a checkpoint may hold")


def read_safetensors(path: Path) -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file; CheckpointError naming the file when it is missing or damaged."""
    if not path.is_file():
        raise CheckpointError(f"missing file {path}")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError, TypeError) as err:
        first = str(err).splitlines()[0] if str(err) else ""
        raise CheckpointError(
            f"{path} is not a valid safetensors file ({type(err).__name__}: {first})"
        ) from None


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
    remove_stale_staging(final)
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


# Fields of config.json that loading acts on, with the JSON types they must have.
_CONFIG_FIELDS: dict[str, tuple[type, ...]] = {
    "model": (dict,),
    "train": (dict,),
    "data": (dict,),
    "weights_sha256": (str,),
    "preset": (str, type(None)),
}
_SECTION_FIELDS: dict[tuple[str, str], tuple[type, ...]] = {
    ("train", "num_steps"): (int,),
    ("train", "schedule"): (str,),
    ("train", "resize"): (str,),
    ("data", "resize"): (str,),
    ("data", "fps"): (int, float),
    ("data", "cameras"): (list,),
    ("data", "tactile_sensors"): (list,),
}


def _check_types(cfg: Mapping[str, Any], where: Path) -> None:
    problems = [
        f"{key!r} must be {' or '.join(t.__name__ for t in types)}, got {type(cfg[key]).__name__}"
        for key, types in _CONFIG_FIELDS.items()
        if key in cfg and (not isinstance(cfg[key], types) or isinstance(cfg[key], bool))
    ]
    for (section, key), types in _SECTION_FIELDS.items():
        value = cfg.get(section, {}).get(key) if isinstance(cfg.get(section), dict) else None
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, types):
            problems.append(
                f"'{section}.{key}' must be {' or '.join(t.__name__ for t in types)}, got {value!r}"
            )
        elif isinstance(value, list) and not all(isinstance(v, str) for v in value):
            problems.append(f"'{section}.{key}' must be a list of names, got {value!r}")
    if "model" not in cfg:
        problems.append("no 'model' section")
    if problems:
        raise CheckpointError(f"{where} is not a valid deco config: " + "; ".join(problems))


def read_checkpoint_config(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    cfg = read_json(path / "config.json", finite=True)
    if cfg.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a deco checkpoint (config.json format={cfg.get('format')!r})")
    _check_types(cfg, path / "config.json")
    return cfg


def build_model(model_cfg: Mapping[str, Any], where: Path) -> DECO:
    """The network a checkpoint's model section describes, with random weights. `pretrained` is dropped:
    the weights come from the checkpoint, and an untrusted file must not make us fetch or read others."""
    try:
        cfg = model_config_from_dict({**model_cfg, "pretrained": None})
        return build_network(cfg)
    except (TypeError, ValueError, KeyError, AttributeError, OverflowError, RuntimeError) as err:
        raise CheckpointError(f"{where}: the model section is not a valid model config ({err})") from None


def _check_keys(expected: Mapping[str, torch.Tensor], found: Mapping[str, torch.Tensor], where: str) -> None:
    missing = sorted(set(expected) - set(found))
    unexpected = sorted(set(found) - set(expected))
    shape = sorted(k for k in set(expected) & set(found) if tuple(expected[k].shape) != tuple(found[k].shape))
    dtype = sorted(k for k in set(expected) & set(found) if expected[k].dtype != found[k].dtype)
    nonfinite = sorted(
        k for k in found if found[k].is_floating_point() and not bool(torch.isfinite(found[k]).all())
    )
    if missing or unexpected or shape or dtype or nonfinite:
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
        if dtype:  # never cast silently: F16 or I64 where F32 belongs is a different (or broken) file
            lines.append(
                "  dtype mismatches: "
                + ", ".join(f"{k} {found[k].dtype} vs {expected[k].dtype}" for k in dtype[:8])
            )
        if nonfinite:
            lines.append(f"  NaN/inf values in ({len(nonfinite)}): {nonfinite[:8]}")
        raise CheckpointError("\n".join(lines))


def _verify_hash(state: Mapping[str, torch.Tensor], want: Any, where: Path) -> None:
    found = state_dict_hash(state)
    if found != want:
        raise CheckpointError(
            f"{where}: weights sha256 {found[:16]}... does not match the {str(want)[:16]!r}... recorded in "
            "its config (a damaged or altered file)"
        )


def load_model(
    path: str | Path, *, device: str | torch.device = "cpu"
) -> tuple[DECO, dict[str, Any], dict[str, Any]]:
    """Build the network of a checkpoint directory and load its weights strictly.

    Returns (model, config.json contents, statistics)."""
    path = Path(path)
    cfg = read_checkpoint_config(path)
    model = build_model(cfg["model"], path / "config.json")
    weights = read_safetensors(path / "model.safetensors")
    _check_keys(model.state_dict(), weights, f"{path / 'model.safetensors'}")
    if "weights_sha256" in cfg:
        _verify_hash(weights, cfg["weights_sha256"], path / "model.safetensors")
    model.load_state_dict(weights)
    if not (path / "normalization.json").is_file():
        raise CheckpointError(
            f"{path} has no normalization.json: compute statistics with `deco stats DATASET --out "
            f"{path / 'normalization.json'}`"
        )
    stats = read_json(path / "normalization.json", finite=True)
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
    acfg = read_json(adapter / "adapter_config.json", finite=True)
    if acfg.get("format") != ADAPTER_FORMAT:
        raise CheckpointError(f"{adapter} is not a deco adapter (format={acfg.get('format')!r})")
    bound = acfg.get("base")
    if not isinstance(bound, dict) or not isinstance(bound.get("weights_sha256"), str):
        raise CheckpointError(
            f"{adapter / 'adapter_config.json'}: 'base' must be an object with the base's 'weights_sha256', "
            f"got {bound!r:.80}"
        )
    if not isinstance(acfg.get("model"), dict):
        raise CheckpointError(f"{adapter / 'adapter_config.json'}: 'model' must be an object")
    base_weights = read_safetensors(base / "model.safetensors")
    found = state_dict_hash(base_weights)
    want = bound["weights_sha256"]
    if found != want:
        raise CheckpointError(
            f"adapter {adapter} was trained on a base with weights sha256 {want[:16]}..., but {base} has "
            f"{found[:16]}... (trained from {str(bound.get('path'))!r}); refusing to combine them"
        )
    model = build_model(acfg["model"], adapter / "adapter_config.json")
    expected = model.state_dict()
    base_part = {k: v for k, v in expected.items() if not is_plugin_parameter(k)}
    _check_keys(base_part, base_weights, f"base {base / 'model.safetensors'}")
    adapter_weights = read_safetensors(adapter / "adapter.safetensors")
    _check_keys({k: v for k, v in expected.items() if is_plugin_parameter(k)}, adapter_weights, f"{adapter}")
    if "adapter_sha256" in acfg:
        _verify_hash(adapter_weights, acfg["adapter_sha256"], adapter / "adapter.safetensors")
    model.load_state_dict({**base_weights, **adapter_weights})
    stats = read_json(adapter / "normalization.json", finite=True)
    cfg = dict(base_cfg, model=acfg["model"])
    return model.to(device), cfg, stats
