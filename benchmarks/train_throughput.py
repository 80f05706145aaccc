"""Training samples/s for a preset and batch on the current device, with and without data loading.

    python benchmarks/train_throughput.py --preset debug --batch 8
    python benchmarks/train_throughput.py --preset deco --batch 8 --steps 5

"model only" times optimiser steps (AdamW) on one batch kept on the device; "with data" also pulls
batches from a DataLoader over a synthetic DECO-50-layout dataset written to a temporary folder (640x480
JPEGs letterboxed to the preset's image size). Each precision (`--precisions`, TrainConfig.precision:
fp32, or bf16 autocast, which pays on CUDA and on CPUs with AMX) starts from the same weights, and the
last timed step's loss on the same batch and noise is printed beside fp32's: the drift bf16 brings.
With `--compile` each precision runs again with the network compiled by torch.compile (TrainConfig.compile),
its compilation timed apart (the warm-up steps) and its loss printed beside eager fp32's.

    python benchmarks/train_throughput.py --preset sim-small --batch 16 --steps 5 --compile
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from deco.config import get_preset
from deco.data import ChunkDataset, open_dataset
from deco.data.stats import compute_stats
from deco.data.synthetic import write_synthetic_deco50
from deco.model import DECO, mark_trainable
from deco.policy import DecoPolicy
from deco.train.optim import make_optimizer
from deco.train.trainer import autocast


def step_fn(policy, opt, device, precision):
    def step(batch):
        with autocast(device, precision):
            loss, _ = policy.compute_loss(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return loss.detach()

    return step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="debug")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--precisions", nargs="+", choices=("fp32", "bf16"), default=["fp32", "bf16"])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--compile", action="store_true", help="also time the torch.compile'd network")
    args = ap.parse_args()
    device = torch.device(args.device)
    preset = get_preset(args.preset)
    cfg = preset.model
    label = (
        torch.cuda.get_device_name() if device.type == "cuda" else f"cpu x{torch.get_num_threads()} threads"
    )
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "data"
        write_synthetic_deco50(root, [40] * 4, height=480, width=640)
        src = open_dataset(root)
        stats = compute_stats(src)
        ds = ChunkDataset(
            src, list(range(src.num_episodes)), cfg.chunk_size, image_size=cfg.image_size, augment=True
        )
        loader = torch.utils.data.DataLoader(
            ds,
            batch_size=args.batch,
            shuffle=True,
            num_workers=args.workers,
            drop_last=True,
            persistent_workers=args.workers > 0,
        )
        fixed = {k: v.to(device) for k, v in next(iter(loader)).items()}
        sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
        last_loss: dict[str, float] = {}
        variants = [(p, False) for p in args.precisions] + [
            (p, True) for p in args.precisions if args.compile
        ]
        for precision, compiled in variants:
            torch.manual_seed(0)
            model = DECO(cfg)
            mark_trainable(model, "scratch" if preset.train.stage == "plugin" else preset.train.stage)
            policy = DecoPolicy(model, stats).to(device).train()
            opt = make_optimizer([p for p in policy.parameters() if p.requires_grad], preset.train)
            if compiled:
                model.compile()
            step = step_fn(policy, opt, device, precision)
            torch.manual_seed(1)  # the same flow times and noise for every precision
            t0 = time.perf_counter()
            for _ in range(2):
                step(fixed)
            sync()
            warmup_s = time.perf_counter() - t0
            name = f"{precision}, compiled" if compiled else precision
            times = []
            for _ in range(args.steps):
                t0 = time.perf_counter()
                loss = step(fixed).item()
                times.append(time.perf_counter() - t0)
            # At step 0 the zero-initialised output layer makes the loss blind to precision: compare later.
            last_loss[name] = loss
            model_only = args.batch / statistics.median(times)
            it = iter(loader)
            t0, n = time.perf_counter(), 0
            while n < args.steps:
                try:
                    batch = next(it)
                except StopIteration:
                    it = iter(loader)
                    continue
                step(batch).item()
                n += 1
            with_data = args.batch * n / (time.perf_counter() - t0)
            drift = ""
            if name != "fp32" and "fp32" in last_loss:
                rel = abs(last_loss[name] - last_loss["fp32"]) / abs(last_loss["fp32"])
                drift = (
                    f", loss at step {args.steps + 1} {last_loss[name]:.5f} against fp32's "
                    f"{last_loss['fp32']:.5f} ({rel:.1e})"
                )
            if compiled:
                drift += f"; compilation and 2 warm-up steps {warmup_s:.0f} s"
            print(
                f"{args.preset} batch {args.batch} {name} on {label}: model only {model_only:.2f} samples/s, "
                f"with data ({args.workers} workers) {with_data:.2f} samples/s{drift}",
                flush=True,
            )


if __name__ == "__main__":
    main()
