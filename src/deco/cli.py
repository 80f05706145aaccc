"""`deco <verb>`: each verb parses its arguments and calls one library function.

Verbs live beside the code they drive: every area module listed in `_AREAS` exposes
`add_commands(subparsers)`, and keeps its heavy imports inside the handlers so that `deco --help`
stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

_AREAS = (
    "deco.model.commands",
    "deco.data.commands",
    "deco.train.commands",
    "deco.serve.commands",
    "deco.sim.commands",
    "deco.eval.commands",
    "deco.quickstart",
    "deco.bench.commands",
    "deco.backends.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="deco",
        description="DECO: train, evaluate and serve decoupled multimodal diffusion transformer policies.",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in _AREAS:
        importlib.import_module(name).add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    try:
        result = args.func(args)
    except (KeyError, ValueError, FileNotFoundError, NotADirectoryError) as e:
        # Errors a user can act on (bad preset, file, shape): one clear line, no traceback.
        # DECO_DEBUG=1 shows the traceback.
        if os.environ.get("DECO_DEBUG"):
            raise
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"deco {args.verb}: error: {msg}", file=sys.stderr)
        return 2
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
