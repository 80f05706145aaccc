"""Training samples/s for a preset and batch on the current device, with and without data loading.

    python benchmarks/train_throughput.py --preset debug --batch 8
    python benchmarks/train_throughput.py --preset deco --batch 8 --steps 5

"model only" times optimiser steps (AdamW, fp32 on CPU, bf16 autocast on CUDA) on one batch kept on the
device; "with data" also pulls batches from a DataLoader over a synthetic DECO-50-layout dataset written
to a temporary folder (640x480 JPEGs letterboxed to the preset's image size).
"""

from __future__ import annotations

import argparse
import contextlib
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


def step_fn(policy, opt, device):
    amp = torch.autocast("cuda", dtype=torch.bfloat16) if device.type == "cuda" else contextlib.nullcontext()

    def step(batch):
        with amp:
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
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = ap.parse_args()
    device = torch.device(args.device)
    preset = get_preset(args.preset)
    cfg = preset.model
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "data"
        write_synthetic_deco50(root, [40] * 4, height=480, width=640)
        src = open_dataset(root)
        ds = ChunkDataset(
            src, list(range(src.num_episodes)), cfg.chunk_size, image_size=cfg.image_size, augment=True
        )
        torch.manual_seed(0)
        model = DECO(cfg)
        mark_trainable(model, "scratch" if preset.train.stage == "plugin" else preset.train.stage)
        policy = DecoPolicy(model, compute_stats(src)).to(device).train()
        opt = make_optimizer([p for p in policy.parameters() if p.requires_grad], preset.train)
        step = step_fn(policy, opt, device)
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
        for _ in range(2):
            step(fixed)
        sync()
        times = []
        for _ in range(args.steps):
            t0 = time.perf_counter()
            step(fixed).item()
            times.append(time.perf_counter() - t0)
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
    label = (
        torch.cuda.get_device_name() if device.type == "cuda" else f"cpu x{torch.get_num_threads()} threads"
    )
    print(
        f"{args.preset} batch {args.batch} on {label}: model only {model_only:.2f} samples/s, "
        f"with data ({args.workers} workers) {with_data:.2f} samples/s"
    )


if __name__ == "__main__":
    main()
