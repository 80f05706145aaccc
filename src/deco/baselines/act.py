"""ACT: the CVAE loss in training (L1 + KL weight x KL), the prior mean (z = 0) at inference.

ACT samples nothing at inference, so `noise` and `generator` are accepted (the runtime and trainer pass
them to every policy) and unused there. Its checkpoints ask the runtime for temporal ensembling
(`temporal_ensemble_coeff`, 0.01 as the original) unless the caller chooses a replanning queue.
In training the latent's reparameterisation noise (like dropout) comes from each process's own torch
RNG (or `generator`), so unlike the flow noise it is not drawn per global batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

from deco.baselines.base import BaselinePolicy
from deco.constants import ACTION, ACTION_IS_PAD


class ACTPolicy(BaselinePolicy):
    norm_mode = "mean_std"
    one_pass = True

    def __init__(self, model, stats, **kw: Any) -> None:
        kw.setdefault("num_steps", 1)
        super().__init__(model, stats, **kw)
        self.num_steps = 1  # one forward pass per chunk, whatever the training recipe's flow steps
        self.temporal_ensemble_coeff = self.cfg.temporal_ensemble_coeff

    def _inputs(self, batch: Mapping[str, Tensor]) -> dict[str, Tensor | None]:
        inputs = self.model_inputs(batch)  # To = 1: drop the frame dim
        inputs["images"] = inputs["images"][:, 0]  # [B, V, 3, H, W]
        if inputs.get("state") is not None:
            inputs["state"] = inputs["state"][:, 0]  # [B, S]
        return inputs

    def compute_loss(
        self,
        batch: Mapping[str, Tensor],
        *,
        noise: Tensor | None = None,
        t: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """L1 over real chunk steps (per sample, then batch mean) + kl_weight * KL(q(z | a, s) || N(0, I))."""
        del noise, t  # a flow's noise and time have no use here
        cfg = self.cfg
        actions = self.normalizer.normalize_action(batch[ACTION].to(self.device).float())  # [B, T, A]
        is_pad = batch.get(ACTION_IS_PAD)
        is_pad = None if is_pad is None else is_pad.to(self.device)
        inputs = self._inputs(batch)
        mu, logvar = self.model.latent_params(actions, inputs.get("state"), is_pad)  # [B, Z] each
        eps = torch.randn(mu.shape, generator=generator, device=generator.device if generator else None)
        z = mu + (0.5 * logvar).exp() * eps.to(mu)
        pred = self.model(inputs["images"], z, inputs.get("state"), inputs.get("task"))  # [B, T, A]
        err = (pred.float() - actions).abs()
        if is_pad is None:
            l1 = err.mean()
        else:
            keep = (~is_pad).float()[..., None]
            l1 = ((err * keep).sum(dim=(1, 2)) / (keep.sum(dim=(1, 2)) * err.shape[-1]).clamp_min(1)).mean()
        mu32, logvar32 = mu.float(), logvar.float()
        kl = (-0.5 * (1 + logvar32 - mu32.pow(2) - logvar32.exp())).sum(-1).mean()
        loss = l1 + cfg.kl_weight * kl
        return loss, {"loss": loss.detach(), "l1": l1.detach(), "kl": kl.detach()}

    def sample_chunk(self, batch: Mapping[str, Tensor], **kw: Any) -> Tensor:
        """Normalised chunk [B, T, A] with the latent at the prior's mean."""
        inputs = self._inputs(batch)
        b = inputs["images"].shape[0]
        z = torch.zeros(b, self.cfg.latent_dim, device=self.device, dtype=inputs["images"].dtype)
        return self.model(inputs["images"], z, inputs.get("state"), inputs.get("task"))

    def predict_action_chunk(self, batch: Mapping[str, Tensor], **kw: Any) -> Tensor:
        """De-normalised action chunk [B, T, A]."""
        return self.normalizer.unnormalize_action(self.sample_chunk(batch))
