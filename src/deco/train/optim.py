"""Optimiser, learning-rate schedule, EMA and the world-size-independent batch layout."""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator

import torch
from torch import nn

from deco.config import TrainConfig


def make_optimizer(params: list[nn.Parameter], cfg: TrainConfig) -> torch.optim.AdamW:
    """AdamW, fused (one kernel over every tensor) where all parameters are fp32 on a CPU or a CUDA device:
    the same update as the per-tensor loop to rounding, in a fraction of its time for a model of many
    tensors."""
    if not params:
        raise ValueError("no trainable parameters: check the stage and the model's adapters")
    fused = all(p.device.type in ("cpu", "cuda") and p.dtype == torch.float32 for p in params)
    return torch.optim.AdamW(
        params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay, fused=fused or None
    )


def lr_factor(step: int, total_steps: int, cfg: TrainConfig) -> float:
    """Linear warm-up from 0 to lr, then cosine from lr to exactly lr_min at the last step."""
    if step < cfg.warmup_steps:
        return step / cfg.warmup_steps
    span = max(total_steps - cfg.warmup_steps, 1)
    progress = min((step - cfg.warmup_steps) / span, 1.0)
    floor = cfg.lr_min / cfg.lr
    return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress))


def make_scheduler(
    opt: torch.optim.Optimizer, total_steps: int, cfg: TrainConfig
) -> torch.optim.lr_scheduler.LambdaLR:
    return torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, total_steps, cfg))


class EMA:
    """Exponential moving average of the trained weights and of the floating-point buffers.

    BatchNorm running statistics are averaged with the weights (as timm's ModelEmaV2 does): live
    statistics do not match averaged convolutions, and a trunk trained from scratch then loses its
    features. Frozen parameters are copied from the live module at export.
    """

    def __init__(self, module: nn.Module, decay: float) -> None:
        self.decay = decay
        self.module = copy.deepcopy(module).eval().requires_grad_(False)
        self._names = [n for n, p in module.named_parameters() if p.requires_grad]
        self._names += [n for n, b in module.named_buffers() if b.is_floating_point()]
        self._ema = [self._tensors(self.module)[n] for n in self._names]

    @staticmethod
    def _tensors(module: nn.Module) -> dict[str, torch.Tensor]:
        return {**dict(module.named_parameters()), **dict(module.named_buffers())}

    def decay_at(self, step: int) -> float:
        # Warm-up of the decay, (1 + n) / (10 + n): short runs are not dominated by the initial weights.
        return min(self.decay, (1 + step) / (10 + step))

    @torch.no_grad()
    def update(self, module: nn.Module, step: int) -> None:
        live = self._tensors(module)
        torch._foreach_lerp_(self._ema, [live[n].detach() for n in self._names], 1 - self.decay_at(step))

    @torch.no_grad()
    def sync_frozen(self, module: nn.Module) -> None:
        ema_state = self.module.state_dict()
        averaged = set(self._names)
        for k, v in module.state_dict().items():
            if k not in averaged:
                ema_state[k].copy_(v)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {n: t.detach() for n, t in zip(self._names, self._ema)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        missing = sorted(set(self._names) - set(state))
        if missing:
            raise ValueError(f"EMA state lacks {len(missing)} tensors, e.g. {missing[:5]}")
        with torch.no_grad():
            for n, t in zip(self._names, self._ema):
                t.copy_(state[n])


MULTINOMIAL_LIMIT = 2**24  # categories torch.multinomial draws from at most


class StepBatches:
    """Batch indices laid out so that training does not depend on the number of processes.

    Each epoch is a seeded permutation of the samples, cut into global batches of
    batch_size * grad_accum * world_size. Within a global batch, micro-batch m of rank r takes slice
    (m * world + r); a single process with the same global batch sees the same samples per step.

    With `weights` (one non-negative number per sample), an epoch is instead `num_samples` seeded draws
    with replacement, sample i drawn with probability weights[i] / sum(weights): the same number of
    steps per epoch, the same on every rank.
    """

    def __init__(
        self,
        num_samples: int,
        batch_size: int,
        grad_accum: int,
        world_size: int,
        rank: int,
        seed: int,
        weights: torch.Tensor | None = None,
    ) -> None:
        if weights is not None:
            weights = torch.as_tensor(weights, dtype=torch.float64)
            if weights.shape != (num_samples,):
                raise ValueError(
                    f"weights must have one entry per sample ({num_samples}), got {tuple(weights.shape)}"
                )
            if not torch.isfinite(weights).all() or (weights < 0).any() or weights.sum() <= 0:
                raise ValueError("weights must be finite, non-negative and not all zero")
        self.weights = weights
        self.num_samples = num_samples
        self.batch_size, self.grad_accum = batch_size, grad_accum
        self.world_size, self.rank, self.seed = world_size, rank, seed
        self.global_batch = batch_size * grad_accum * world_size
        if num_samples < self.global_batch:
            raise ValueError(
                f"the training set has {num_samples} samples, fewer than one global batch of "
                f"{self.global_batch} (batch_size {batch_size} x grad_accum {grad_accum} x world {world_size})"
            )

    @property
    def steps_per_epoch(self) -> int:
        return self.num_samples // self.global_batch

    def epoch_order(self, epoch: int) -> torch.Tensor:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
        if self.weights is not None:
            if self.num_samples <= MULTINOMIAL_LIMIT:
                return torch.multinomial(self.weights, self.num_samples, replacement=True, generator=g)
            # the same distribution by inverse CDF, beyond what torch.multinomial takes
            cdf = self.weights.cumsum(0)
            u = torch.rand(self.num_samples, generator=g, dtype=torch.float64) * cdf[-1]
            return torch.searchsorted(cdf, u, right=True).clamp_(max=self.num_samples - 1)
        return torch.randperm(self.num_samples, generator=g)

    def micro_batches(self, epoch: int, start_step: int = 0) -> Iterator[list[int]]:
        order = self.epoch_order(epoch)
        for step in range(start_step, self.steps_per_epoch):
            base = step * self.global_batch
            for m in range(self.grad_accum):
                off = base + (m * self.world_size + self.rank) * self.batch_size
                yield order[off : off + self.batch_size].tolist()

    def global_slot(self, micro: int) -> int:
        """Offset of this rank's micro-batch inside the global batch (to slice per-step noise)."""
        return (micro * self.world_size + self.rank) * self.batch_size


class IndexBatches(torch.utils.data.Sampler[list[int]]):
    """One epoch of StepBatches as a DataLoader batch sampler, from a given step (for resume)."""

    def __init__(self, batches: StepBatches, epoch: int, start_step: int) -> None:
        self.batches, self.epoch, self.start_step = batches, epoch, start_step

    def __iter__(self) -> Iterator[list[int]]:
        return self.batches.micro_batches(self.epoch, self.start_step)

    def __len__(self) -> int:
        return (self.batches.steps_per_epoch - self.start_step) * self.batches.grad_accum
