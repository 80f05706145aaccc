"""`deco export`: a checkpoint as graphs an inference runtime runs without PyTorch's eager mode."""

from __future__ import annotations

import argparse

EXPORT_FORMATS = ("onnx",)


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export a DECO checkpoint for an inference backend (ONNX)",
        description=(
            "Export a DECO checkpoint (optionally with a plug-in adapter) as encode.onnx (images, state, "
            "task and tactile to the per-chunk context), velocity.onnx (one Euler step) and "
            "onnx_policy.json (config, statistics, schedule, input names). `deco serve OUT --backend "
            "onnxruntime` serves the folder."
        ),
    )
    p.add_argument(
        "checkpoint", help="checkpoint directory (config.json, model.safetensors, normalization.json)"
    )
    p.add_argument("out_dir", help="folder to write (an earlier export there is replaced)")
    p.add_argument("--adapter", default=None, help="plug-in adapter directory to build into the export")
    p.add_argument("--format", default="onnx", choices=EXPORT_FORMATS, help="export format (default onnx)")
    p.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    import sys

    from deco.backends import MissingBackendError
    from deco.backends.onnx_export import SPEC_FILE, export_checkpoint

    try:
        out = export_checkpoint(args.checkpoint, args.out_dir, adapter=args.adapter)
    except MissingBackendError as err:
        print(f"deco export: error: {err}", file=sys.stderr)
        return 2
    files = sorted(f.name for f in out.iterdir())
    print(f"wrote {out}: {', '.join(files)} (run it with --backend onnxruntime or openvino; see {SPEC_FILE})")
    return 0
