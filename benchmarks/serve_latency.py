"""Policy-server latency on loopback: round trip (client) and inference (server), p50 / p99 in ms.

For each preset a random-init checkpoint is written to a temporary directory and served by a real
PolicyServer on 127.0.0.1; one PolicyClient sends binocular camera frames at a realistic size (480x640,
letterboxed by the server to the model's input), the state, the taxels when the preset has tactile, and
a task index. Also printed: the same chunk computed in-process (no server, alternating with the served requests)
and the message size.

    python benchmarks/serve_latency.py                    # debug and deco presets, ~1-2 min on 2 CPU cores
    python benchmarks/serve_latency.py --presets deco --requests 50 --device cuda
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from deco.checkpoint import save_checkpoint
from deco.config import get_preset
from deco.constants import ACTION, OBS_STATE, PAD_LAYOUTS, TASK_INDEX, image_key, tactile_key
from deco.model.deco import DECO
from deco.runtime import PolicyRuntime
from deco.serve import wire
from deco.serve.client import PolicyClient
from deco.serve.server import PolicyServer


def write_checkpoint(preset: str, path: Path) -> Path:
    cfg = get_preset(preset).model
    stats = {
        OBS_STATE: {"mean": [0.0] * cfg.state_dim, "std": [1.0] * cfg.state_dim},
        ACTION: {"mean": [0.0] * cfg.action_dim, "std": [1.0] * cfg.action_dim},
        tactile_key("left"): {"max": 4095.0},
        tactile_key("right"): {"max": 4095.0},
    }
    data = {
        "cameras": ["left", "right"],
        "tactile_sensors": ["left", "right"],
        "fps": 30,
        "resize": "letterbox",
    }
    return save_checkpoint(path, DECO(cfg), stats=stats, preset=preset, data=data, train={"num_steps": 5})


def observation(policy: PolicyRuntime, camera_hw: tuple[int, int], seed: int = 0) -> dict:
    g = np.random.default_rng(seed)
    cfg = policy.net.cfg
    obs: dict = {
        image_key(c): g.integers(0, 256, (*camera_hw, 3), dtype=np.uint8) for c in policy.net.cameras
    }
    if cfg.state_dim:
        obs[OBS_STATE] = g.standard_normal(cfg.state_dim).astype(np.float32)
    if cfg.tactile in ("taxels", "coupled"):
        k = PAD_LAYOUTS[cfg.tactile_layout].num_taxels
        for s in policy.net.tactile_sensors:
            obs[tactile_key(s)] = g.integers(0, 4096, k).astype(np.uint16)
    if cfg.num_tasks:
        obs[TASK_INDEX] = 0
    return obs


def percentiles(ms: list[float]) -> str:
    a = np.asarray(ms)
    return f"p50 {np.percentile(a, 50):8.2f}  p99 {np.percentile(a, 99):8.2f}  mean {a.mean():8.2f}"


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def bench(preset: str, requests: int, warmup: int, device: str, camera_hw: tuple[int, int]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ckpt = write_checkpoint(preset, Path(tmp) / preset)
        policy = PolicyRuntime.from_checkpoint(ckpt, device=device, seed=0)
        setup_s = time.perf_counter() - t0
    obs = observation(policy, camera_hw)
    size = len(wire.packb(obs))
    cfg = policy.net.cfg
    print(
        f"\n{preset}: chunk {cfg.chunk_size}x{cfg.action_dim}, {cfg.num_views} views {camera_hw[0]}x{camera_hw[1]} "
        f"-> {cfg.image_size[0]}x{cfg.image_size[1]} letterboxed, tactile={cfg.tactile}, "
        f"{policy.net.num_steps} Euler steps; message {size / 1e6:.2f} MB; setup {setup_s:.1f} s"
    )

    # In-process and served chunks alternate, so that both see the same machine load.
    local, rtt, infer = [], [], []
    with (
        PolicyServer(policy, port=0).run_in_thread() as running,
        PolicyClient("127.0.0.1", running.port) as client,
    ):
        for i in range(warmup + requests):
            start = time.perf_counter()
            policy.predict_action_chunk(obs)
            sync(device)
            mid = time.perf_counter()
            reply = client.infer(obs)
            end = time.perf_counter()
            if i >= warmup:
                local.append((mid - start) * 1e3)
                rtt.append((end - mid) * 1e3)
                infer.append(reply["server_timing"]["infer_ms"])
        assert reply["actions"].shape == (cfg.chunk_size, cfg.action_dim)
    print(f"  in-process predict_action_chunk  {percentiles(local)}  ms  (n={requests})")
    print(f"  server infer_ms                  {percentiles(infer)}  ms")
    print(f"  client round trip                {percentiles(rtt)}  ms")
    budget = 1e3 * policy.n_action_steps / 30
    print(
        f"  real-time budget at 30 Hz with {policy.n_action_steps} of {cfg.chunk_size} actions per chunk: "
        f"{budget:.0f} ms -> round-trip p99 {'within' if np.percentile(rtt, 99) < budget else 'OVER'} budget"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--presets", nargs="+", default=["debug", "deco"])
    parser.add_argument(
        "--requests", type=int, default=None, help="timed requests (default 50 debug, 20 others)"
    )
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--camera", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    args = parser.parse_args()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} intra-op threads, device {args.device}"
        + (f" ({torch.cuda.get_device_name()})" if args.device.startswith("cuda") else "")
    )
    for preset in args.presets:
        n = args.requests or (50 if preset.startswith("debug") else 20)
        bench(preset, n, args.warmup, args.device, tuple(args.camera))


if __name__ == "__main__":
    torch.manual_seed(0)
    main()
