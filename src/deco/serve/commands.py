"""`deco serve`: serve a checkpoint to robots over websockets (openpi's protocol)."""

from __future__ import annotations

import argparse
import sys


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve",
        help="serve a checkpoint to robots over websockets (openpi-client compatible)",
        description=(
            "Serve a checkpoint over websockets with msgpack-numpy frames, as openpi's policy server does: "
            "a metadata frame on connect, one action chunk per observation, GET /healthz. Binds to "
            "127.0.0.1 unless --host says otherwise (the protocol has no authentication)."
        ),
    )
    p.add_argument(
        "checkpoint", help="checkpoint directory (config.json, model.safetensors, normalization.json)"
    )
    p.add_argument(
        "--adapter", default=None, help="plug-in adapter directory to load on top of the checkpoint"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port to bind; 0 picks a free one (default 8000)")
    p.add_argument("--device", default="cpu", help="torch device for inference, e.g. cpu or cuda:0")
    p.add_argument(
        "--max-message-mb",
        type=float,
        default=32.0,
        help="largest observation message accepted, in MiB; bigger ones get an error frame (default 32)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed every connection's sampling stream")
    p.add_argument(
        "--n-action-steps",
        type=int,
        default=None,
        help="actions executed per chunk in mode 'action' (default: half the chunk)",
    )
    p.add_argument("--action-stride", type=int, default=1, help="execute every k-th action of a chunk")
    p.add_argument(
        "--temporal-ensemble-coeff",
        type=float,
        default=None,
        help="ACT-style temporal ensembling in mode 'action' with weights exp(-coeff * i)",
    )
    p.set_defaults(func=_serve)


def _serve(args: argparse.Namespace) -> int:
    import logging

    from deco.checkpoint import CheckpointError
    from deco.runtime import Policy
    from deco.serve.server import PolicyServer

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.max_message_mb <= 0:
        print(f"deco serve: --max-message-mb must be positive, got {args.max_message_mb}", file=sys.stderr)
        return 2
    try:
        policy = Policy.from_checkpoint(
            args.checkpoint,
            args.adapter,
            device=args.device,
            n_action_steps=args.n_action_steps,
            action_stride=args.action_stride,
            temporal_ensemble_coeff=args.temporal_ensemble_coeff,
            seed=args.seed,
        )
    except (CheckpointError, ValueError, KeyError, FileNotFoundError, RuntimeError) as err:
        # RuntimeError: torch refusing the device (no CUDA driver, unknown device string)
        print(f"deco serve: cannot load {args.checkpoint} on {args.device}: {err}", file=sys.stderr)
        return 2
    server = PolicyServer(
        policy, host=args.host, port=args.port, max_message_bytes=int(args.max_message_mb * 2**20)
    )
    try:
        server.run()
    except OSError as err:  # typically the port is already taken
        print(f"deco serve: cannot listen on {args.host}:{args.port}: {err}", file=sys.stderr)
        return 1
    return 0
