"""One factory for every policy kind (DECO, DP, ACT): policy and checkpoint loading.

The kind is the model config's `policy` (deco.model.networks, which builds the plain networks).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from deco.model.networks import POLICY_KINDS, build_network, policy_kind

__all__ = ["POLICY_KINDS", "baseline_info", "build_network", "load_policy", "make_policy", "policy_class"]


def policy_class(cfg: Any) -> type:
    """DecoPolicy, DiffusionPolicy or ACTPolicy: the same interface (compute_loss/forward,
    predict_action_chunk, normalizer, cfg, checkpoint_config, from_checkpoint)."""
    kind = policy_kind(cfg)
    if kind == "dp":
        from deco.baselines.dp import DiffusionPolicy

        return DiffusionPolicy
    if kind == "act":
        from deco.baselines.act import ACTPolicy

        return ACTPolicy
    from deco.policy import DecoPolicy

    return DecoPolicy


def make_policy(model: nn.Module, stats: Mapping[str, Any], **kw: Any) -> nn.Module:
    """Wrap a network in its policy (keyword arguments as DecoPolicy's)."""
    return policy_class(model.cfg)(model, stats, **kw)


def load_policy(
    path: str | Path,
    *,
    adapter: str | Path | None = None,
    device: str | torch.device = "cpu",
    num_steps: int | None = None,
) -> nn.Module:
    """The policy of a checkpoint directory, whatever its kind. `num_steps` overrides the training
    recipe's sampler steps (DECO's Euler steps, DP's DDIM steps); ACT decodes in one pass and has none."""
    from deco.checkpoint import read_checkpoint_config
    from deco.config import model_config_from_dict

    cfg = model_config_from_dict(read_checkpoint_config(path)["model"])
    cls = policy_class(cfg)
    if num_steps is not None and cls.one_pass:
        raise ValueError(
            f"{path} is a {cls.__name__} checkpoint: it decodes a chunk in one pass, no sampler steps"
        )
    return cls.from_checkpoint(path, adapter=adapter, device=device, num_steps=num_steps)


def baseline_info(preset: Any) -> dict[str, Any]:
    """`deco info` for a DP or ACT preset: the keys of a DECO preset's info, plus the policy kind and,
    for DP, the global condition width."""
    from deco.config import stride32_size, to_dict
    from deco.model import count_parameters

    cfg = preset.model
    model = build_network(cfg)
    h, w = stride32_size(cfg.image_size)
    tokens = {"image": 0, "image_per_view": 0, "action": cfg.chunk_size, "tactile": 0, "state": 0}
    if cfg.policy == "act":
        tokens.update(image=cfg.num_views * h * w, image_per_view=h * w, state=1 if cfg.state_dim else 0)
    info = {
        "preset": preset.name,
        "description": preset.description,
        "policy": cfg.policy,
        "stage": preset.train.stage,
        "total_params": count_parameters(model),
        "trainable_params": count_parameters(model, trainable_only=True),
        "unused_params": 0,
        "unused_param_names": [],
        "tokens": tokens,
        "model": to_dict(cfg),
        "train": to_dict(preset.train),
    }
    if cfg.policy == "dp":
        info["global_condition"] = model.cond_dim
    return info
