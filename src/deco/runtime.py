"""Policy: a checkpoint turned into actions, one raw robot observation at a time.

A raw observation is a dict of numpy values keyed as in deco.constants:

    observation.images.<cam>     uint8 [H, W, 3] at the camera's own size (fitted here as in training)
    observation.state            float [S]
    observation.tactile.<s>      float/int [K] raw taxels (or uint8 [h, w, 3] for image tactile)
    task_index                   int

It is checked against the checkpoint's features (names, shapes, dtypes, finite values), prepared exactly
as training prepared it (deco.data.transforms fits the images; DecoPolicy normalises), and sampled into
a de-normalised chunk [T, A]. `select_action` adds the action queue a 30 Hz control loop wants:

    replanning   a new chunk every `n_action_steps` executed actions
    stride       execute every `action_stride`-th action of a chunk (chunk[::stride])
    ensembling   ACT-style: a new chunk every step; each step's action is the weighted mean of every
                 chunk that covers it, weight exp(-coeff * i), i = 0 for the oldest chunk
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deco.constants import FPS, OBS_STATE, PAD_LAYOUTS, TASK_INDEX, image_key, tactile_key
from deco.data.transforms import prepare_image
from deco.policy import DecoPolicy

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
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            bad = np.flatnonzero(~np.isfinite(arr))
            return f"{self.key}: expected finite values, got NaN/inf at indices {bad[:8].tolist()}"
        return None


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


def observation_features(net: DecoPolicy, resize: str) -> dict[str, Feature]:
    """The raw-observation features of a policy network, keyed by batch key."""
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


class TemporalEnsembler:
    """ACT's temporal ensemble, computed online: O(L) memory instead of every past chunk.

    Each slot keeps the running weighted mean of the predictions that cover it and their count c; a new
    prediction for that slot is the (c+1)-th, with weight exp(-coeff * c) (the oldest has weight 1).
    """

    def __init__(self, coeff: float, horizon: int) -> None:
        self.coeff = float(coeff)
        self.weights = np.exp(-self.coeff * np.arange(horizon))  # [L]
        self.cum_weights = np.cumsum(self.weights)  # [L]
        self.reset()

    def reset(self) -> None:
        self._mean: np.ndarray | None = None  # [L-1, A] float64, slot 0 = the next step
        self._count: np.ndarray | None = None  # [L-1] int

    def update(self, plan: np.ndarray) -> np.ndarray:
        """Fold in the plan [L, A] made at this step; return this step's action [A]."""
        plan = plan.astype(np.float64)
        if self._mean is None:
            mean, count = plan, np.ones(len(plan), dtype=np.int64)
        else:
            n, c = len(self._mean), self._count
            old = (self._mean * self.cum_weights[c - 1, None] + plan[:n] * self.weights[c, None]) / (
                self.cum_weights[c, None]
            )
            mean = np.concatenate([old, plan[n:]])
            count = np.concatenate([c + 1, np.ones(len(plan) - n, dtype=np.int64)])
        self._mean, self._count = mean[1:], count[1:]
        return mean[0].astype(np.float32)


class Policy:
    """A DecoPolicy network plus raw-observation checks, image fitting, seeding and the action queue.

    Several Policies may share one network (`session()`): each keeps its own queue and random stream,
    which is how the server gives every client its own action state.
    """

    def __init__(
        self,
        net: DecoPolicy,
        *,
        n_action_steps: int | None = None,
        action_stride: int = 1,
        temporal_ensemble_coeff: float | None = None,
        seed: int | None = None,
        resize: str | None = None,
        adapter_sha256: str | None = None,
    ) -> None:
        cfg = net.cfg
        if cfg.prompt_dim:
            raise ValueError(
                f"this checkpoint attends to language prompts (prompt_dim={cfg.prompt_dim}); the runtime has "
                "no prompt encoder yet, so it cannot serve it"
            )
        ckpt = net.checkpoint_config
        resize = (
            resize or ckpt.get("data", {}).get("resize") or ckpt.get("train", {}).get("resize") or "letterbox"
        )
        if resize not in ("letterbox", "resize"):
            raise ValueError(f"unknown resize mode {resize!r}; choose 'letterbox' or 'resize'")
        if action_stride < 1:
            raise ValueError(f"action_stride must be >= 1, got {action_stride}")
        plan_len = len(range(0, cfg.chunk_size, action_stride))  # actions of one chunk at this stride
        if temporal_ensemble_coeff is not None:
            if n_action_steps not in (None, 1):
                raise ValueError(
                    f"temporal ensembling replans every step: n_action_steps must be 1, got {n_action_steps}"
                )
            n_action_steps = 1
        elif n_action_steps is None:
            n_action_steps = max(1, plan_len // 2)  # 16 of 32 for DECO-50
        if not 1 <= n_action_steps <= plan_len:
            raise ValueError(
                f"n_action_steps must be in [1, {plan_len}] (chunk {cfg.chunk_size} at stride {action_stride}), "
                f"got {n_action_steps}"
            )
        self.net = net
        self.resize = resize
        self.n_action_steps = n_action_steps
        self.action_stride = action_stride
        self.temporal_ensemble_coeff = temporal_ensemble_coeff
        self.seed = seed
        self.adapter_sha256 = adapter_sha256
        self.features = observation_features(net, resize)
        self._generator = torch.Generator().manual_seed(seed) if seed is not None else None
        self._queue: deque[np.ndarray] = deque()
        self._ensembler = (
            TemporalEnsembler(temporal_ensemble_coeff, plan_len)
            if temporal_ensemble_coeff is not None
            else None
        )

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        adapter: str | Path | None = None,
        *,
        device: str | torch.device = "cpu",
        n_action_steps: int | None = None,
        action_stride: int = 1,
        temporal_ensemble_coeff: float | None = None,
        seed: int | None = None,
    ) -> Policy:
        """Load a checkpoint directory (and optionally a plug-in adapter directory on top).

        n_action_steps=None replans after half the (strided) chunk: 16 of 32 for DECO-50."""
        from deco.checkpoint import read_json

        net = DecoPolicy.from_checkpoint(path, adapter=adapter, device=device)
        adapter_sha = (
            read_json(Path(adapter) / "adapter_config.json").get("adapter_sha256") if adapter else None
        )
        return cls(
            net,
            n_action_steps=n_action_steps,
            action_stride=action_stride,
            temporal_ensemble_coeff=temporal_ensemble_coeff,
            seed=seed,
            adapter_sha256=adapter_sha,
        )

    def session(self) -> Policy:
        """A Policy sharing this one's network and settings, with a fresh queue and its own random stream
        (seeded like this one was)."""
        other = copy.copy(self)
        other._generator = torch.Generator().manual_seed(self.seed) if self.seed is not None else None
        other._queue = deque()
        other._ensembler = copy.deepcopy(self._ensembler)
        other.reset()
        return other

    # ---- observations -------------------------------------------------------------------------------
    def check_observation(self, obs: Mapping[str, Any]) -> None:
        """Raise ObservationError listing every key that is missing, unexpected or malformed."""
        if not isinstance(obs, Mapping):
            raise ObservationError([f"expected a dict of features, got {type(obs).__name__}"])
        problems = [
            f"missing key {key!r} ({_describe(f)})" for key, f in self.features.items() if key not in obs
        ]
        problems += [
            f"unexpected key {key!r}; this policy takes {sorted(self.features)}"
            for key in obs
            if key not in self.features
        ]
        problems += [
            p for key, f in self.features.items() if key in obs and (p := f.check(obs[key])) is not None
        ]
        if problems:
            raise ObservationError(problems)

    def to_batch(self, obs: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """A checked raw observation -> a batch of one, as training batches are (images fitted, uint8 CHW)."""
        self.check_observation(obs)
        batch: dict[str, torch.Tensor] = {}
        for key, f in self.features.items():
            value = obs[key]
            if f.kind == "image":
                img = prepare_image(np.asarray(value), f.fitted_to, self.resize)  # type: ignore[arg-type]
                img = np.require(img, dtype=np.uint8, requirements=["C", "W"])
                batch[key] = torch.from_numpy(img).permute(2, 0, 1)[None]  # [1, 3, H, W]
            elif f.kind == "vector":
                batch[key] = torch.from_numpy(np.array(value, dtype=np.float32))[None]  # [1, n]
            else:
                batch[key] = torch.tensor([int(np.asarray(value).reshape(()))], dtype=torch.int64)  # [1]
        return batch

    # ---- actions ------------------------------------------------------------------------------------
    def predict_action_chunk(
        self,
        obs: Mapping[str, Any],
        *,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> np.ndarray:
        """De-normalised action chunk (T, A) float32 for one raw observation. The starting noise is
        `noise` (T, A) when given, else drawn from `generator`, else from this policy's seeded stream,
        else from torch's global RNG."""
        batch = self.to_batch(obs)
        with torch.inference_mode():
            chunk = self.net.predict_action_chunk(
                batch,
                generator=generator if generator is not None else self._generator,
                noise=None if noise is None else noise[None],
            )  # [1, T, A]
        return chunk[0].float().cpu().numpy()

    def plan(self, chunk: np.ndarray) -> np.ndarray:
        """The actions of a chunk that are executed, in order: chunk[::action_stride]."""
        return chunk[:: self.action_stride]

    def select_action(self, obs: Mapping[str, Any]) -> np.ndarray:
        """The action (A,) to execute now. Samples a chunk when the queue is empty (or every step when
        temporal ensembling is on); otherwise the observation is not used (nor checked)."""
        if self._ensembler is not None:
            return self._ensembler.update(self.plan(self.predict_action_chunk(obs)))
        if not self._queue:
            self._queue.extend(self.plan(self.predict_action_chunk(obs))[: self.n_action_steps])
        return self._queue.popleft()

    def reset(self) -> None:
        """Start a new episode: empty the queue and ensemble, and rewind the seeded random stream so that a
        seeded episode is reproducible."""
        self._queue.clear()
        if self._ensembler is not None:
            self._ensembler.reset()
        if self._generator is not None:
            self._generator.manual_seed(self.seed)

    # ---- description --------------------------------------------------------------------------------
    @property
    def metadata(self) -> dict[str, Any]:
        """What a client needs to talk to this policy; plain values only (msgpack/JSON-able)."""
        cfg, ckpt = self.net.cfg, self.net.checkpoint_config
        data = ckpt.get("data", {})
        return {
            "policy": "deco",
            "preset": ckpt.get("preset"),
            "checkpoint_sha256": ckpt.get("weights_sha256"),
            "adapter_sha256": self.adapter_sha256,
            "features": {key: f.describe() for key, f in self.features.items()},
            "action_shape": [cfg.chunk_size, cfg.action_dim],
            "action_dtype": "float32",
            "chunk_size": cfg.chunk_size,
            "action_dim": cfg.action_dim,
            "fps": data.get("fps", FPS),
            "cameras": list(self.net.cameras),
            "tactile_sensors": list(self.net.tactile_sensors),
            "tactile": cfg.tactile,
            "image_size": list(cfg.image_size),
            "resize": self.resize,
            "num_tasks": cfg.num_tasks,
            "num_steps": self.net.num_steps,
            "n_action_steps": self.n_action_steps,
            "action_stride": self.action_stride,
            "temporal_ensemble_coeff": self.temporal_ensemble_coeff,
        }


def _describe(f: Feature) -> str:
    d = f.describe()
    return f"{d['dtype']} {d['shape']}"
