"""Inference backends: the same DECO policy run by eager PyTorch or by an exported graph runtime.

torch         DecoPolicy itself (deco.policy)
onnxruntime   the network exported to ONNX (deco.backends.onnx_export), run by ONNX Runtime with the
              Euler loop in numpy (deco.backends.ort); needs `pip install onnxruntime`
openvino      the same export compiled by OpenVINO, fp32 (deco.backends.openvino_policy); needs
              `pip install openvino`
openvino-bf16 the same in bf16 (AMX / AVX-512 BF16 CPUs): faster, not fp32-equal
torch-compile DecoPolicy with its sampler compiled by torch.compile (deco.backends.compiled), on any device;
              compiled at load (minutes on a small CPU)
"""

from __future__ import annotations

import importlib
from types import ModuleType

BACKENDS = ("torch", "onnxruntime", "openvino", "openvino-bf16", "torch-compile")
EXPORTED_BACKENDS = ("onnxruntime", "openvino", "openvino-bf16")  # those that run an ONNX export on the CPU


class MissingBackendError(RuntimeError):
    """A backend (or an export format) was asked for whose package is not installed."""


def require(module: str, what: str, extra: str = "onnx") -> ModuleType:
    """Import `module` for `what`, or MissingBackendError saying how to install it (the package alone, or
    deco-policy's `extra`)."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingBackendError(
            f"{what} needs the {module} package, which is not installed ({err}): pip install {module} "
            f"(or pip install 'deco-policy[{extra}]')"
        ) from None


def check_backend(name: str) -> str:
    """`name` when it is a known backend, else a ValueError that lists them."""
    if name not in BACKENDS:
        raise ValueError(f"unknown inference backend {name!r}; choose one of {', '.join(BACKENDS)}")
    return name
