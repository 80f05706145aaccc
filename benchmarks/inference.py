"""Median milliseconds per action chunk (encode + sampler steps) for DECO and baseline (DP, ACT) presets.

    python benchmarks/inference.py                       # deco and deco-p, batch 1 and 8, CPU (+ CUDA)
    python benchmarks/inference.py --presets deco --batches 1 --repeats 20

Random weights (no download); the same numerics as a trained model. fp32 on the CPU; on CUDA fp32 and
bf16 autocast.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from deco.baselines.policies import build_network, make_policy
from deco.config import get_preset


def stats_for(cfg) -> dict:
    z = lambda n, v: [float(v)] * n  # noqa: E731
    s = {
        "observation.state": {
            k: z(cfg.state_dim, v) for k, v in (("mean", 0), ("std", 1), ("min", -1), ("max", 1))
        },
        "action": {k: z(cfg.action_dim, v) for k, v in (("mean", 0), ("std", 1), ("min", -1), ("max", 1))},
    }
    for side in ("left", "right"):
        s[f"observation.tactile.{side}"] = {"max": 4095.0}
    return s


def batch_for(cfg, b: int) -> dict:
    h, w = cfg.image_size
    batch = {
        f"observation.images.{c}": torch.randint(0, 256, (b, 3, h, w), dtype=torch.uint8)
        for c in ("left", "right")
    }
    batch["observation.state"] = torch.randn(b, cfg.state_dim)
    batch["task_index"] = torch.zeros(b, dtype=torch.long)
    for side in ("left", "right"):
        batch[f"observation.tactile.{side}"] = torch.rand(b, 1062) * 4095
    if cfg.obs_horizon > 1:  # the last To frames (Diffusion Policy)
        batch = {
            k: v if k == "task_index" else torch.stack([v] * cfg.obs_horizon, 1) for k, v in batch.items()
        }
    return batch


def time_chunks(
    policy: torch.nn.Module, batch: dict, repeats: int, device: torch.device, autocast: bool
) -> float:
    times = []
    ctx = (
        torch.autocast(device.type, dtype=torch.bfloat16)
        if autocast
        else torch.autocast(device.type, enabled=False)
    )
    with torch.inference_mode(), ctx:
        for i in range(repeats + 2):
            if device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            policy.predict_action_chunk(batch, generator=torch.Generator().manual_seed(i))
            if device.type == "cuda":
                torch.cuda.synchronize()
            if i >= 2:  # warm-up
                times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["deco", "deco-p"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 8])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--devices", nargs="+", default=["cpu"] + (["cuda"] if torch.cuda.is_available() else []))
    args = ap.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads")
    for dev_name in args.devices:
        device = torch.device(dev_name)
        label = torch.cuda.get_device_name() if device.type == "cuda" else "cpu"
        for name in args.presets:
            cfg = get_preset(name).model
            torch.manual_seed(0)
            policy = make_policy(
                build_network(cfg), stats_for(cfg), num_steps=get_preset(name).train.num_steps
            )
            policy = policy.to(device).eval()
            for b in args.batches:
                modes = [False, True] if device.type == "cuda" else [False]
                for ac in modes:
                    ms = time_chunks(policy, batch_for(cfg, b), args.repeats, device, ac)
                    prec = "bf16" if ac else "fp32"
                    print(
                        f"{label:>10s} {name:14s} batch {b:2d} {prec}: {ms:8.1f} ms per chunk (median of {args.repeats})"
                    )


if __name__ == "__main__":
    main()
