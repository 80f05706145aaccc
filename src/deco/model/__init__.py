"""The DECO network: a plain nn.Module tree (see deco.model.deco for the shape legend).

Exports load on first use, so that importing `deco.model.commands` (for `deco --help`) stays cheap.
"""

from __future__ import annotations

from typing import Any

__all__ = ["DECO", "Context", "count_parameters", "is_plugin_parameter", "mark_trainable"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from deco.model import deco

        return getattr(deco, name)
    raise AttributeError(f"module 'deco.model' has no attribute {name!r}")
