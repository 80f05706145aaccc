"""Every network kind of the package, built from its model config: DECO, Diffusion Policy's U-Net, ACT.

The kind is the config's `policy` field ("deco" for a DECO `ModelConfig`, "dp" or "act" for the configs
in deco.baselines.config), stored in every checkpoint's config.json. Below the checkpoint loader and the
policies, which build networks through it; the networks import lazily, so asking for one loads only it.
"""

from __future__ import annotations

from typing import Any

from torch import nn

POLICY_KINDS = ("deco", "dp", "act")


def policy_kind(cfg: Any) -> str:
    """The kind of a model config, checked."""
    kind = getattr(cfg, "policy", None)
    if kind not in POLICY_KINDS:
        raise ValueError(f"unknown policy kind {kind!r} of {type(cfg).__name__}; known: {POLICY_KINDS}")
    return kind


def build_network(cfg: Any) -> nn.Module:
    """The plain network of a model config, with fresh weights."""
    kind = policy_kind(cfg)
    if kind == "dp":
        from deco.model.diffusion_policy import DiffusionPolicyNet

        return DiffusionPolicyNet(cfg)
    if kind == "act":
        from deco.model.act import ACTNet

        return ACTNet(cfg)
    from deco.model.deco import DECO

    return DECO(cfg)
