"""`deco sim expert`, `deco sim record` and `deco sim takeover`: run the scripted experts, record their
demonstrations, and record them taking over from a trained policy (DAgger-style data)."""

from __future__ import annotations

import argparse
import json


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    sim = subparsers.add_parser("sim", help="DECO-Sim: scripted experts and demonstration recording")
    verbs = sim.add_subparsers(dest="sim_verb", metavar="SIM_VERB", required=True)

    p = verbs.add_parser("expert", help="run a task's scripted expert and print its success rate")
    p.add_argument(
        "--task", required=True, help="task name (pick_place, lid_press, plug_insert, probe_button)"
    )
    p.add_argument(
        "--blind",
        action="store_true",
        help="the touch-blind expert: sweep the open-loop stand-ins for its touch decisions on seeds "
        "from 1000000 (disjoint from the evaluation seeds), print the sweep, evaluate the best",
    )
    p.add_argument("--sweep-episodes", type=int, default=20, help="episodes per combination in the sweep")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0, help="episode k uses seed + k")
    p.add_argument("--render", action="store_true", help="render the cameras too (slower; same physics)")
    p.add_argument(
        "--video-dir", default=None, help="write the first episodes' videos here (implies --render)"
    )
    p.add_argument("--n-videos", type=int, default=2)
    p.add_argument("--workers", type=int, default=1, help="episodes run in this many processes")
    p.add_argument("--out", default=None, help="also write eval_info.json and the summary here")
    p.set_defaults(func=_expert)

    p = verbs.add_parser("record", help="record successful expert demonstrations")
    p.add_argument(
        "--task", required=True, help="task name (pick_place, lid_press, plug_insert, probe_button)"
    )
    p.add_argument("--episodes", type=int, required=True, help="number of successful episodes to keep")
    p.add_argument("--out", required=True, help="output folder (DECO-50 layout) or LeRobot dataset root")
    p.add_argument("--format", choices=("deco50", "lerobot"), default="deco50")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--image-size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    p.add_argument("--overwrite", action="store_true")
    p.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="execute the expert's actions with Gaussian noise of SIGMA rad on the arm joints, recording the "
        "expert's own (noise injection, as DART); only successful episodes are kept",
    )
    p.add_argument(
        "--noise-hold",
        type=int,
        default=1,
        metavar="N",
        help="control steps each noise draw is held (default 1)",
    )
    p.set_defaults(func=_record)

    p = verbs.add_parser(
        "takeover",
        help="record the expert taking over from a trained policy at the pads' first reading (DAgger-style)",
        description="A trained policy drives each episode until its pads first read a force; the task's "
        "expert then takes over from that state and finishes. The successful takeovers are written (only "
        "the expert's frames), to train on beside the demonstrations.",
    )
    p.add_argument("--checkpoint", required=True, help="the policy's checkpoint (the base, for an adapter)")
    p.add_argument("--adapter", default=None, help="a tactile adapter folder on that base")
    p.add_argument("--task", required=True, help="a task whose expert can take over (plug_insert, lid_press)")
    p.add_argument("--episodes", type=int, required=True, help="number of successful takeovers to keep")
    p.add_argument("--out", required=True, help="output folder (DECO-50 layout) or LeRobot dataset root")
    p.add_argument("--format", choices=("deco50", "lerobot"), default="deco50")
    p.add_argument(
        "--seed", type=int, default=400_000, help="episode seeds from here (default apart from the others)"
    )
    p.add_argument("--image-size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    p.add_argument("--n-action-steps", type=int, default=None, help="actions the policy executes per chunk")
    p.add_argument(
        "--max-delay",
        type=int,
        default=0,
        metavar="N",
        help="take over a number of control steps after the first reading drawn uniformly from 0 to N per "
        "episode (default 0: at the first reading)",
    )
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_takeover)


def _expert(args: argparse.Namespace) -> int:
    import functools

    from deco.eval.report import summarize, write_report
    from deco.eval.rollout import expert_factory, run_episodes

    factory, policy, extra = expert_factory, "scripted expert", {}
    if args.blind:
        from deco.sim.experts.blind import SWEEP_SEED, blind_expert, sweep_blind

        if args.seed + args.episodes > SWEEP_SEED:
            raise SystemExit(f"evaluation seeds must stay below the sweep's seeds ({SWEEP_SEED}+)")
        sweep = sweep_blind(
            args.task,
            args.sweep_episodes,
            progress=lambda params, ok: print(f"  sweep {params}: {ok}/{args.sweep_episodes}", flush=True),
        )
        print(sweep.table())
        factory = functools.partial(blind_expert, params=sweep.best)
        policy, extra = "touch-blind scripted expert", {"blind": sweep.to_json()}
        print(f"touch-blind expert {sweep.best or '(the expert itself)'} on seeds {args.seed}+:")

    results = run_episodes(
        factory,
        args.task,
        args.episodes,
        args.seed,
        workers=args.workers,
        video_dir=args.video_dir,
        n_videos=args.n_videos,
        render=bool(args.render or args.video_dir),
    )
    summary = summarize(results, args.task)
    if args.out:
        write_report(results, args.out, task=args.task, extra={"policy": policy, "seed": args.seed, **extra})
    print(summary["table"])
    return 0


def _record(args: argparse.Namespace) -> int:
    from deco.sim.record import record_demos

    summary = record_demos(
        args.task,
        args.episodes,
        args.out,
        fmt=args.format,
        seed=args.seed,
        image_size=tuple(args.image_size),
        overwrite=args.overwrite,
        action_noise=args.action_noise,
        noise_hold=args.noise_hold,
    )
    print(json.dumps(summary, indent=2))
    return 0


def _takeover(args: argparse.Namespace) -> int:
    import functools

    from deco.eval.rollout import checkpoint_policy
    from deco.sim.record import record_takeovers

    factory = functools.partial(
        checkpoint_policy, args.checkpoint, args.adapter, n_action_steps=args.n_action_steps
    )
    summary = record_takeovers(
        factory,
        args.task,
        args.episodes,
        args.out,
        fmt=args.format,
        seed=args.seed,
        image_size=tuple(args.image_size),
        overwrite=args.overwrite,
        max_delay=args.max_delay,
    )
    print(json.dumps(summary, indent=2))
    return 0
