"""Diffusion Policy (and DP.t): DDPM training, DDIM sampling; DECO's rectified flow as an option.

The noise schedule is DP's: 100 training steps with squared-cosine betas (`squaredcos_cap_v2`),
epsilon prediction, clean-sample clipping to [-1, 1] (state and actions are min-max scaled, as DP does),
and deterministic DDIM (eta 0, final alpha 1) over `num_steps` evenly spaced steps at inference (10 in
the paper). The trainer's flow time t in [0, 1) picks the DDPM step k = floor(t * K), so the presets
draw t uniformly (`time_sampling="uniform"`). With `objective="flow"` the U-Net learns DECO's velocity
(deco.flow) and samples by Euler; the step embedding then reads t * K.

The chunk starts at the current frame, as DECO's does (the original predicts from the oldest
observation frame and executes from the current one): the runtime executes it unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import Tensor

from deco.baselines.base import BaselinePolicy
from deco.constants import ACTION, ACTION_IS_PAD
from deco.flow import (
    euler_sample,
    flow_loss,
    get_schedule,
    interpolate,
    make_noise,
    sample_time,
    velocity_target,
)


def cosine_alphas_cumprod(num_steps: int, max_beta: float = 0.999) -> Tensor:
    """alpha-bar of the squared-cosine schedule (Nichol & Dhariwal; diffusers' squaredcos_cap_v2): [K]."""

    def alpha_bar(t: float) -> float:
        return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = torch.tensor(
        [
            min(1 - alpha_bar((i + 1) / num_steps) / alpha_bar(i / num_steps), max_beta)
            for i in range(num_steps)
        ],
        dtype=torch.float64,
    )
    return torch.cumprod(1 - betas, dim=0)


def add_noise(actions: Tensor, noise: Tensor, alpha_bar: Tensor) -> Tensor:
    """x_k = sqrt(a_k) x_0 + sqrt(1 - a_k) eps, alpha_bar [B]."""
    a = alpha_bar.to(actions.dtype)[:, None, None]
    return a.sqrt() * actions + (1 - a).sqrt() * noise


def ddim_timesteps(num_train: int, num_steps: int) -> list[int]:
    """diffusers' "leading" spacing with offset 0: 90, 80, ..., 0 for 10 of 100."""
    if not 1 <= num_steps <= num_train:
        raise ValueError(f"DDIM steps must be in [1, {num_train}], got {num_steps}")
    ratio = num_train // num_steps
    return [i * ratio for i in reversed(range(num_steps))]


def ddim_sample(
    eps_fn: Callable[[Tensor, int], Tensor],
    noise: Tensor,
    alphas_cumprod: Tensor,
    num_steps: int,
    *,
    clip: bool,
) -> Tensor:
    """Deterministic DDIM (eta 0, final alpha 1) from noise to a clean sample in `num_steps` steps.

    eps_fn(x [B, T, A], k) -> the predicted noise at DDPM step k. With `clip`, each step's clean-sample
    estimate is clipped to [-1, 1] (the noise estimate is not recomputed, as in diffusers)."""
    x = noise
    ratio = len(alphas_cumprod) // num_steps
    for k in ddim_timesteps(len(alphas_cumprod), num_steps):
        eps = eps_fn(x, k)
        a = alphas_cumprod[k]
        a_prev = alphas_cumprod[k - ratio] if k - ratio >= 0 else torch.ones_like(a)
        x0 = (x - (1 - a).sqrt() * eps) / a.sqrt()
        if clip:
            x0 = x0.clamp(-1.0, 1.0)
        x = a_prev.sqrt() * x0 + (1 - a_prev).sqrt() * eps
    return x


class DiffusionPolicy(BaselinePolicy):
    norm_mode = "min_max"

    def __init__(self, model, stats, **kw: Any) -> None:
        kw.setdefault("time_sampling", "uniform")
        super().__init__(model, stats, **kw)
        if self.cfg.objective == "ddpm" and self.time_sampling != "uniform":
            raise ValueError(
                f"DDPM training draws its steps from the flow time: time_sampling must be 'uniform' "
                f"(as the dp presets set), got {self.time_sampling!r}"
            )
        if self.cfg.objective == "ddpm" and self.num_steps > self.cfg.num_train_timesteps:
            raise ValueError(
                f"DDIM takes at most the {self.cfg.num_train_timesteps} training timesteps, got "
                f"num_steps={self.num_steps}"
            )
        self.register_buffer(
            "alphas_cumprod", cosine_alphas_cumprod(self.cfg.num_train_timesteps).float(), persistent=False
        )

    def condition(self, batch: Mapping[str, Tensor]) -> Tensor:
        return self.model.condition(**self.model_inputs(batch))  # [B, G]

    # ---- training -----------------------------------------------------------------------------------
    def compute_loss(
        self,
        batch: Mapping[str, Tensor],
        *,
        noise: Tensor | None = None,
        t: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Epsilon MSE (ddpm) or flow loss over real chunk steps. `noise` [B, T, A] and `t` [B] in [0, 1)
        may be given (the trainer draws them per global batch)."""
        cfg = self.cfg
        actions = self.normalizer.normalize_action(batch[ACTION].to(self.device).float())  # [B, T, A]
        b = actions.shape[0]
        if noise is None:
            noise = torch.randn(actions.shape, generator=generator, device=self.device)
        if t is None:
            t = sample_time(b, dist=self.time_sampling, generator=generator, device=self.device)
        noise, t = noise.to(self.device), t.to(self.device)
        cond = self.condition(batch)
        k_max = cfg.num_train_timesteps
        if cfg.objective == "ddpm":
            k = (t * k_max).long().clamp(0, k_max - 1)  # [B]
            pred = self.model(add_noise(actions, noise, self.alphas_cumprod[k]), k.float(), cond)
            target = noise
        else:
            pred = self.model(interpolate(actions, noise, t), t * k_max, cond)
            target = velocity_target(actions, noise)
        is_pad = batch.get(ACTION_IS_PAD)
        loss = flow_loss(pred, target, None if is_pad is None else is_pad.to(self.device))
        return loss, {"loss": loss.detach()}

    # ---- inference ----------------------------------------------------------------------------------
    def sample_chunk(
        self,
        batch: Mapping[str, Tensor],
        *,
        noise: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Normalised action chunk [B, T, A] from noise: DDIM (ddpm) or Euler (flow)."""
        cfg = self.cfg
        cond = self.condition(batch)
        if noise is None:
            shape = (cond.shape[0], cfg.chunk_size, cfg.action_dim)
            noise = make_noise(shape, generator=generator, device=self.device)
        x = noise.to(self.device, torch.float32)  # the sampler's state stays fp32 under autocast
        if cfg.objective == "flow":
            schedule = get_schedule(self.num_steps, cfg.chunk_size, shift=self.schedule_kind == "shifted")
            return euler_sample(lambda x, t: self.model(x, t * cfg.num_train_timesteps, cond), x, schedule)
        eps_fn = lambda x, k: self.model(x, torch.full((x.shape[0],), float(k), device=x.device), cond)  # noqa: E731
        return ddim_sample(eps_fn, x, self.alphas_cumprod, self.num_steps, clip=cfg.clip_sample)

    def predict_action_chunk(self, batch: Mapping[str, Tensor], **kw: Any) -> Tensor:
        """De-normalised action chunk [B, T, A]."""
        return self.normalizer.unnormalize_action(self.sample_chunk(batch, **kw))
