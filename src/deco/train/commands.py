"""`deco train`."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train a DECO policy (vision, plug-in or from scratch); torchrun -m deco train for several GPUs",
        description="Train a preset on a dataset. Stage comes from the preset (override with --set stage=...).",
    )
    p.add_argument("--preset", help="preset name (required unless --resume)")
    p.add_argument("--data", help="dataset root: DECO-50 layout or LeRobot v3/v2.1")
    p.add_argument("--out", help="run directory (default runs/<preset>)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--steps", type=int, help="optimiser steps")
    g.add_argument("--epochs", type=int, help="passes over the training episodes")
    p.add_argument("--init-from", help="checkpoint to start from (the vision base for the plug-in stage)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its latest checkpoint")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--batch-size", type=int, help="per-process batch")
    p.add_argument("--lr", type=float, help="peak learning rate")
    p.add_argument("--num-workers", type=int, help="DataLoader workers per process")
    p.add_argument("--skip-bad", action="store_true", help="skip and report bad episodes")
    from deco.data.commands import add_key_arguments

    add_key_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a TrainConfig or ModelConfig field, e.g. --set ema_decay=0 --set depth=4",
    )
    p.set_defaults(func=_train)


def build_spec(args: argparse.Namespace):
    import dataclasses

    from deco.checkpoint import read_json
    from deco.config import (
        TrainConfig,
        get_preset,
        model_config_from_dict,
        override,
        train_config_from_dict,
    )
    from deco.train.trainer import RunSpec

    if args.resume:
        run = Path(args.resume)
        saved = read_json(run / "config.json")
        preset, model = saved["preset"], model_config_from_dict(saved["model"])
        train, data = train_config_from_dict(saved["train"]), args.data or saved["data"]
        steps, init_from = args.steps or saved["steps"], saved.get("init_from")
        out = run
        keys = {k: getattr(args, k, None) or saved.get(k) for k in ("camera_keys", "tactile_keys")}
    else:
        if not args.preset or not args.data:
            raise ValueError("--preset and --data are required (or --resume RUN_DIR)")
        p = get_preset(args.preset)
        preset, model, train, data = p.name, p.model, p.train, args.data
        steps, init_from = args.steps, args.init_from
        out = Path(args.out or f"runs/{p.name}")
        keys = {k: getattr(args, k, None) for k in ("camera_keys", "tactile_keys")}
    model_fields = {f.name for f in dataclasses.fields(model)}  # DECO's ModelConfig or a baseline's
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    m_sets = [s for s in args.set if s.partition("=")[0] in model_fields]
    t_sets = [s for s in args.set if s.partition("=")[0] not in model_fields]
    unknown = [s for s in t_sets if s.partition("=")[0] not in train_fields]
    if unknown:
        override(train, unknown)  # raises with a "did you mean"
    model = override(model, m_sets) if m_sets else model
    quick = {"batch_size": args.batch_size, "lr": args.lr, "num_workers": args.num_workers}
    train = dataclasses.replace(override(train, t_sets), **{k: v for k, v in quick.items() if v is not None})
    return RunSpec(
        preset=preset,
        model=model,
        train=train,
        data=str(data),
        out=out,
        steps=steps,
        epochs=args.epochs,
        init_from=init_from,
        resume=bool(args.resume),
        device=args.device,
        skip_bad=args.skip_bad,
        progress=not args.no_progress,
        **keys,
    )


def _train(args: argparse.Namespace) -> int:
    from deco.train.trainer import train

    path = train(build_spec(args))
    print(f"checkpoint: {path}")
    return 0
