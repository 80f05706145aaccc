"""The openvino backends: the ONNX export of deco.backends.onnx_export compiled by OpenVINO for the CPU.

`OpenVinoPolicy` is `OnnxPolicy` (the same export, inputs, Euler loop in numpy and noise) with the two
graphs compiled by OpenVINO instead of run by ONNX Runtime. precision "fp32" pins OpenVINO's inference
precision to f32, so the actions equal PyTorch's fp32 ones to rounding (backend "openvino"). On CPUs with
AMX or AVX-512 BF16 OpenVINO would otherwise pick bf16 by itself; precision "bf16" asks for that
(backend "openvino-bf16"): faster, with the action difference benchmarks/inference.py reports.

openvino is imported only here, when the backend is asked for.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np

from deco.backends import require
from deco.backends.onnx_export import ENCODE_FILE, VELOCITY_FILE
from deco.backends.ort import OnnxPolicy

Precision = Literal["fp32", "bf16"]
_HINT = {"fp32": "f32", "bf16": "bf16"}


def import_openvino() -> Any:
    """The openvino module, or MissingBackendError saying how to install it."""
    return require("openvino", "the openvino backend", extra="openvino")


class OpenVinoPolicy(OnnxPolicy):
    """A DECO policy on two OpenVINO compiled models (CPU), with DecoPolicy's inference interface."""

    def __init__(
        self, folder: str | Path, *, threads: int | None = None, precision: Precision = "fp32"
    ) -> None:
        if precision not in _HINT:
            raise ValueError(f"unknown OpenVINO precision {precision!r}; choose 'fp32' or 'bf16'")
        self.precision = precision
        super().__init__(folder, threads=threads)

    def open_graphs(self, threads: int) -> None:
        ov = import_openvino()
        core = ov.Core()
        config = {
            "INFERENCE_PRECISION_HINT": _HINT[self.precision],
            "INFERENCE_NUM_THREADS": threads,
            "PERFORMANCE_HINT": "LATENCY",  # one request at a time: all threads on it
        }
        self._encode = core.compile_model(str(self.folder / ENCODE_FILE), "CPU", config)
        self._velocity = core.compile_model(str(self.folder / VELOCITY_FILE), "CPU", config)

    def run_encode(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        out = self._encode(feeds)  # copies of the outputs: they outlive the next request
        return [out[port] for port in self._encode.outputs]

    def run_velocity(self, feeds: dict[str, np.ndarray]) -> np.ndarray:
        return self._velocity(feeds)[self._velocity.outputs[0]]
