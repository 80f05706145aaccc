"""Serving: the wire format, the websocket policy server and its client.

Kept import-light: `deco.serve.client` needs only numpy, websockets and msgpack, and `deco --help`
imports this package without loading torch.
"""

from __future__ import annotations

from typing import Any

_LAZY = {
    "PolicyClient": "deco.serve.client",
    "ServerError": "deco.serve.client",
    "PolicyServer": "deco.serve.server",
    "ServerThread": "deco.serve.server",
}

__all__ = list(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'deco.serve' has no attribute {name!r}")
