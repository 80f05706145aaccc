"""Inference backends: the same DECO policy run by eager PyTorch or by an exported graph runtime.

torch         DecoPolicy itself (deco.policy)
onnxruntime   the network exported to ONNX (deco.backends.onnx_export), run by ONNX Runtime with the
              Euler loop in numpy (deco.backends.ort); needs `pip install onnxruntime`
"""

from __future__ import annotations

import importlib
from types import ModuleType

BACKENDS = ("torch", "onnxruntime")


class MissingBackendError(RuntimeError):
    """A backend (or an export format) was asked for whose package is not installed."""


def require(module: str, what: str) -> ModuleType:
    """Import `module` for `what`, or MissingBackendError saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingBackendError(
            f"{what} needs the {module} package, which is not installed ({err}): pip install {module} "
            "(or pip install 'deco-policy[onnx]' for both onnx and onnxruntime)"
        ) from None


def check_backend(name: str) -> str:
    """`name` when it is a known backend, else a ValueError that lists them."""
    if name not in BACKENDS:
        raise ValueError(f"unknown inference backend {name!r}; choose one of {', '.join(BACKENDS)}")
    return name
