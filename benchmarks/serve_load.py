"""Policy-server load on loopback: requests/s and round-trip p50 / p99 for several concurrent clients.

For each preset a random-init checkpoint is served by a real PolicyServer on 127.0.0.1 (request batching
on, as `deco serve` runs it); N client threads, each with its own connection, send observations back to
back (camera frames at --camera-hw, letterboxed by the server) for --seconds after a warm-up. Printed per
row: requests/s over all clients, p50 / p99 round trip in ms, and the mean number of requests that shared
a forward. Clients and server share one process (and its GIL), as a robot's evaluation workers on the
same machine would not; on a separate client machine throughput is at least this.

    python benchmarks/serve_load.py                                  # debug and sim-small, 1/4/16 clients
    python benchmarks/serve_load.py --presets deco --clients 1 8 --seconds 20 --device cuda
    python benchmarks/serve_load.py --max-batch 1                    # batching off, for comparison
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from deco.runtime import PolicyRuntime  # noqa: E402
from deco.serve.client import PolicyClient  # noqa: E402
from deco.serve.server import PolicyServer  # noqa: E402
from serve_latency import observation, write_checkpoint  # noqa: E402


def run_clients(port: int, obs: dict, clients: int, warmup: float, seconds: float) -> dict[str, float]:
    latencies: list[list[float]] = [[] for _ in range(clients)]
    batch_sizes: list[list[int]] = [[] for _ in range(clients)]
    finished = [0.0] * clients
    errors: list[BaseException] = []
    start = threading.Barrier(clients + 1)
    t_begin = t_end = 0.0

    def client(i: int) -> None:
        try:
            with PolicyClient("127.0.0.1", port, timeout=120) as c:
                start.wait()
                while time.perf_counter() < t_end:
                    t0 = time.perf_counter()
                    reply = c.infer(obs)
                    t1 = time.perf_counter()
                    if t0 >= t_begin:  # requests sent during the warm-up are not counted
                        latencies[i].append((t1 - t0) * 1e3)
                        batch_sizes[i].append(int(reply["server_timing"].get("batch_size", 1)))
                        finished[i] = t1
        except BaseException as err:
            errors.append(err)
            start.abort()

    threads = [threading.Thread(target=client, args=(i,), daemon=True) for i in range(clients)]
    for t in threads:
        t.start()
    t_begin = time.perf_counter() + 0.05 + warmup
    t_end = t_begin + seconds
    start.wait()
    for t in threads:
        t.join(seconds + warmup + 300)
    if errors:
        raise errors[0]
    ms = np.concatenate([np.asarray(x, dtype=np.float64) for x in latencies])
    if not len(ms):
        raise RuntimeError("no request completed after the warm-up; use a longer --seconds")
    # a request counts when it was sent after the warm-up; the last ones end a little after t_end
    elapsed = max(finished) - t_begin
    return {
        "requests_per_s": len(ms) / elapsed,
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_batch": float(np.mean(np.concatenate([np.asarray(b) for b in batch_sizes]))),
        "requests": float(len(ms)),
    }


def bench(preset: str, args: argparse.Namespace) -> list[tuple[int, dict[str, float]]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = write_checkpoint(preset, Path(tmp) / preset)
        policy = PolicyRuntime.from_checkpoint(ckpt, device=args.device)
        obs = observation(policy, args.camera_hw)
        server = PolicyServer(
            policy,
            port=0,
            max_connections=max(args.clients) + 1,
            max_batch=args.max_batch,
            batch_wait_ms=args.batch_wait_ms,
        )
        with server.run_in_thread() as running:
            for n in args.clients:
                stats = run_clients(running.port, obs, n, args.warmup, args.seconds)
                rows.append((n, stats))
                print(
                    f"{preset:10s} clients {n:3d}  {stats['requests_per_s']:8.1f} req/s  "
                    f"p50 {stats['p50_ms']:8.1f} ms  p99 {stats['p99_ms']:8.1f} ms  "
                    f"mean batch {stats['mean_batch']:5.2f}  ({int(stats['requests'])} requests)",
                    flush=True,
                )
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--presets", nargs="+", default=["debug", "sim-small"])
    p.add_argument("--clients", nargs="+", type=int, default=[1, 4, 16])
    p.add_argument("--seconds", type=float, default=5.0, help="measured time per row")
    p.add_argument("--warmup", type=float, default=1.0, help="unmeasured time before each row")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own)")
    p.add_argument("--camera-hw", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    p.add_argument("--max-batch", type=int, default=16, help="1 turns request batching off")
    p.add_argument("--batch-wait-ms", type=float, default=5.0)
    args = p.parse_args()
    args.camera_hw = tuple(args.camera_hw)
    if args.threads:
        torch.set_num_threads(args.threads)
    print(
        f"device {args.device}, torch threads {torch.get_num_threads()}, cameras {args.camera_hw[0]}x"
        f"{args.camera_hw[1]}, max batch {args.max_batch}, batch wait {args.batch_wait_ms:g} ms"
    )
    for preset in args.presets:
        rows = bench(preset, args)
        by_clients = dict(rows)
        if 1 in by_clients and 4 in by_clients:
            ratio = by_clients[4]["requests_per_s"] / by_clients[1]["requests_per_s"]
            print(f"{preset:10s} throughput at 4 clients / 1 client: {ratio:.2f}x")


if __name__ == "__main__":
    main()
