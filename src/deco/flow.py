"""Rectified flow: time sampling, interpolation, loss, schedules and the Euler sampler.

Convention (the reference's): x_t = (1 - t) a + t noise, so t = 0 is data and t = 1 is noise; the
network regresses the velocity dx_t/dt = noise - a. Sampling integrates from t = 1 to t = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Literal

import torch
from torch import Tensor

TimeSampling = Literal["logit_normal", "uniform"]


def sample_time(
    n: int, *, dist: TimeSampling = "logit_normal", generator: torch.Generator | None = None, device=None
) -> Tensor:
    """t per sample: sigmoid(N(0, 1)) (logit-normal, what the reference trains with) or U(0, 1)."""
    if dist == "logit_normal":
        return torch.sigmoid(torch.randn(n, generator=generator, device=device))
    if dist == "uniform":
        return torch.rand(n, generator=generator, device=device)
    raise ValueError(f"unknown time distribution {dist!r}; choose 'logit_normal' or 'uniform'")


def interpolate(actions: Tensor, noise: Tensor, t: Tensor) -> Tensor:
    """x_t = (1 - t) a + t noise, with t [B] broadcast over [B, T, A]."""
    t = t.view(-1, *([1] * (actions.dim() - 1))).to(actions.dtype)
    return (1 - t) * actions + t * noise


def velocity_target(actions: Tensor, noise: Tensor) -> Tensor:
    return noise - actions


def flow_loss(velocity: Tensor, target: Tensor, action_is_pad: Tensor | None = None) -> Tensor:
    """Mean squared error over real (unpadded) chunk steps, averaged per sample, then over the batch.

    Averaging per sample first makes the loss of a batch the mean of the losses of any equal split of
    it, so N processes with batch b train exactly like one process with batch N*b.
    """
    se = (velocity.float() - target.float()).pow(2)  # [B, T, A]
    if action_is_pad is None:
        return se.mean()
    keep = (~action_is_pad).to(se.dtype)[..., None]  # [B, T, 1]
    per_sample = (se * keep).sum(dim=(1, 2)) / (keep.sum(dim=(1, 2)) * se.shape[-1]).clamp_min(1.0)
    return per_sample.mean()


def time_shift(mu: float, t: Tensor) -> Tensor:
    """FLUX time shift e^mu / (e^mu + 1/t - 1), with the ends kept exactly at 0 and 1."""
    shifted = math.exp(mu) / (math.exp(mu) + (1 / t.clamp_min(1e-12) - 1))
    return torch.where(t <= 0, torch.zeros_like(t), shifted)


def shift_mu(seq_len: int, base_shift: float = 0.5, max_shift: float = 1.15) -> float:
    """mu linear in seq_len through (256, base_shift) and (4096, max_shift)."""
    m = (max_shift - base_shift) / (4096 - 256)
    return base_shift + m * (seq_len - 256)


def get_schedule(num_steps: int, seq_len: int, *, shift: bool = True) -> Tensor:
    """N + 1 decreasing times from 1 to 0. DECO passes the chunk size as seq_len (mu about 0.46)."""
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    ts = torch.linspace(1, 0, num_steps + 1, dtype=torch.float64)
    if shift:
        ts = time_shift(shift_mu(seq_len), ts)
    return ts.float()


def euler_sample(
    velocity_fn: Callable[[Tensor, Tensor], Tensor],
    noise: Tensor,
    schedule: Tensor | Sequence[float],
) -> Tensor:
    """Explicit Euler from schedule[0] (=1, noise) to schedule[-1] (=0, data): x += (t_next - t) v(x, t).

    velocity_fn(x [B, T, A], t [B]) -> v [B, T, A]. Draw `noise` with an explicit torch.Generator for
    reproducible chunks. The schedule may be given as floats (the constants of a compiled sampler).
    """
    x = noise
    ts = schedule.tolist() if isinstance(schedule, Tensor) else list(schedule)
    for t_cur, t_next in zip(ts[:-1], ts[1:]):
        t = torch.full((x.shape[0],), t_cur, device=x.device, dtype=torch.float32)
        x = x + (t_next - t_cur) * velocity_fn(x, t)
    return x


def make_noise(
    shape: tuple[int, ...], *, generator: torch.Generator | None = None, device=None, dtype=None
) -> Tensor:
    """Gaussian noise for a chunk, drawn on the CPU from `generator` so that seeds give the same
    chunk on every device."""
    return torch.randn(shape, generator=generator, dtype=torch.float32).to(device=device, dtype=dtype)
