"""Median milliseconds per action chunk (encode + sampler steps) for DECO and baseline (DP, ACT) presets.

    python benchmarks/inference.py                       # deco and deco-p, batch 1 and 8, CPU (+ CUDA)
    python benchmarks/inference.py --presets deco --batches 1 --repeats 20
    python benchmarks/inference.py --presets debug --backends torch onnxruntime

Random weights (no download); the same numerics as a trained model. What init zeroes (the action head,
the adapters' up-projections, the tactile values) is randomised too, so that every action depends on every
part of the network and the max action difference between backends measures all of it. fp32 on the CPU;
on CUDA fp32 and bf16 autocast. torch-compile (DECO presets, every device) is the policy with its sampler
compiled by torch.compile (deco.backends.compiled; its compilation time printed). Backends (CPU, DECO
presets): eager torch, and on the policy exported with
`deco.backends.onnx_export` (the export's time printed once per preset) onnxruntime, openvino (fp32) and
openvino-bf16 (in a second process: OpenVINO runs one precision per process); each backend line gives the
max |action - eager fp32 action| over the timed chunks for the same noise, and its speed-up.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from deco.backends import BACKENDS, EXPORTED_BACKENDS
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


def wake(policy: torch.nn.Module, seed: int = 0) -> None:
    """Randomise the parameters init left at zero (see the module docstring)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in policy.parameters():
            if not p.any():
                p.copy_(torch.randn(p.shape, generator=g) * 0.05)


def default_backends() -> list[str]:
    """torch, and each exported backend whose packages (onnx for the export, and its runtime) import."""
    have = lambda *mods: all(importlib.util.find_spec(m) is not None for m in ("onnx", *mods))  # noqa: E731
    return (
        ["torch"]
        + (["onnxruntime"] if have("onnxruntime") else [])
        + (["openvino", "openvino-bf16"] if have("openvino") else [])
        + ["torch-compile"]
    )


def time_chunks(
    policy, batch: dict, repeats: int, device: torch.device, autocast: bool
) -> tuple[float, list[np.ndarray]]:
    """Median ms per chunk over `repeats` (after 2 warm-ups), and the timed chunks (chunk i from seed i)."""
    times, chunks = [], []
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
            chunk = policy.predict_action_chunk(batch, generator=torch.Generator().manual_seed(i))
            if device.type == "cuda":
                torch.cuda.synchronize()
            if i >= 2:  # warm-up
                times.append(1e3 * (time.perf_counter() - t0))
                chunks.append(chunk.float().cpu().numpy())
    return statistics.median(times), chunks


def max_diff(chunks: list[np.ndarray], reference: list[np.ndarray]) -> float:
    return max(float(np.abs(a - r).max()) for a, r in zip(chunks, reference))


def export_onnx(policy: torch.nn.Module, folder: Path) -> float:
    """The policy exported to `folder`; the seconds that took."""
    from deco.backends.onnx_export import export_policy

    t0 = time.perf_counter()
    export_policy(policy, folder)
    return time.perf_counter() - t0


def load_exported(folder: Path, backends: list[str]) -> dict[str, object]:
    """Each exported backend of `backends` on the export in `folder`, labelled by precision and name."""
    from deco.backends.runners import exported_policy

    out = {}
    for name in backends:
        if name in EXPORTED_BACKENDS:
            cls, options = exported_policy(name)
            precision = options.get("precision", "fp32")
            out[f"{precision} {name.removesuffix('-bf16')}"] = cls(folder, **options)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["deco", "deco-p"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 8])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--devices", nargs="+", default=["cpu"] + (["cuda"] if torch.cuda.is_available() else []))
    ap.add_argument(
        "--backends",
        nargs="+",
        choices=BACKENDS,
        default=default_backends(),
        help="backends to time (default: torch, onnxruntime, openvino, openvino-bf16 when installed, and "
        "torch-compile)",
    )
    args = ap.parse_args()
    # OpenVINO runs one precision per process (deco.backends.openvino_policy): asked for both, this process
    # times fp32 and a second run of this script, on the same presets, batches and noise, times bf16.
    split = "openvino" in args.backends and "openvino-bf16" in args.backends
    backends = [b for b in args.backends if not (split and b == "openvino-bf16")]
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads (the exported backends use as many)"
    )
    for dev_name in args.devices:
        device = torch.device(dev_name)
        label = torch.cuda.get_device_name() if device.type == "cuda" else "cpu"
        for name in args.presets:
            cfg = get_preset(name).model
            torch.manual_seed(0)
            policy = make_policy(
                build_network(cfg), stats_for(cfg), num_steps=get_preset(name).train.num_steps
            )
            wake(policy)
            policy = policy.to(device).eval()
            exported, tmp = {}, None
            wanted = [b for b in backends if b in EXPORTED_BACKENDS]
            if wanted and device.type == "cpu" and cfg.policy == "deco":
                tmp = tempfile.TemporaryDirectory(prefix="deco-onnx-")
                secs = export_onnx(policy, Path(tmp.name) / name)
                t0 = time.perf_counter()
                exported = load_exported(Path(tmp.name) / name, wanted)
                print(
                    f"{label:>10s} {name:14s} exported to ONNX in {secs:.1f} s, loaded on "
                    f"{', '.join(wanted)} in {time.perf_counter() - t0:.1f} s"
                )
            compiled = None
            if "torch-compile" in backends and cfg.policy == "deco":
                from deco.backends.compiled import compile_sampler

                t0 = time.perf_counter()
                compiled = compile_sampler(copy.deepcopy(policy))
                print(
                    f"{label:>10s} {name:14s} compiled by torch.compile in {time.perf_counter() - t0:.1f} s "
                    "(batch 1; another batch size compiles in its warm-up chunks)"
                )
            for b in args.batches:
                batch = batch_for(cfg, b)
                modes = [False, True] if device.type == "cuda" else [False]
                eager_ms, eager = time_chunks(policy, batch, args.repeats, device, False)
                if "torch" in backends:
                    print(
                        f"{label:>10s} {name:14s} batch {b:2d} {'fp32 torch':18s}: {eager_ms:8.1f} ms per chunk "
                        f"(median of {args.repeats})"
                    )
                for ac in modes[1:]:  # bf16 autocast, against the same noise in eager fp32
                    ms, chunks = time_chunks(policy, batch, args.repeats, device, ac)
                    print(
                        f"{label:>10s} {name:14s} batch {b:2d} {'bf16 torch':18s}: {ms:8.1f} ms per chunk "
                        f"(median of {args.repeats}), max |a - eager fp32| {max_diff(chunks, eager):.2e}"
                    )
                for what, runner in exported.items():
                    ms, chunks = time_chunks(runner, batch, args.repeats, torch.device("cpu"), False)
                    print(
                        f"{label:>10s} {name:14s} batch {b:2d} {what:18s}: {ms:8.1f} ms per chunk "
                        f"(median of {args.repeats}), max |a - eager fp32| {max_diff(chunks, eager):.2e}, "
                        f"{eager_ms / ms:.2f}x eager"
                    )
                if compiled is not None:
                    ms, chunks = time_chunks(compiled, batch, args.repeats, device, False)
                    print(
                        f"{label:>10s} {name:14s} batch {b:2d} {'fp32 torch-compile':18s}: {ms:8.1f} ms per chunk "
                        f"(median of {args.repeats}), max |a - eager fp32| {max_diff(chunks, eager):.2e}, "
                        f"{eager_ms / ms:.2f}x eager"
                    )
            if tmp is not None:
                tmp.cleanup()
    if split and "cpu" in args.devices:
        sys.stdout.flush()
        again = [
            "--presets",
            *args.presets,
            "--batches",
            *map(str, args.batches),
            "--repeats",
            str(args.repeats),
        ]
        subprocess.run(
            [sys.executable, __file__, *again, "--devices", "cpu", "--backends", "openvino-bf16"], check=True
        )


if __name__ == "__main__":
    main()
