"""`deco eval`: roll a trained checkpoint out in DECO-Sim and write the report and videos."""

from __future__ import annotations

import argparse
import functools
import os
from pathlib import Path


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("eval", help="closed-loop evaluation of a checkpoint in DECO-Sim")
    p.add_argument(
        "--checkpoint", required=True, help="checkpoint directory (config.json, model.safetensors)"
    )
    p.add_argument("--adapter", default=None, help="tactile adapter directory to load onto the checkpoint")
    p.add_argument("--task", required=True, help="DECO-Sim task (pick_place, lid_press)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=1000, help="episode k uses seed + k (demos use 0, 1, ...)")
    p.add_argument("--workers", type=int, default=1, help="episodes run in this many processes")
    p.add_argument("--out", default=None, help="report folder (default outputs/eval/<task>)")
    p.add_argument("--n-videos", type=int, default=2, help="videos of the first episodes (0 for none)")
    p.add_argument("--max-steps", type=int, default=None, help="override the task's step limit")
    p.set_defaults(func=_eval)


def checkpoint_policy(checkpoint: str, adapter: str | None, threads: int, env: object):
    """Build the policy in a worker (module level, so that worker processes can unpickle it)."""
    import torch

    from deco.policy import Policy

    torch.set_num_threads(threads)
    return Policy.from_checkpoint(checkpoint, adapter=adapter, device="cpu")


def _eval(args: argparse.Namespace) -> int:
    from deco.eval.report import summarize, write_report
    from deco.eval.rollout import run_episodes

    if not Path(args.checkpoint).is_dir():
        raise SystemExit(f"deco eval: checkpoint {args.checkpoint} is not a directory")
    out = Path(args.out or Path("outputs") / "eval" / args.task)
    threads = max(1, (os.cpu_count() or 1) // max(1, args.workers))
    factory = functools.partial(checkpoint_policy, args.checkpoint, args.adapter, threads)
    results = run_episodes(
        factory,
        args.task,
        args.episodes,
        args.seed,
        workers=args.workers,
        video_dir=out / "videos" if args.n_videos > 0 else None,
        n_videos=args.n_videos,
        max_steps=args.max_steps,
    )
    extra = {
        "checkpoint": str(args.checkpoint),
        "adapter": args.adapter,
        "seed": args.seed,
        "workers": args.workers,
    }
    paths = write_report(results, out, task=args.task, extra=extra)
    print(summarize(results, args.task)["table"])
    print(f"\nreport: {paths['eval_info']}")
    return 0
