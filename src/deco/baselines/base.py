"""What DP and ACT share with DecoPolicy's interface: normaliser, input preparation, checkpoints.

Batches are keyed as in deco.constants. A policy with observation horizon To > 1 takes the last To
frames of each observation stacked on dim 1 (images [B, To, 3, H, W], state [B, To, S], taxels
[B, To, K]; deco.data.ChunkDataset and deco.runtime.PolicyRuntime build them); with To = 1 the shapes
are DECO's ([B, 3, H, W], [B, S], [B, K]).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from deco.constants import CAMERAS, OBS_STATE, TACTILE_SENSORS, TASK_INDEX, image_key, tactile_key
from deco.data.normalize import Normalizer
from deco.policy import IMAGENET_MEAN, IMAGENET_STD, check_policy_args


class BaselinePolicy(nn.Module):
    """Network + normaliser + inputs. Subclasses add compute_loss / predict_action_chunk."""

    norm_mode = "mean_std"  # how state and actions are scaled (deco.data.normalize.Normalizer)
    one_pass = False  # ACT decodes a chunk in one forward pass: no sampler steps

    def __init__(
        self,
        model: nn.Module,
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
        self.normalizer = Normalizer(
            stats,
            cfg.state_dim,
            cfg.action_dim,
            self.tactile_sensors,
            mode=self.norm_mode,
            tactile_scale=cfg.tactile_scale,
        )
        self.num_steps = num_steps
        self.schedule_kind = schedule
        self.time_sampling = time_sampling
        self.checkpoint_config: dict[str, Any] = {}
        self.register_buffer("img_mean", torch.tensor(IMAGENET_MEAN).view(3, 1, 1), persistent=False)
        self.register_buffer("img_std", torch.tensor(IMAGENET_STD).view(3, 1, 1), persistent=False)

    @property
    def cfg(self):
        return self.model.cfg

    @property
    def device(self) -> torch.device:
        return self.img_mean.device

    # ---- inputs -------------------------------------------------------------------------------------
    def _get(self, batch: Mapping[str, Tensor], key: str, frame_shape: tuple[int, ...]) -> Tensor:
        """batch[key] as [B, To, *frame_shape] on the device (a To = 1 batch may omit the To dim)."""
        if key not in batch:
            raise KeyError(f"batch has no {key!r}; keys: {sorted(batch)}")
        x = batch[key]
        to = self.cfg.obs_horizon
        if to == 1 and x.dim() == len(frame_shape) + 1:
            x = x[:, None]
        if x.dim() != len(frame_shape) + 2 or tuple(x.shape[1:]) != (to, *frame_shape):
            want = ", ".join(str(n) for n in frame_shape)
            raise ValueError(f"{key}: expected [B, {to}, {want}] (last {to} frames), got {list(x.shape)}")
        return x.to(self.device, non_blocking=True)

    def model_inputs(self, batch: Mapping[str, Tensor]) -> dict[str, Tensor | None]:
        """images [B, To, V, 3, H, W] (ImageNet-normalised), state [B, To, S], tactile [B, To, S_tac, K]
        scaled to [0, 1], task [B]."""
        cfg = self.cfg
        h, w = cfg.image_size
        views = [self._get(batch, image_key(c), (3, h, w)) for c in self.cameras]
        x = torch.stack(views, dim=2)  # [B, To, V, 3, H, W]
        x = x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()
        inputs: dict[str, Tensor | None] = {"images": (x - self.img_mean) / self.img_std}
        if cfg.state_dim:
            state = self._get(batch, OBS_STATE, (cfg.state_dim,)).float()
            inputs["state"] = self.normalizer.normalize_state(state)
        if cfg.num_tasks:
            inputs["task"] = batch[TASK_INDEX].to(self.device).long().view(-1)
        if cfg.tactile == "taxels":
            from deco.constants import PAD_LAYOUTS

            k = PAD_LAYOUTS[cfg.tactile_layout].num_taxels
            inputs["tactile"] = torch.stack(
                [
                    self.normalizer.scale_tactile(s, self._get(batch, tactile_key(s), (k,)).float())
                    for s in self.tactile_sensors
                ],
                dim=2,
            )  # [B, To, S_tac, K]
        return inputs

    def forward(self, batch: Mapping[str, Tensor], **kw: Any) -> tuple[Tensor, dict[str, Tensor]]:
        # forward is the training loss, so that DistributedDataParallel hooks the right call.
        return self.compute_loss(batch, **kw)

    def compute_loss(self, batch: Mapping[str, Tensor], **kw: Any) -> tuple[Tensor, dict[str, Tensor]]:
        raise NotImplementedError

    # ---- checkpoints --------------------------------------------------------------------------------
    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        *,
        adapter: str | Path | None = None,
        device: str | torch.device = "cpu",
        num_steps: int | None = None,
    ) -> BaselinePolicy:
        """A policy from a checkpoint directory (baselines have no plug-in adapters); `num_steps` sampler
        steps in place of the training recipe's."""
        from deco.checkpoint import CheckpointError, load_model

        if adapter is not None:
            raise CheckpointError(f"{path} is a {cls.__name__} checkpoint: baselines take no adapter")
        model, cfg, stats = load_model(path)
        data, train = cfg.get("data", {}), cfg.get("train", {})
        policy = cls(
            model,
            stats,
            cameras=data.get("cameras", CAMERAS),
            tactile_sensors=data.get("tactile_sensors", TACTILE_SENSORS),
            num_steps=train.get("num_steps", 5) if num_steps is None else num_steps,
            schedule=train.get("schedule", "shifted"),
            time_sampling=train.get("time_sampling", "logit_normal"),
        )
        policy.checkpoint_config = cfg
        return policy.to(device).eval()
