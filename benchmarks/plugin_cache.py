"""Plug-in stage steps/s with and without the image-token cache (deco.train.token_cache).

    python benchmarks/plugin_cache.py                       # sim-small-p, batch 16, DECO-Sim-sized frames
    python benchmarks/plugin_cache.py --preset debug-p --batch 4 --steps 5

Both paths train the same DECO.p (frozen vision base + tactile adapter) from the same DataLoader order
(num_workers 0, so decoding is timed too): one decodes the JPEGs and runs the frozen trunk every step, the
other reads each frame's cached tokens. It prints steps/s of each, the one-off cost of filling the cache,
and the largest loss difference between the two paths over the timed steps.
"""

from __future__ import annotations

import argparse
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
from deco.train.token_cache import cached_dataset


def run(policy: DecoPolicy, dataset, batch: int, steps: int, seed: int) -> tuple[float, list[float]]:
    cfg = policy.cfg
    opt = make_optimizer([p for p in policy.parameters() if p.requires_grad], get_preset("debug-p").train)
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch, shuffle=True, generator=torch.Generator().manual_seed(seed), num_workers=0
    )
    g = torch.Generator().manual_seed(seed)

    def batches():  # epoch after epoch: more steps than one epoch of the synthetic set holds
        while True:
            yield from loader

    losses, t0, it = [], None, batches()
    policy.train()
    for i in range(steps + 1):  # the first step is a warm-up
        if i == 1:
            t0 = time.perf_counter()
        b = next(it)
        n = b["action"].shape[0]
        noise = torch.randn(n, cfg.chunk_size, cfg.action_dim, generator=g)
        t = torch.rand(n, generator=g)
        loss, _ = policy.compute_loss(b, noise=noise, t=t)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= 1:
            losses.append(loss.item())
    return steps / (time.perf_counter() - t0), losses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="sim-small-p")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--frames", type=int, default=120, help="frames per episode of the synthetic dataset")
    args = ap.parse_args()
    preset = get_preset(args.preset)
    cfg = preset.model
    h, w = cfg.image_size
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "d50"
        write_synthetic_deco50(root, [args.frames, args.frames], tasks=[0, 1], height=h, width=w)
        src = open_dataset(root)
        ds = ChunkDataset(src, [0, 1], cfg.chunk_size, image_size=cfg.image_size, resize=preset.train.resize)
        stats = compute_stats(src)

        def fresh() -> DecoPolicy:
            torch.manual_seed(0)
            model = DECO(cfg)
            mark_trainable(model, "plugin")
            return DecoPolicy(model, stats)

        plain = fresh()
        sps_plain, loss_plain = run(plain, ds, args.batch, args.steps, seed=1)
        cached = fresh()
        cached.eval()
        t0 = time.perf_counter()
        tokens = cached_dataset(
            ds, cached.image_tokens, cached.model.img_tokens, Path(tmp) / "cache", log=lambda m: None
        )
        fill = time.perf_counter() - t0
        sps_cached, loss_cached = run(cached, tokens, args.batch, args.steps, seed=1)
    diff = max(abs(a - b) for a, b in zip(loss_plain, loss_cached))
    print(f"{args.preset}, batch {args.batch}, {args.steps} steps, {torch.get_num_threads()} threads")
    print(f"  decode + frozen trunk every step: {sps_plain:.2f} steps/s")
    print(f"  cached image tokens:              {sps_cached:.2f} steps/s ({sps_cached / sps_plain:.1f}x)")
    print(f"  filling the cache: {fill:.1f} s for {len(ds)} samples; max loss difference {diff:.2e}")


if __name__ == "__main__":
    main()
