"""What a policy reads from a raw robot observation: one `Feature` per key, and how a value is checked.

Below the runtime and the exported backends, which both describe and check observations with it; it
imports only deco.constants and numpy.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from deco.constants import OBS_STATE, PAD_LAYOUTS, TASK_INDEX, image_key, tactile_key

_FLOAT_KINDS = "fiu"  # numeric dtypes accepted (and cast to float32) for state and taxels


class ObservationError(ValueError):
    """An observation that does not match the policy's features. `problems` lists every mismatch."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = list(problems)
        super().__init__("observation does not match the policy's features:\n  " + "\n  ".join(problems))


@dataclass(frozen=True)
class Feature:
    """One key of a raw observation: what the policy accepts there."""

    key: str
    kind: str  # "image" (uint8 [H, W, 3], any size), "vector" (numeric [n]) or "index" (int in [0, n))
    size: int = 0  # vector length, or the number of valid indices
    fitted_to: tuple[int, int] | None = None  # (H, W) an image is letterboxed/resized to

    def describe(self) -> dict[str, Any]:
        """Plain (msgpack/JSON-able) description for metadata."""
        if self.kind == "image":
            return {"dtype": "uint8", "shape": [None, None, 3], "fitted_to": list(self.fitted_to or ())}
        if self.kind == "vector":
            return {"dtype": "float32", "shape": [self.size]}
        return {"dtype": "int64", "shape": [], "range": [0, self.size]}

    def check(self, value: Any) -> str | None:
        """None when `value` is acceptable, else what is wrong with it."""
        if self.kind == "index":
            return _check_index(self.key, value, self.size)
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError) as err:
            return f"{self.key}: expected an array, got {type(value).__name__} ({err})"
        if self.kind == "image":
            if arr.ndim != 3 or arr.shape[-1] != 3 or min(arr.shape) < 1:
                hint = (
                    " (channel-first; send height x width x 3)" if arr.ndim == 3 and arr.shape[0] == 3 else ""
                )
                return f"{self.key}: expected an image [H, W, 3], got shape {list(arr.shape)}{hint}"
            if arr.dtype != np.uint8:
                return f"{self.key}: expected dtype uint8 (0-255), got {arr.dtype}"
            return None
        if arr.shape != (self.size,):
            return f"{self.key}: expected shape [{self.size}], got {list(arr.shape)}"
        if arr.dtype.kind not in _FLOAT_KINDS:
            return f"{self.key}: expected a numeric dtype (float32), got {arr.dtype}"
        with np.errstate(over="ignore", invalid="ignore"):
            finite = np.isfinite(arr.astype(np.float32))  # checked as the network will see it
        if not finite.all():
            bad = np.flatnonzero(~finite)
            return (
                f"{self.key}: expected finite values within float32 range, got NaN/inf at indices "
                f"{bad[:8].tolist()} (values {arr[bad[:4]].tolist()})"
            )
        return None


def declared_keys(policy: Any) -> frozenset[str] | None:
    """The observation keys a policy declares with a `features` mapping (deco's PolicyRuntime does), or None
    for a policy that reads the whole observation (a scripted expert)."""
    features = getattr(policy, "features", None)
    return frozenset(features) if isinstance(features, Mapping) else None


def select_keys(obs: dict, keys: frozenset[str] | None) -> dict:
    """`obs` with only `keys` (all of it for None): what a policy that declares them is shown, since the
    simulator always produces touch and a vision-only policy rightly refuses keys it was not trained on."""
    return obs if keys is None else {k: v for k, v in obs.items() if k in keys}


def _check_index(key: str, value: Any, n: int) -> str | None:
    if isinstance(value, np.ndarray) and value.size == 1 and value.ndim <= 1:
        value = value.reshape(()).item() if value.dtype.kind in "iu" else value
    if isinstance(value, np.integer):
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        kind = f"array of {value.dtype}, shape {list(value.shape)}" if isinstance(value, np.ndarray) else None
        return f"{key}: expected an integer, got {kind or type(value).__name__}"
    if not 0 <= value < n:
        return f"{key}: expected an integer in [0, {n}), got {value}"
    return None


def observation_features(net: Any) -> dict[str, Feature]:
    """The raw-observation features of a policy (DecoPolicy, or a baseline with the same `cfg`, `cameras`
    and `tactile_sensors`), keyed by batch key."""
    cfg = net.cfg
    feats = [Feature(image_key(c), "image", fitted_to=tuple(cfg.image_size)) for c in net.cameras]
    if cfg.state_dim:
        feats.append(Feature(OBS_STATE, "vector", cfg.state_dim))
    if cfg.tactile in ("taxels", "coupled"):
        k = PAD_LAYOUTS[cfg.tactile_layout].num_taxels
        feats += [Feature(tactile_key(s), "vector", k) for s in net.tactile_sensors]
    elif cfg.tactile == "images":
        size = tuple(cfg.tactile_image_size)
        feats += [Feature(tactile_key(s), "image", fitted_to=size) for s in net.tactile_sensors]
    if cfg.num_tasks:
        feats.append(Feature(TASK_INDEX, "index", cfg.num_tasks))
    return {f.key: f for f in feats}
