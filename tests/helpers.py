"""Small builders shared by the tests (tiny configs, random inputs, statistics)."""

from __future__ import annotations

import numpy as np
import torch

from deco.config import ModelConfig
from deco.constants import ACTION, ACTION_IS_PAD, OBS_STATE, TASK_INDEX, image_key, tactile_key


def identity_stats(state_dim: int = 28, action_dim: int = 28, taxels: int = 1062) -> dict:
    vec = lambda v, n: [float(v)] * n  # noqa: E731
    return {
        OBS_STATE: {
            "mean": vec(0, state_dim),
            "std": vec(1, state_dim),
            "min": vec(-1, state_dim),
            "max": vec(1, state_dim),
        },
        ACTION: {
            "mean": vec(0, action_dim),
            "std": vec(1, action_dim),
            "min": vec(-1, action_dim),
            "max": vec(1, action_dim),
        },
        tactile_key("left"): {"max": 4095.0, "min": 0.0},
        tactile_key("right"): {"max": 4095.0, "min": 0.0},
    }


def random_batch(cfg: ModelConfig, b: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    h, w = cfg.image_size
    batch = {
        image_key(c): torch.randint(0, 256, (b, 3, h, w), generator=g, dtype=torch.uint8)
        for c in ("left", "right")
    }
    batch[OBS_STATE] = torch.randn(b, cfg.state_dim, generator=g)
    batch[TASK_INDEX] = torch.randint(0, max(cfg.num_tasks, 1), (b,), generator=g)
    for s in ("left", "right"):
        if cfg.tactile == "images":
            th, tw = cfg.tactile_image_size
            batch[tactile_key(s)] = torch.randint(0, 256, (b, 3, th, tw), generator=g, dtype=torch.uint8)
        else:
            batch[tactile_key(s)] = torch.rand(b, 1062, generator=g) * 4095
    batch[ACTION] = torch.randn(b, cfg.chunk_size, cfg.action_dim, generator=g)
    pad = torch.zeros(b, cfg.chunk_size, dtype=torch.bool)
    pad[0, -3:] = True
    batch[ACTION_IS_PAD] = pad
    return batch


def varied_stats(seed: int = 1) -> dict:
    """DECO-50-shaped statistics with a different mean and std per joint, so normalisation matters."""
    g = np.random.default_rng(seed)
    vec = lambda lo, hi: g.uniform(lo, hi, 28).tolist()  # noqa: E731
    return {
        OBS_STATE: {"mean": vec(-1, 1), "std": vec(0.5, 2)},
        ACTION: {"mean": vec(-1, 1), "std": vec(0.5, 2)},
        tactile_key("left"): {"max": 3486.0},
        tactile_key("right"): {"max": 4050.0},
    }


def wake(model: torch.nn.Module, seed: int) -> torch.nn.Module:
    """Randomise every parameter that init left at zero (a fresh DECO's head and tactile values), so that
    the actions depend on every input."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            if not p.any():
                p.copy_(torch.randn(p.shape, generator=g) * 0.05)
    return model


def ran_to_its_end(episode: dict, max_steps: int) -> bool:
    """The policy ran every step, or until the task ended the episode with an outcome of its own (a barely
    trained policy's wild action can jam the lid; which episode does depends on its noise)."""
    ended = episode["steps"] == max_steps or episode["failure"] not in (None, "timeout", "error")
    return episode["error"] is None and ended
