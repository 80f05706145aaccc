"""Normalisation of state, action and tactile from dataset statistics.

Statistics come from `deco stats` (see `deco.data.stats`) as a JSON-able dict keyed by feature name:

    {"observation.state": {"mean": [...], "std": [...], "min": [...], "max": [...],
                           "q01": [...], "q99": [...], "count": N},
     "action": {...},
     "observation.tactile.left": {"max": float, "min": float, ...},
     "observation.tactile.right": {...},
     "action.relative": {... [A] ..., "horizon": T}}   (only for action_frame="state")

The normaliser is built once from those statistics, checked against the features a model expects, and
applied on the model's device, so training and inference share exactly one code path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

import torch

from deco.constants import (
    ACTION,
    ACTION_FRAMES,
    ACTION_RELATIVE,
    INSPIRE_HAND,
    OBS_STATE,
    OBS_TACTILE,
    TACTILE_SCALES,
    ActionFrame,
    TactileScale,
)

NormMode = Literal["mean_std", "min_max"]
_EPS = 1e-8


def _vector(stats: Mapping[str, Any], feature: str, field: str, dim: int) -> torch.Tensor:
    if feature not in stats:
        raise KeyError(f"statistics have no entry for {feature!r}; entries: {sorted(stats)}")
    entry = stats[feature]
    if field not in entry:
        raise KeyError(f"statistics for {feature!r} have no {field!r}; fields: {sorted(entry)}")
    v = torch.as_tensor(entry[field], dtype=torch.float32).reshape(-1)
    if v.numel() != dim:
        raise ValueError(
            f"statistics for {feature!r}.{field} have {v.numel()} values, the model expects {dim}"
        )
    if not torch.isfinite(v).all():
        raise ValueError(f"statistics for {feature!r}.{field} contain NaN or inf")
    return v


class Normalizer(torch.nn.Module):
    """Maps raw state/action to the network's space and back; scales taxels into [0, 1].

    mean_std: (x - mean) / std (std clamped to >= 1e-8), as in every shipped reference config.
    min_max:  2 (x - min) / (max - min) - 1, into [-1, 1].
    Actions:  with action_frame="state" the network's actions are the targets minus the state observed at
              the chunk's start (openpi's delta actions), normalised by the statistics of those
              differences over the chunk's horizon ("action.relative"); the state is added back after.
    Tactile:  x / max per sensor, clamped to [0, 1] (the DECO-50 recipe); or, with tactile_scale="log",
              log1p(x) / log1p(max), which keeps light contact far from zero when firm grasps saturate
              the sensor (raw readings are counts >= 0); "zero" reads nothing (the touch-blind control).
    """

    def __init__(
        self,
        stats: Mapping[str, Any],
        state_dim: int,
        action_dim: int,
        tactile_sensors: Sequence[str] = (),
        mode: NormMode = "mean_std",
        tactile_scale: TactileScale = "max",
        action_frame: ActionFrame = "absolute",
    ) -> None:
        super().__init__()
        if action_frame not in ACTION_FRAMES:
            raise ValueError(f"unknown action frame {action_frame!r}; choose one of {ACTION_FRAMES}")
        self.action_frame = action_frame
        if mode not in ("mean_std", "min_max"):
            raise ValueError(f"unknown normalisation mode {mode!r}; choose 'mean_std' or 'min_max'")
        if tactile_scale not in TACTILE_SCALES:
            raise ValueError(f"unknown tactile scale {tactile_scale!r}; choose one of {TACTILE_SCALES}")
        self.mode = mode
        self.tactile_scale = tactile_scale
        self.tactile_sensors = tuple(tactile_sensors)
        action_feature = ACTION_RELATIVE if action_frame == "state" else ACTION
        for feature, dim, name in ((OBS_STATE, state_dim, "state"), (action_feature, action_dim, "action")):
            if dim == 0:  # a model without state conditioning needs no state statistics
                continue
            if mode == "mean_std":
                loc = _vector(stats, feature, "mean", dim)
                scale = _vector(stats, feature, "std", dim).clamp_min(_EPS)
            else:
                lo, hi = _vector(stats, feature, "min", dim), _vector(stats, feature, "max", dim)
                loc, scale = (hi + lo) / 2, ((hi - lo) / 2).clamp_min(_EPS)
            self.register_buffer(f"{name}_loc", loc, persistent=False)
            self.register_buffer(f"{name}_scale", scale, persistent=False)
        tac_max = []
        for sensor in self.tactile_sensors:
            key = f"{OBS_TACTILE}.{sensor}"
            if key not in stats or "max" not in stats[key]:
                raise KeyError(f"statistics have no tactile maximum for {key!r}; entries: {sorted(stats)}")
            m = float(stats[key]["max"])
            if m < 0 or m != m:
                raise ValueError(f"tactile maximum for {key!r} must be >= 0, got {m}")
            if m == 0:
                # A sensor that nothing touched in the training data: scale by the sensor's raw range
                # (the Inspire hand reports 0-4095), so that touch at inference is not saturated.
                m = float(stats[key].get("raw_max", INSPIRE_HAND.max_raw))
            tac_max.append(m)
        self.register_buffer("tactile_max", torch.tensor(tac_max, dtype=torch.float32), persistent=False)
        self.stats = {k: v for k, v in stats.items()}

    def normalize_state(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.state_loc) / self.state_scale

    def normalize_action(self, a: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """Raw actions [B, T, A] into the network's space; `state` [B, S] is the raw state observed at the
        chunk's start (needed with action_frame="state")."""
        if self.action_frame == "state":
            a = a - self._chunk_start(state, a).unsqueeze(-2)
        return (a - self.action_loc) / self.action_scale

    def unnormalize_action(self, a: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """The network's actions [B, T, A] back to raw joint targets (the inverse of `normalize_action`)."""
        out = a * self.action_scale + self.action_loc
        if self.action_frame == "state":
            out = out + self._chunk_start(state, a).unsqueeze(-2)
        return out

    def _chunk_start(self, state: torch.Tensor | None, a: torch.Tensor) -> torch.Tensor:
        if state is None:
            raise ValueError("action_frame='state': the actions are relative to the state, pass the state")
        state = state.to(a.device, a.dtype)
        if state.dim() == 3:  # [B, H, S]: an observation history, the chunk starts at its last frame
            state = state[:, -1]
        if state.shape[0] != a.shape[0] or state.shape[-1] != a.shape[-1]:
            raise ValueError(f"state {list(state.shape)} does not fit actions {list(a.shape)}")
        return state

    def scale_tactile(self, sensor: str, x: torch.Tensor) -> torch.Tensor:
        i = self.tactile_sensors.index(sensor)
        m = self.tactile_max[i]
        if self.tactile_scale == "zero":
            return torch.zeros_like(x)
        if self.tactile_scale == "log":
            return (torch.log1p(x.clamp_min(0.0)) / torch.log1p(m)).clamp(0.0, 1.0)
        return (x / m).clamp(0.0, 1.0)
