"""Resume state: optimiser, scheduler, EMA, RNG states and data position, as safetensors + JSON."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file

from deco.checkpoint import read_json, write_json, write_safetensors


def _optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for idx, st in sd["state"].items():
        for key, val in st.items():
            if isinstance(val, torch.Tensor):
                tensors[f"state.{idx}.{key}"] = val
            else:
                scalars[f"{idx}.{key}"] = val
    groups = [{k: list(v) if isinstance(v, tuple) else v for k, v in g.items()} for g in sd["param_groups"]]
    return tensors, {"param_groups": groups, "scalars": scalars}


def _load_optimizer(
    opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict[str, Any]
) -> None:
    state: dict[int, dict[str, Any]] = {}
    for name, val in tensors.items():
        _, idx, key = name.split(".", 2)
        state.setdefault(int(idx), {})[key] = val
    for name, val in meta["scalars"].items():
        idx, key = name.split(".", 1)
        state.setdefault(int(idx), {})[key] = val
    groups = [{k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["param_groups"]]
    opt.load_state_dict({"state": state, "param_groups": groups})


def save_training_state(
    path: Path,
    *,
    weights: dict[str, torch.Tensor],
    ema: dict[str, torch.Tensor] | None,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    progress: dict[str, Any],
) -> None:
    path.mkdir(parents=True, exist_ok=True)
    write_safetensors(path / "weights.safetensors", weights)
    if ema is not None:
        write_safetensors(path / "ema.safetensors", ema)
    opt_tensors, opt_meta = _optimizer_tensors(optimizer)
    rng = {"torch_cpu": torch.get_rng_state()}
    if torch.cuda.is_available():
        rng.update({f"torch_cuda_{i}": s for i, s in enumerate(torch.cuda.get_rng_state_all())})
    write_safetensors(
        path / "optimizer.safetensors", {**opt_tensors, **{f"rng.{k}": v for k, v in rng.items()}}
    )
    np_state = np.random.get_state()
    write_json(
        path / "state.json",
        {
            "progress": progress,
            "optimizer": opt_meta,
            "scheduler": scheduler.state_dict(),
            "numpy_rng": [np_state[0], np_state[1].tolist(), *np_state[2:]],
            "python_rng": _jsonable(random.getstate()),
        },
    )


def load_training_state(
    path: Path, optimizer: torch.optim.Optimizer, scheduler: torch.optim.lr_scheduler.LRScheduler
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor] | None, dict[str, Any]]:
    """Restores optimiser, scheduler and RNG states in place; returns (weights, ema, progress)."""
    meta = read_json(path / "state.json")
    tensors = load_file(str(path / "optimizer.safetensors"))
    _load_optimizer(
        optimizer, {k: v for k, v in tensors.items() if k.startswith("state.")}, meta["optimizer"]
    )
    scheduler.load_state_dict(meta["scheduler"])
    torch.set_rng_state(tensors["rng.torch_cpu"])
    cuda = [tensors[k] for k in sorted(tensors) if k.startswith("rng.torch_cuda_")]
    if cuda and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(cuda)
    n = meta["numpy_rng"]
    np.random.set_state((n[0], np.array(n[1], dtype=np.uint32), *n[2:]))
    random.setstate(_tupled(meta["python_rng"]))
    weights = load_file(str(path / "weights.safetensors"))
    ema = load_file(str(path / "ema.safetensors")) if (path / "ema.safetensors").is_file() else None
    return weights, ema, meta["progress"]


def _jsonable(x: Any) -> Any:
    return [_jsonable(v) for v in x] if isinstance(x, (tuple, list)) else x


def _tupled(x: Any) -> Any:
    return tuple(_tupled(v) for v in x) if isinstance(x, list) else x
