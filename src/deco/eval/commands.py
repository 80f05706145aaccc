"""`deco eval`: roll a trained checkpoint out in DECO-Sim and write the report and videos."""

from __future__ import annotations

import argparse
import functools
import os
import sys
from collections.abc import Mapping
from pathlib import Path

from deco.backends import BACKENDS, EXPORTED_BACKENDS


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("eval", help="closed-loop evaluation of a checkpoint in DECO-Sim")
    p.add_argument(
        "--checkpoint", required=True, help="checkpoint directory (config.json, model.safetensors)"
    )
    p.add_argument("--adapter", default=None, help="tactile adapter directory to load onto the checkpoint")
    p.add_argument(
        "--task", required=True, help="DECO-Sim task (pick_place, lid_press, plug_insert, probe_button)"
    )
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=1000, help="episode k uses seed + k (demos use 0, 1, ...)")
    p.add_argument("--workers", type=int, default=1, help="episodes run in this many processes")
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads per worker (default: OMP_NUM_THREADS where it is set, else the CPUs / --workers)",
    )
    p.add_argument(
        "--batch",
        type=int,
        default=1,
        help="episodes run side by side in each worker, the chunks that are due sampled in one forward "
        "(default 1; benchmarks/eval_throughput.py times it); torch and the exported backends",
    )
    p.add_argument("--out", default=None, help="report folder (default outputs/eval/<task>)")
    p.add_argument("--n-videos", type=int, default=2, help="videos of the first episodes (0 for none)")
    p.add_argument("--max-steps", type=int, default=None, help="override the task's step limit")
    p.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        default=(240, 320),
        metavar=("H", "W"),
        help="camera render size (default 240 320); render at the demonstrations' size to evaluate as "
        "`deco bench learning` does",
    )
    p.add_argument(
        "--n-action-steps",
        type=int,
        default=None,
        help="actions executed from each predicted chunk before replanning (default: half the chunk; "
        "`deco bench learning` executes 4)",
    )
    p.add_argument(
        "--sampling-steps",
        type=int,
        default=None,
        help="sampler steps per chunk in place of the checkpoint's (DECO's Euler, DP's DDIM; torch backends)",
    )
    p.add_argument(
        "--noise-seed",
        type=int,
        default=0,
        help="seed of the sampler's noise; episode k's noise is drawn from it and k's seed, the same for "
        "every policy evaluated on that episode (as `deco bench learning` does)",
    )
    p.add_argument(
        "--same-noise",
        action="store_true",
        help="restart the sampler's noise from --noise-seed every episode, so every episode draws the same "
        "(how evaluations ran until the logbook's section 30: a policy whose choice rests on its noise "
        "then makes one choice for all the episodes)",
    )
    p.add_argument(
        "--temporal-ensemble-coeff",
        type=float,
        default=None,
        help="ACT-style temporal ensembling: a chunk every step, each action the mean of every chunk that "
        "covers it with weights exp(-coeff * i), i = 0 for the oldest (not with --n-action-steps); ACT uses "
        "0.01; negative values weigh the newest chunks most",
    )
    p.add_argument(
        "--noise-scale",
        type=float,
        default=1.0,
        help="multiply the sampler's starting noise by this (default 1, as trained; 0 makes each chunk a "
        "deterministic function of the observation); DECO's flow and DP's DDIM",
    )
    p.add_argument(
        "--clamp-state",
        action="store_true",
        help="clamp the observed state to the training data's per-joint [min, max] before the network sees "
        "it (off by default, and in `deco bench learning`)",
    )
    p.add_argument(
        "--hide-touch",
        action="store_true",
        help="give a tactile policy every taxel as zero (the simulator's pads still read as usual): does its "
        "behaviour need what it feels at run time? (`deco bench learning` evaluates DECO.p so as well)",
    )
    p.add_argument(
        "--backend",
        default="torch",
        choices=BACKENDS,
        help="inference backend: torch, or onnxruntime, openvino (fp32) or openvino-bf16 (a DECO checkpoint "
        "is exported to ONNX once, before the episodes; or pass a `deco export` folder as --checkpoint), or "
        "torch-compile (DECO's sampler compiled at load, in every worker: minutes on a CPU); default torch",
    )
    p.set_defaults(func=_eval)


def untrained_task_warning(checkpoint: str | Path, adapter: str | Path | None, task: str) -> str | None:
    """A warning when DECO-Sim `task`'s task index is not among those the checkpoint was trained on.

    The training statistics (`normalization.json`, the adapter's when one is given) list the task indices
    of the training episodes under "task_indices"; statistics written before that was recorded give no
    warning. A policy asked for a task it never saw gets an untrained task embedding: its success rate
    says little about the policy.
    """
    import json

    from deco.sim.tasks import get_task

    stats_path = Path(adapter if adapter else checkpoint) / "normalization.json"
    try:
        stats = json.loads(stats_path.read_text())
    except (OSError, ValueError):
        return None  # loading the policy reports an unreadable checkpoint properly
    seen = stats.get("task_indices")
    if seen is None:
        return None
    index = get_task(task).task_index
    if index in seen:
        return None
    names = stats.get("task_names") or []
    trained = ", ".join(f"{i} ({names[i]})" if i < len(names) else str(i) for i in seen)
    return (
        f"task {task!r} has task index {index}, but {stats_path.parent} was trained only on task indices "
        f"[{trained}]: this evaluates an untrained task embedding"
    )


def eval_threads(requested: int | None, workers: int, environ: Mapping[str, str] = os.environ) -> int:
    """Torch threads for each evaluation worker: `requested`, else OMP_NUM_THREADS where it is a positive
    whole number (two evaluations side by side on a small machine each take their share), else the CPUs
    shared among the workers."""
    if requested is not None:
        if requested < 1:
            raise SystemExit(f"deco eval: --threads must be at least 1, got {requested}")
        return requested
    omp = environ.get("OMP_NUM_THREADS", "").strip()
    if omp.isdigit() and int(omp) > 0:
        return int(omp)
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _eval(args: argparse.Namespace) -> int:
    from deco.eval.report import summarize, write_report
    from deco.eval.rollout import checkpoint_policy, run_episodes

    if not Path(args.checkpoint).is_dir():
        raise SystemExit(f"deco eval: checkpoint {args.checkpoint} is not a directory")
    out = Path(args.out or Path("outputs") / "eval" / args.task)
    warning = untrained_task_warning(args.checkpoint, args.adapter, args.task)
    if warning is not None:
        print(f"deco eval: warning: {warning}", file=sys.stderr)
    if args.batch < 1:
        raise SystemExit(f"deco eval: --batch must be at least 1, got {args.batch}")
    if args.batch > 1 and args.backend == "torch-compile":
        raise SystemExit(
            "deco eval: --batch > 1 with torch-compile would compile a graph for every batch size the episodes "
            "reach; use --backend torch, openvino or onnxruntime, or --batch 1"
        )
    threads = eval_threads(args.threads, args.workers)
    checkpoint, adapter = args.checkpoint, args.adapter
    if args.backend in EXPORTED_BACKENDS:  # export once here, not in every worker
        from deco.backends import MissingBackendError
        from deco.backends.ort import exported_folder
        from deco.backends.runners import exported_policy

        try:
            exported_policy(args.backend)  # its package is there, before a long export
            checkpoint, adapter = str(exported_folder(checkpoint, adapter=adapter)), None
        except MissingBackendError as err:
            raise SystemExit(f"deco eval: {err}") from None
    factory = functools.partial(
        checkpoint_policy,
        checkpoint,
        adapter,
        threads=threads,
        backend=args.backend,
        n_action_steps=args.n_action_steps,
        num_steps=args.sampling_steps,
        seed=args.noise_seed,
        clamp_state=args.clamp_state,
        noise_scale=args.noise_scale,
        temporal_ensemble_coeff=args.temporal_ensemble_coeff,
        hide_touch=args.hide_touch,
    )
    try:  # check the overrides here, once, not in every worker after the episodes began
        if (
            args.n_action_steps is not None
            or args.sampling_steps is not None
            or args.clamp_state
            or args.noise_scale != 1.0
            or args.temporal_ensemble_coeff is not None
            or args.hide_touch
        ):
            factory(None)
    except ValueError as err:
        raise SystemExit(f"deco eval: {err}") from None
    results = run_episodes(
        factory,
        args.task,
        args.episodes,
        args.seed,
        workers=args.workers,
        video_dir=out / "videos" if args.n_videos > 0 else None,
        n_videos=args.n_videos,
        max_steps=args.max_steps,
        image_size=tuple(args.image_size),
        batch_size=args.batch,
        episode_noise=not args.same_noise,
    )
    extra = {
        "checkpoint": str(args.checkpoint),
        "adapter": args.adapter,
        "backend": args.backend,
        "seed": args.seed,
        "n_action_steps": args.n_action_steps,
        "sampling_steps": args.sampling_steps,
        "noise_seed": args.noise_seed,
        "noise": "same every episode" if args.same_noise else "per episode",
        "clamp_state": args.clamp_state,
        "noise_scale": args.noise_scale,
        "temporal_ensemble_coeff": args.temporal_ensemble_coeff,
        "hide_touch": args.hide_touch,
        "image_size": list(args.image_size),
        "workers": args.workers,
        "batch": args.batch,
        "warnings": [] if warning is None else [warning],
    }
    paths = write_report(results, out, task=args.task, extra=extra)
    print(summarize(results, args.task)["table"])
    print(f"\nreport: {paths['eval_info']}")
    return 0
