"""`deco serve`: serve a checkpoint to robots over websockets (openpi's protocol)."""

from __future__ import annotations

import argparse
import math
import os
import sys

from deco.backends import BACKENDS


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve",
        help="serve a checkpoint to robots over websockets (openpi-client compatible)",
        description=(
            "Serve a checkpoint over websockets with msgpack-numpy frames, as openpi's policy server does: "
            "a metadata frame on connect (ws://HOST:PORT/), one action chunk per observation, GET /healthz. "
            "Binds to 127.0.0.1 unless --host says otherwise; set an API key (DECO_API_KEY) before serving "
            "on a network. Browser origins are refused unless --allow-origin lets one in."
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
        "--backend",
        default="torch",
        choices=BACKENDS,
        help="inference backend: torch, or onnxruntime, openvino (fp32) or openvino-bf16 (CPU; a DECO "
        "checkpoint is exported to ONNX at the first load, or pass a `deco export` folder as the "
        "checkpoint), or torch-compile (DECO's sampler compiled before serving; each new batch size of "
        "clients compiles once more); default torch",
    )
    p.add_argument(
        "--max-message-mb",
        type=float,
        default=32.0,
        help="largest observation message accepted, in MiB; a bigger one closes its connection with code "
        "1009 (default 32)",
    )
    p.add_argument(
        "--api-key",
        default=os.environ.get("DECO_API_KEY"),
        help="require the header 'Authorization: Api-Key KEY' (openpi-client's api_key=...); default: "
        "the DECO_API_KEY environment variable, else no key",
    )
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="let in requests from this browser origin, e.g. http://localhost:3000 (repeatable); "
        "requests with any other Origin header are refused",
    )
    p.add_argument("--max-connections", type=int, default=16, help="clients served at once (default 16)")
    p.add_argument(
        "--idle-timeout",
        type=float,
        default=600.0,
        help="close a connection that completes no message for this many seconds; 0 = never (default 600)",
    )
    p.add_argument(
        "--max-batch", type=int, default=16, help="requests of different clients sampled in one forward"
    )
    p.add_argument(
        "--batch-wait-ms",
        type=float,
        default=5.0,
        help="longest wait for other clients' requests before a forward (default 5; 0 = no wait)",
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
        "--clamp-state",
        action="store_true",
        help="clamp each observed state to the training data's per-joint [min, max] before the network "
        "sees it (the metadata says so)",
    )
    p.add_argument(
        "--noise-scale",
        type=float,
        default=1.0,
        help="multiply the sampler's starting noise by this (default 1, as trained; 0: each chunk a "
        "deterministic function of the observation; the metadata says so)",
    )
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
    from deco.runtime import PolicyRuntime
    from deco.serve.server import PolicyServer

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if not (math.isfinite(args.max_message_mb) and 0 < args.max_message_mb <= 2048):
        print(
            f"deco serve: --max-message-mb must be in (0, 2048], got {args.max_message_mb}", file=sys.stderr
        )
        return 2
    if not math.isfinite(args.idle_timeout) or args.idle_timeout < 0:
        print(f"deco serve: --idle-timeout must be >= 0 seconds, got {args.idle_timeout}", file=sys.stderr)
        return 2
    try:
        server_options = dict(
            host=args.host,
            port=args.port,
            max_message_bytes=max(1, int(args.max_message_mb * 2**20)),
            max_connections=args.max_connections,
            idle_timeout=args.idle_timeout or None,
            api_key=args.api_key or None,
            allowed_origins=args.allow_origin,
            max_batch=args.max_batch,
            batch_wait_ms=args.batch_wait_ms,
        )
        PolicyServer.check_options(**server_options)
    except ValueError as err:
        print(f"deco serve: {err}", file=sys.stderr)
        return 2
    try:
        policy = PolicyRuntime.from_checkpoint(
            args.checkpoint,
            args.adapter,
            device=args.device,
            n_action_steps=args.n_action_steps,
            action_stride=args.action_stride,
            temporal_ensemble_coeff=args.temporal_ensemble_coeff,
            seed=args.seed,
            backend=args.backend,
            clamp_state=args.clamp_state,
            noise_scale=args.noise_scale,
        )
    except (CheckpointError, ValueError, KeyError, TypeError, OSError, RuntimeError) as err:
        # RuntimeError: torch refusing the device (no CUDA driver, unknown device string)
        print(f"deco serve: cannot load {args.checkpoint} on {args.device}: {err}", file=sys.stderr)
        return 2
    server = PolicyServer(policy, **server_options)
    try:
        server.run()
    except OSError as err:  # typically the port is already taken
        print(f"deco serve: cannot listen on {args.host}:{args.port}: {err}", file=sys.stderr)
        return 1
    return 0
