"""DecoPolicy: the network plus normalisation, input preparation, the flow loss and the sampler.

Training and inference go through the same `model_inputs`, so a deployed policy preprocesses exactly
as it was trained. Batches are dicts keyed as in deco.constants; images arrive as uint8 [B, 3, H, W]
already fitted to the model's image size (see deco.data), and become float on the model's device.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from deco.constants import (
    ACTION,
    ACTION_IS_PAD,
    CAMERAS,
    OBS_IMAGE_TOKENS,
    OBS_STATE,
    TACTILE_SENSORS,
    TASK_INDEX,
    image_key,
    tactile_key,
)
from deco.data.normalize import Normalizer
from deco.flow import (
    euler_sample,
    flow_loss,
    get_schedule,
    interpolate,
    make_noise,
    sample_time,
    velocity_target,
)
from deco.model.deco import DECO, Context

IMAGENET_MEAN = (0.485, 0.456, 0.406)
MAX_NUM_STEPS = 100  # Euler steps per chunk; the reference uses 5
IMAGENET_STD = (0.229, 0.224, 0.225)


def check_policy_args(
    cfg: Any, cameras: Sequence[str], tactile_sensors: Sequence[str], num_steps: int, schedule: str
) -> None:
    """What every policy (DECO, DP, ACT) checks of its inputs and sampler settings."""
    if len(cameras) != cfg.num_views:
        raise ValueError(f"model has {cfg.num_views} views, got cameras {list(cameras)}")
    if cfg.uses_tactile and len(tactile_sensors) != cfg.tactile_sensors:
        raise ValueError(f"model has {cfg.tactile_sensors} tactile sensors, got {list(tactile_sensors)}")
    if schedule not in ("shifted", "uniform"):
        raise ValueError(f"unknown schedule {schedule!r}; choose 'shifted' or 'uniform'")
    if type(num_steps) is not int or not 1 <= num_steps <= MAX_NUM_STEPS:  # bool is not a count
        # a checkpoint's train.num_steps sets the cost of every request: bound it
        raise ValueError(f"num_steps must be an integer in [1, {MAX_NUM_STEPS}], got {num_steps!r}")


class DecoPolicy(nn.Module):
    one_pass = False  # a sampler of `num_steps` steps makes each chunk (ACT decodes it in one pass)

    def __init__(
        self,
        model: DECO,
        stats: Mapping[str, Any],
        *,
        cameras: Sequence[str] = CAMERAS,
        tactile_sensors: Sequence[str] = TACTILE_SENSORS,
        num_steps: int = 5,
        schedule: str = "shifted",
        time_sampling: str = "logit_normal",
    ) -> None:
        super().__init__()
        cfg = model.cfg
        check_policy_args(cfg, cameras, tactile_sensors, num_steps, schedule)
        self.model = model
        self.cameras = tuple(cameras)
        self.tactile_sensors = tuple(tactile_sensors) if cfg.uses_tactile else ()
        taxel_sensors = self.tactile_sensors if cfg.tactile in ("taxels", "coupled") else ()
        self.normalizer = Normalizer(
            stats,
            cfg.state_dim,
            cfg.action_dim,
            taxel_sensors,
            tactile_scale=cfg.tactile_scale,
            action_frame=cfg.action_frame,
        )
        self.num_steps = num_steps
        self.schedule_kind = schedule
        self.time_sampling = time_sampling
        self.register_buffer("img_mean", torch.tensor(IMAGENET_MEAN).view(1, 1, 3, 1, 1), persistent=False)
        self.checkpoint_config: dict[str, Any] = {}
        self.register_buffer("img_std", torch.tensor(IMAGENET_STD).view(1, 1, 3, 1, 1), persistent=False)
        # chunk_function compiled by deco.backends.compiled.compile_sampler (backend "torch-compile"), or None
        self.compiled_sampler: Callable[..., Tensor] | None = None

    @property
    def cfg(self):
        return self.model.cfg

    @property
    def device(self) -> torch.device:
        return self.img_mean.device

    def schedule(self) -> Tensor:
        return get_schedule(self.num_steps, self.cfg.chunk_size, shift=self.schedule_kind == "shifted")

    # ---- inputs -------------------------------------------------------------------------------------
    def _images(self, batch: Mapping[str, Tensor], keys: Sequence[str], size: tuple[int, int]) -> Tensor:
        views = []
        for key in keys:
            if key not in batch:
                raise KeyError(f"batch has no {key!r}; keys: {sorted(batch)}")
            img = batch[key]
            if img.dim() != 4 or img.shape[1] != 3 or tuple(img.shape[-2:]) != tuple(size):
                raise ValueError(f"{key}: expected [B, 3, {size[0]}, {size[1]}], got {list(img.shape)}")
            views.append(img)
        x = torch.stack(views, dim=1).to(self.device, non_blocking=True)  # [B, V, 3, H, W]
        x = x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()
        return (x - self.img_mean) / self.img_std

    def model_inputs(self, batch: Mapping[str, Tensor]) -> dict[str, Tensor | None]:
        cfg = self.cfg
        dev = self.device
        inputs: dict[str, Tensor | None] = {}
        if OBS_IMAGE_TOKENS in batch:  # a frozen trunk's cached tokens (deco.train.token_cache)
            inputs["image_tokens"] = batch[OBS_IMAGE_TOKENS].to(dev).float()
        else:
            inputs["images"] = self._images(batch, [image_key(c) for c in self.cameras], cfg.image_size)
        if cfg.state_dim:
            inputs["state"] = self.normalizer.normalize_state(batch[OBS_STATE].to(dev).float())
        if cfg.num_tasks:
            inputs["task"] = batch[TASK_INDEX].to(dev).long().view(-1)
        if cfg.tactile in ("taxels", "coupled"):
            inputs["tactile"] = torch.stack(
                [
                    self.normalizer.scale_tactile(s, batch[tactile_key(s)].to(dev).float())
                    for s in self.tactile_sensors
                ],
                dim=1,
            )  # [B, S_tac, K]
        elif cfg.tactile == "images":
            inputs["tactile"] = self._images(
                batch, [tactile_key(s) for s in self.tactile_sensors], cfg.tactile_image_size
            )
        return inputs

    @torch.no_grad()
    def image_tokens(self, batch: Mapping[str, Tensor]) -> Tensor:
        """The image tokenizer's output [B, L_img, D] for a batch's uint8 camera images."""
        images = self._images(batch, [image_key(c) for c in self.cameras], self.cfg.image_size)
        return self.model.img_tokens(images)[0]

    # ---- training -----------------------------------------------------------------------------------
    def compute_loss(
        self,
        batch: Mapping[str, Tensor],
        *,
        noise: Tensor | None = None,
        t: Tensor | None = None,
        generator: torch.Generator | None = None,
        state_noise: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Flow-matching loss of a batch. `noise` [B, T, A] and `t` [B] may be given (the trainer draws
        them per global batch so that results do not depend on the number of processes); `state_noise`
        [B, state_dim] is added to the normalised observed state (TrainConfig.state_noise)."""
        actions = self.normalizer.normalize_action(
            batch[ACTION].to(self.device).float(), batch.get(OBS_STATE)
        )  # [B, T, A]
        b = actions.shape[0]
        if noise is None:
            noise = torch.randn(actions.shape, generator=generator, device=self.device)
        if t is None:
            t = sample_time(b, dist=self.time_sampling, generator=generator, device=self.device)
        noise, t = noise.to(self.device), t.to(self.device)
        x_t = interpolate(actions, noise, t)
        inputs = self.model_inputs(batch)
        if state_noise is not None and inputs.get("state") is not None:
            inputs["state"] = inputs["state"] + state_noise.to(self.device)
        velocity = self.model(x_t, t, **inputs)
        is_pad = batch.get(ACTION_IS_PAD)
        loss = flow_loss(
            velocity, velocity_target(actions, noise), None if is_pad is None else is_pad.to(self.device)
        )
        return loss, {"loss": loss.detach()}

    def forward(self, batch: Mapping[str, Tensor], **kw: Any) -> tuple[Tensor, dict[str, Tensor]]:
        # forward is the training loss, so that DistributedDataParallel hooks the right call.
        return self.compute_loss(batch, **kw)

    # ---- inference ----------------------------------------------------------------------------------
    def encode(self, batch: Mapping[str, Tensor]) -> Context:
        return self.model.encode(**self.model_inputs(batch))

    def sample_chunk(
        self,
        batch: Mapping[str, Tensor],
        *,
        noise: Tensor | None = None,
        generator: torch.Generator | None = None,
        context: Context | None = None,
    ) -> Tensor:
        """Normalised action chunk [B, T, A] by Euler integration from noise (t=1) to data (t=0)."""
        if self.compiled_sampler is not None and context is None:
            inputs = self.model_inputs(batch)
            if noise is None:
                b = next(v for v in inputs.values() if v is not None).shape[0]
                noise = self._noise(b, generator)
            return self.compiled_sampler(self.model, inputs, noise.to(self.device), self.schedule().tolist())
        ctx = context if context is not None else self.encode(batch)
        if noise is None:
            noise = self._noise(ctx.img.shape[0], generator)
        return euler_sample(
            lambda x, t: self.model.velocity(ctx, x, t), noise.to(self.device), self.schedule()
        )

    def _noise(self, b: int, generator: torch.Generator | None) -> Tensor:
        return make_noise(
            (b, self.cfg.chunk_size, self.cfg.action_dim), generator=generator, device=self.device
        )

    def predict_action_chunk(self, batch: Mapping[str, Tensor], **kw: Any) -> Tensor:
        """De-normalised action chunk [B, T, A]."""
        return self.normalizer.unnormalize_action(self.sample_chunk(batch, **kw), batch.get(OBS_STATE))

    # ---- checkpoints --------------------------------------------------------------------------------
    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        *,
        adapter: str | Path | None = None,
        device: str | torch.device = "cpu",
        num_steps: int | None = None,
    ) -> DecoPolicy:
        """A policy from a checkpoint directory, optionally with a plug-in adapter directory on top;
        `num_steps` Euler steps per chunk in place of the training recipe's."""
        from deco.checkpoint import load_model, load_with_adapter

        model, cfg, stats = load_with_adapter(path, adapter) if adapter else load_model(path)
        data, train = cfg.get("data", {}), cfg.get("train", {})
        policy = cls(
            model,
            stats,
            cameras=data.get("cameras", CAMERAS),
            tactile_sensors=data.get("tactile_sensors", TACTILE_SENSORS),
            num_steps=train.get("num_steps", 5) if num_steps is None else num_steps,
            schedule=train.get("schedule", "shifted"),
        )
        policy.checkpoint_config = cfg
        return policy.to(device).eval()
