"""One trainer for every stage: vision, plug-in (frozen base + tactile adapter) and from scratch.

Single process by default; `torchrun --nproc_per_node N -m deco train ...` runs DDP (NCCL on GPUs,
gloo on CPUs). The global batch is batch_size x grad_accum x world_size, and the batch order and the
flow noise are drawn per global batch, so a run does not depend on how many processes share it.
Learning rate: the recipe's lr is for its global batch; when you change the global batch, scale lr
linearly with it (e.g. lr 1e-4 at 1024 -> 1.25e-5 at 128) and keep the warm-up in steps.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel

from deco.baselines.policies import build_network, make_policy
from deco.checkpoint import (
    clear_staging,
    load_model,
    read_checkpoint_config,
    read_json,
    save_adapter,
    save_checkpoint,
    write_json,
)
from deco.config import ModelConfig, TrainConfig, to_dict
from deco.constants import ACTION, ACTION_IS_PAD, ACTION_RELATIVE, tactile_key
from deco.flow import sample_time
from deco.model import count_parameters, is_plugin_parameter, mark_trainable
from deco.policy import DecoPolicy
from deco.train.distributed import World, any_flag, barrier, broadcast_object, init_world, shutdown
from deco.train.logger import RunLogger
from deco.train.optim import EMA, IndexBatches, StepBatches, make_optimizer, make_scheduler
from deco.train.state import load_training_state, save_training_state


def autocast(device: torch.device, precision: str):
    """The forward pass's autocast context for TrainConfig.precision on `device`."""
    if precision == "bf16" or (precision == "auto" and device.type == "cuda"):
        return torch.autocast(device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


@dataclass(frozen=True)
class RunSpec:
    """What `deco train` was asked to do."""

    preset: str  # preset name (recorded in the run)
    model: ModelConfig  # resolved network config
    train: TrainConfig  # resolved optimisation config
    data: str  # dataset root
    out: Path  # run directory
    steps: int | None = None  # optimiser steps; or
    epochs: int | None = None  # passes over the training episodes
    init_from: str | None = None  # checkpoint to start from (required for the plug-in stage)
    resume: bool = False  # continue the run in `out` from its latest checkpoint
    device: str = "auto"  # auto | cpu | cuda
    skip_bad: bool = False  # skip and report bad episodes instead of failing
    camera_keys: str | None = None  # LeRobot features read as cameras, KEY[=NAME],... (None: the defaults)
    tactile_keys: str | None = None  # LeRobot features read as tactile sensors, KEY[=NAME],...
    progress: bool = True  # show a progress bar


def seed_everything(seed: int) -> None:
    """Seed torch, numpy and Python's `random` (all three are saved in and restored from checkpoints)."""
    import random

    import numpy as np

    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def _loader_seed(seed: int, rank: int, epoch: int) -> int:
    return (seed * 1_000_003 + rank * 7_919 + epoch) % 2**63


def _noise_for_step(seed: int, step: int, global_batch: int, chunk: int, action_dim: int, dist: str):
    g = torch.Generator().manual_seed(seed * 7919 + step)
    noise = torch.randn(global_batch, chunk, action_dim, generator=g)
    return noise, sample_time(global_batch, dist=dist, generator=g)


def _state_noise_for_step(
    seed: int, step: int, global_batch: int, state_dim: int, std: float
) -> torch.Tensor:
    """TrainConfig.state_noise's draw for one step's global batch [B, state_dim], from a stream of its own."""
    g = torch.Generator().manual_seed((seed * 7919 + step) ^ 0x57A7E)
    return std * torch.randn(global_batch, state_dim, generator=g)


class Trainer:
    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        self.world: World = init_world(spec.device)
        self.cfg = spec.train
        self.out = spec.out
        self.ckpt_dir = self.out / "checkpoints"
        seed_everything(self.cfg.seed + self.world.rank)
        self._stop = False

    # ---- set-up -------------------------------------------------------------------------------------
    def _data(self) -> None:
        from deco.data import ChunkDataset, open_dataset, split_episodes
        from deco.data.stats import compute_stats

        spec, cfg, mcfg = self.spec, self.cfg, self.spec.model
        keys = {
            k: v for k, v in (("camera_keys", spec.camera_keys), ("tactile_keys", spec.tactile_keys)) if v
        }
        self.source = open_dataset(spec.data, skip_bad=spec.skip_bad, **keys)
        src = self.source
        # Tactile images (GelSight-like) are sensors of their own kind; taxel presets count taxel arrays.
        tactile = src.tactile_images if mcfg.tactile == "images" else src.tactile_sensors
        if len(src.cameras) != mcfg.num_views:
            raise ValueError(
                f"the preset expects {mcfg.num_views} views, the dataset has cameras {list(src.cameras)}: "
                f"train with --set num_views={len(src.cameras)}"
            )
        if (src.state_dim, src.action_dim) != (mcfg.state_dim or src.state_dim, mcfg.action_dim):
            raise ValueError(
                f"the preset expects state {mcfg.state_dim} / action {mcfg.action_dim}, the dataset has "
                f"{src.state_dim} / {src.action_dim}: train with --set state_dim={src.state_dim} "
                f"--set action_dim={src.action_dim}"
            )
        if mcfg.num_tasks and max(src.episode_tasks, default=0) >= mcfg.num_tasks:
            raise ValueError(
                f"the dataset has task index {max(src.episode_tasks)}, the preset embeds {mcfg.num_tasks} "
                f"tasks: train with --set num_tasks={max(src.episode_tasks) + 1}"
            )
        if mcfg.uses_tactile and len(tactile) != mcfg.tactile_sensors:
            raise ValueError(
                f"the preset needs {mcfg.tactile_sensors} tactile sensors ({mcfg.tactile}), the dataset has "
                f"{list(tactile)}: train with --set tactile_sensors={len(tactile)}"
            )
        self.train_eps, self.val_eps = split_episodes(src.num_episodes, cfg.val_fraction, seed=cfg.seed + 42)
        kw = dict(image_size=mcfg.image_size, resize=cfg.resize, seed=cfg.seed, obs_horizon=mcfg.obs_horizon)
        if mcfg.tactile == "images":
            kw["tactile_image_size"] = mcfg.tactile_image_size
        self.train_set = ChunkDataset(src, self.train_eps, mcfg.chunk_size, augment=cfg.augment, **kw)
        self.val_set = (
            ChunkDataset(src, self.val_eps, mcfg.chunk_size, augment=False, **kw) if self.val_eps else None
        )
        stats = None
        if self.base_stats is not None:
            stats = dict(self.base_stats)  # the frozen base was trained with these: keep them
        relative = getattr(mcfg, "action_frame", "absolute") == "state"  # the baselines' are absolute
        if (
            stats is None
            or any(tactile_key(s) not in stats for s in src.tactile_sensors)
            or (relative and ACTION_RELATIVE not in stats)
        ):
            horizon = mcfg.chunk_size if relative else None
            fresh = (
                compute_stats(src, episodes=self.train_eps, relative_horizon=horizon)
                if self.world.is_main
                else None
            )
            fresh = broadcast_object(fresh, self.world)
            stats = {**fresh, **(stats or {})}
        self.stats = stats

    def _model(self) -> None:
        spec, mcfg = self.spec, self.spec.model
        self.base_hash: str | None = None
        model = build_network(mcfg)  # DECO, DP or ACT (the config's `policy`)
        if spec.init_from:
            base, base_cfg, base_stats = load_model(spec.init_from)
            self.base_hash = read_checkpoint_config(spec.init_from)["weights_sha256"]
            if self.cfg.stage == "plugin":
                frame = base_cfg["model"].get("action_frame", "absolute")
                if frame != getattr(mcfg, "action_frame", "absolute"):
                    raise ValueError(
                        f"{spec.init_from} predicts actions in frame {frame!r}, preset {spec.preset} in "
                        f"{mcfg.action_frame!r}: a plug-in must keep its base's actions"
                    )
                missing, unexpected = model.load_state_dict(base.state_dict(), strict=False)
                wrong = [k for k in missing if not is_plugin_parameter(k)]
                if unexpected or wrong:
                    raise ValueError(
                        f"{spec.init_from} is not a vision base of preset {spec.preset}: unexpected {unexpected[:8]}, "
                        f"missing {wrong[:8]}"
                    )
            else:
                model.load_state_dict(base.state_dict())
            self.base_stats = base_stats
        elif self.cfg.stage == "plugin":
            raise ValueError("the plug-in stage needs --init-from a vision checkpoint")
        else:
            self.base_stats = None
        self.trainable = mark_trainable(model, self.cfg.stage)
        self.model = model

    def setup(self) -> None:
        self._model()
        self._data()
        spec, cfg, w = self.spec, self.cfg, self.world
        cams = self.source.cameras
        images = self.spec.model.tactile == "images"
        sensors = self.source.tactile_images if images else self.source.tactile_sensors
        self.policy = make_policy(
            self.model,
            self.stats,
            cameras=cams,
            tactile_sensors=sensors or ("left", "right"),
            num_steps=cfg.num_steps,
            schedule=cfg.schedule,
            time_sampling=cfg.time_sampling,
        ).to(w.device)
        if cfg.state_noise > 0 and not isinstance(self.policy, DecoPolicy):
            raise ValueError(
                f"state_noise is for DECO's policies; {type(self.policy).__name__} has no state noise"
            )
        weights = self._contact_weights()  # from the taxels, before the token cache wraps the set
        if cfg.stage == "plugin" and cfg.token_cache and not cfg.augment:
            self._cache_image_tokens()
        if w.distributed and w.device.type == "cuda":
            # Batch statistics over the global batch, so N GPUs train like one. (SyncBatchNorm needs GPUs:
            # on CPU/gloo each process normalises its own micro-batch.)
            self.policy = torch.nn.SyncBatchNorm.convert_sync_batchnorm(self.policy)
        self.policy.train()
        params = [p for p in self.policy.parameters() if p.requires_grad]
        self.optimizer = make_optimizer(params, cfg)
        self.batches = StepBatches(
            len(self.train_set), cfg.batch_size, cfg.grad_accum, w.size, w.rank, cfg.seed, weights=weights
        )
        self.total_steps = spec.steps or (spec.epochs or 1) * self.batches.steps_per_epoch
        self.scheduler = make_scheduler(self.optimizer, self.total_steps, cfg)
        self.ema = EMA(self.policy, cfg.ema_decay) if cfg.ema_decay > 0 else None
        if cfg.compile:  # after the EMA's copy, which stays eager (it only validates and exports)
            backends = torch._dynamo.list_backends(exclude_tags=())
            if cfg.compile not in backends:
                raise ValueError(
                    f"compile={cfg.compile!r} is not a torch.compile backend; choose one of {backends}"
                )
            self.model.compile(backend=cfg.compile)
        self.ddp = (
            DistributedDataParallel(
                self.policy, device_ids=[w.local_rank] if w.device.type == "cuda" else None, static_graph=True
            )
            if w.distributed
            else None
        )
        self.step, self.epoch, self.step_in_epoch, self.best = 0, 0, 0, float("inf")
        if spec.resume:
            self._restore()
        if w.is_main:
            self.out.mkdir(parents=True, exist_ok=True)
            write_json(self.out / "config.json", self.run_config())
            write_json(self.out / "stats.json", self.stats)
        self.logger = RunLogger(self.out, enabled=w.is_main, wandb=cfg.wandb, config=self.run_config())

    def _contact_weights(self) -> torch.Tensor | None:
        """Each training sample's weight in the epoch's draws: contact_weight at and near contact events,
        1 elsewhere (None: every sample once per epoch)."""
        cfg = self.cfg
        self.contact_frames = None
        if cfg.contact_weight == 1.0:
            return None
        events = self.train_set.contact_events(cfg.contact_change, cfg.contact_margin)
        if not events.any():
            raise ValueError(
                f"contact_weight={cfg.contact_weight}: the pads' reading never changes by more than "
                f"contact_change={cfg.contact_change} in the training episodes; there is no contact to oversample"
            )
        self.contact_frames = n = int(events.sum())
        if self.world.is_main:
            drawn = cfg.contact_weight * n / (cfg.contact_weight * n + len(events) - n)
            print(
                f"contact oversampling: {n} of {len(events)} training frames at or within {cfg.contact_margin} "
                f"of a contact event, weight {cfg.contact_weight:g}: {100 * drawn:.0f}% of the draws"
            )
        return torch.from_numpy(np.where(events, cfg.contact_weight, 1.0))

    def _cache_image_tokens(self) -> None:
        """The frozen trunk's image tokens, computed once per frame (deco.train.token_cache)."""
        from deco.train.token_cache import cached_dataset

        policy, w = self.policy, self.world
        policy.eval()  # the frozen trunk's BatchNorm runs in eval mode in this stage anyway
        for name in ("train_set", "val_set"):
            ds = getattr(self, name)
            if ds is None:
                continue
            if w.distributed and not w.is_main:
                barrier(w)  # the main process computes and writes the cache first
            ds = cached_dataset(
                ds,
                policy.image_tokens,
                policy.model.img_tokens,
                self.cfg.token_cache_dir or None,
                log=print if w.is_main else (lambda _msg: None),
            )
            if w.distributed and w.is_main:
                barrier(w)
            setattr(self, name, ds)

    def run_config(self) -> dict[str, Any]:
        spec = self.spec
        return {
            "preset": spec.preset,
            "model": to_dict(spec.model),
            "train": to_dict(self.cfg),
            "data": spec.data,
            "camera_keys": spec.camera_keys,
            "tactile_keys": spec.tactile_keys,
            "init_from": spec.init_from,
            "steps": self.total_steps,
            "world_size": self.world.size,
            "global_batch": self.batches.global_batch,
            "contact_frames": self.contact_frames,
            "train_episodes": self.train_eps,
            "val_episodes": self.val_eps,
            "params_total": count_parameters(self.model),
            "params_trainable": count_parameters(self.model, trainable_only=True),
        }

    def data_info(self) -> dict[str, Any]:
        src = self.source
        return {
            "cameras": list(src.cameras),
            "tactile_sensors": list(
                src.tactile_images if self.spec.model.tactile == "images" else src.tactile_sensors
            ),
            "tactile_images": list(src.tactile_images),
            "fps": src.fps,
            "resize": self.cfg.resize,
            "task_names": list(src.task_names),
            "source": self.spec.data,
        }

    # ---- checkpoints ------------------------------------------------------------------------------
    def export_state(self) -> dict[str, torch.Tensor]:
        if self.ema is None:
            return self.model.state_dict()
        self.ema.sync_frozen(self.policy)
        return self.ema.module.model.state_dict()

    def save(self, reason: str = "periodic") -> Path | None:
        barrier(self.world)
        path = None
        if self.world.is_main:
            path = self.ckpt_dir / f"step_{self.step:07d}"
            ts = self.ckpt_dir / f".training_state_{self.step:07d}.tmp"
            clear_staging(self.ckpt_dir)  # what killed saves left: staged steps and training states
            save_training_state(
                ts,
                weights=self.model.state_dict(),
                ema=self.ema.state_dict() if self.ema else None,
                optimizer=self.optimizer,
                scheduler=self.scheduler,
                progress={
                    "step": self.step,
                    "epoch": self.epoch,
                    "step_in_epoch": self.step_in_epoch,
                    "best": self.best,
                    "reason": reason,
                },
            )
            self._write(path, self.out / "adapter", training_state=ts)
            write_json(self.ckpt_dir / "latest.json", {"step": self.step, "path": path.name})
            self._prune()
        barrier(self.world)
        return path

    def _prune(self) -> None:
        done = sorted(p for p in self.ckpt_dir.glob("step_*") if p.is_dir())
        for old in done[: -self.cfg.keep_last]:
            shutil.rmtree(old, ignore_errors=True)

    def _restore(self) -> None:
        path = latest_checkpoint(self.out)
        if path is None:
            raise FileNotFoundError(f"--resume: no complete checkpoint under {self.ckpt_dir}")
        weights, ema, progress = load_training_state(path / "training_state", self.optimizer, self.scheduler)
        self.model.load_state_dict(weights)
        if self.ema is not None and ema is not None:
            self.ema.load_state_dict(ema)
        self.step, self.epoch = progress["step"], progress["epoch"]
        self.step_in_epoch, self.best = progress["step_in_epoch"], progress["best"]
        if self.world.is_main:
            print(f"resumed from {path} at step {self.step}")

    # ---- the loop ---------------------------------------------------------------------------------
    @property
    def stopped(self) -> bool:
        """Whether the last `fit` ended early on SIGINT/SIGTERM (its checkpoint was written)."""
        return self._stop

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._stop = True

    def train_step(self, micro_batches: list[dict[str, torch.Tensor]]) -> torch.Tensor:
        cfg, w, mcfg = self.cfg, self.world, self.spec.model
        noise, t = _noise_for_step(
            cfg.seed,
            self.step,
            self.batches.global_batch,
            mcfg.chunk_size,
            mcfg.action_dim,
            cfg.time_sampling,
        )
        extra = {}
        if cfg.state_noise > 0:
            extra["state_noise"] = _state_noise_for_step(
                cfg.seed, self.step, self.batches.global_batch, mcfg.state_dim, cfg.state_noise
            )
        net = self.ddp or self.policy
        total = torch.zeros((), device=w.device)
        for m, batch in enumerate(micro_batches):
            s = self.batches.global_slot(m)
            sl = slice(s, s + cfg.batch_size)
            sync = self.ddp is None or m == len(micro_batches) - 1
            with contextlib.nullcontext() if sync else self.ddp.no_sync(), self._autocast():
                loss, _ = net(batch, noise=noise[sl], t=t[sl], **{k: v[sl] for k, v in extra.items()})
                (loss / cfg.grad_accum).backward()
            total += loss.detach() / cfg.grad_accum
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(
                [p for p in self.policy.parameters() if p.requires_grad], cfg.grad_clip
            )
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.scheduler.step()
        if self.ema is not None:
            self.ema.update(self.policy, self.step)
        self.step += 1
        return total

    def _autocast(self):
        return autocast(self.world.device, self.cfg.precision)

    def loader(self, epoch: int, start_step: int):
        self.train_set.set_epoch(epoch)
        return torch.utils.data.DataLoader(
            self.train_set,
            batch_sampler=IndexBatches(self.batches, epoch, start_step),
            num_workers=self.cfg.num_workers,
            pin_memory=self.world.device.type == "cuda",
            # its own stream for the workers' base seed: the global torch RNG (saved in checkpoints) is
            # not drawn from when an epoch starts or resumes, so a resumed run's RNG equals an uninterrupted one's
            generator=torch.Generator().manual_seed(_loader_seed(self.cfg.seed, self.world.rank, epoch)),
        )

    def fit(self) -> Path:
        handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        try:
            return self._fit()
        finally:
            for s, h in handlers.items():
                signal.signal(s, h)
            self.logger.close()
            shutdown(self.world)

    def _fit(self) -> Path:
        cfg = self.cfg
        bar = self.logger.progress(self.total_steps, self.step, enabled=self.spec.progress)
        running, n_running, t_log = torch.zeros((), device=self.world.device), 0, time.perf_counter()
        last_saved = self.step if self.spec.resume else -1
        while self.step < self.total_steps:
            it = iter(self.loader(self.epoch, self.step_in_epoch))
            while self.step < self.total_steps and self.step_in_epoch < self.batches.steps_per_epoch:
                micro = [next(it) for _ in range(cfg.grad_accum)]
                running += self.train_step(micro)
                n_running += 1
                self.step_in_epoch += 1
                if self.step % cfg.log_every == 0 or self.step == self.total_steps:
                    dt = time.perf_counter() - t_log
                    loss = (running / n_running).item()
                    lr = self.scheduler.get_last_lr()[0]
                    sps = n_running * self.batches.global_batch / dt
                    self.logger.scalars(
                        self.step, {"train/loss": loss, "train/lr": lr, "train/samples_per_s": sps}
                    )
                    bar.set_postfix(loss=f"{loss:.4f}", lr=f"{lr:.2e}", sps=f"{sps:.1f}")
                    running.zero_()
                    n_running, t_log = 0, time.perf_counter()
                bar.update(1)
                if self.val_set is not None and (
                    self.step % cfg.val_every == 0 or self.step == self.total_steps
                ):
                    self.validate()
                if self.step % cfg.save_every == 0:
                    self.save()
                    last_saved = self.step
                if any_flag(self._stop, self.world):
                    bar.close()
                    path = self.save(reason="signal")
                    if self.world.is_main:
                        print(f"stopped by signal at step {self.step}; checkpoint {path}")
                    return path or self.ckpt_dir
            if self.step_in_epoch >= self.batches.steps_per_epoch:
                self.epoch, self.step_in_epoch = self.epoch + 1, 0
        bar.close()
        self.check_replicas()
        path = self.save(reason="final") if last_saved != self.step else latest_checkpoint(self.out)
        self.logger.plot_losses()
        return path or self.ckpt_dir

    @torch.no_grad()
    def check_replicas(self) -> None:
        """Every process must hold the same weights; a cheap end-of-run check of DDP's invariant."""
        if not self.world.distributed:
            return
        import torch.distributed as dist

        flat = torch.cat([p.detach().double().flatten() for p in self.policy.parameters() if p.requires_grad])
        mine = torch.stack([flat.sum(), (flat * torch.arange(flat.numel(), device=flat.device) % 9973).sum()])
        gathered = [torch.zeros_like(mine) for _ in range(self.world.size)]
        dist.all_gather(gathered, mine)
        if any(not torch.equal(g, gathered[0]) for g in gathered):
            raise RuntimeError(
                f"process weights diverged across ranks: checksums {[g.tolist() for g in gathered]}"
            )
        if self.world.is_main:
            print(f"weights equal on all {self.world.size} processes")

    @torch.no_grad()
    def validate(self, max_batches: int = 8) -> dict[str, float] | None:
        """Held-out episodes, EMA weights: flow loss with fixed noise and the L1 of sampled chunks (in
        action units) per chunk step. The best checkpoint follows the flow loss."""
        result = None
        if self.world.is_main:
            policy = self.ema.module if self.ema is not None else self.policy
            if self.ema is not None:
                self.ema.sync_frozen(self.policy)
            policy.eval()
            loader = torch.utils.data.DataLoader(
                self.val_set, batch_size=self.cfg.batch_size, shuffle=False, num_workers=0
            )
            g = torch.Generator().manual_seed(12345)
            losses, l1_sum, l1_count = [], 0.0, 0.0
            for i, batch in enumerate(loader):
                if i >= max_batches:
                    break
                b = batch[ACTION].shape[0]
                noise = torch.randn(batch[ACTION].shape, generator=g)
                t = sample_time(b, generator=g)
                with self._autocast():
                    loss, _ = policy.compute_loss(batch, noise=noise, t=t)
                    pred = policy.predict_action_chunk(
                        batch, noise=torch.randn(batch[ACTION].shape, generator=g)
                    )
                losses.append(loss.float().item())
                keep = (~batch[ACTION_IS_PAD]).to(self.world.device).float()[..., None]
                err = (pred.float() - batch[ACTION].to(self.world.device)).abs() * keep  # [B, T, A]
                l1_sum = l1_sum + err.sum(dim=(0, 2))
                l1_count = l1_count + keep.sum(dim=(0, 2)) * err.shape[-1]
            per_step = (l1_sum / l1_count.clamp_min(1)).cpu()
            result = {"val/loss": sum(losses) / len(losses), "val/l1": float(per_step.mean())}
            self.logger.scalars(self.step, result)
            self.logger.l1_per_step(self.step, per_step.tolist())
            if self.ema is None:
                self.policy.train()
            if result["val/loss"] < self.best:
                self.best = result["val/loss"]
                self._save_best()
        barrier(self.world)
        return result

    def _save_best(self) -> None:
        self._write(self.out / "best", self.out / "best_adapter")

    def _write(self, path: Path, adapter_path: Path, training_state: Path | None = None) -> None:
        """The exported (EMA) weights as a checkpoint, and in the plug-in stage also as an adapter."""
        export = self.export_state()
        extra = {"training_state": training_state} if training_state else None
        save_checkpoint(
            path,
            self.model,
            stats=self.stats,
            preset=self.spec.preset,
            train=to_dict(self.cfg),
            data=self.data_info(),
            state=export,
            extra_dirs=extra,
        )
        if self.cfg.stage == "plugin":
            save_adapter(
                adapter_path,
                self.model,
                base_path=self.spec.init_from,
                base_hash=self.base_hash,
                stats=self.stats,
                state=export,
            )


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest complete checkpoint: latest.json's, else the newest step_* directory that reads."""
    ckpts = run_dir / "checkpoints"
    candidates = []
    pointer = ckpts / "latest.json"
    if pointer.is_file():
        with contextlib.suppress(Exception):
            candidates.append(ckpts / read_json(pointer)["path"])
    candidates += sorted((p for p in ckpts.glob("step_*") if p.is_dir()), reverse=True)
    for c in candidates:
        if (c / "training_state" / "state.json").is_file() and (c / "model.safetensors").is_file():
            try:
                read_checkpoint_config(c)
                return c
            except (ValueError, json.JSONDecodeError):
                continue
    return None


def train(spec: RunSpec) -> Path:
    trainer = Trainer(spec)
    trainer.setup()
    return trainer.fit()


__all__ = ["RunSpec", "Trainer", "autocast", "latest_checkpoint", "train"]
