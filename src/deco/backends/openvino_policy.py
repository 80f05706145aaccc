"""The openvino backends: the ONNX export of deco.backends.onnx_export compiled by OpenVINO for the CPU.

`OpenVinoPolicy` is `OnnxPolicy` (the same export, inputs, Euler loop in numpy and noise) with the two
graphs compiled by OpenVINO instead of run by ONNX Runtime. precision "fp32" pins OpenVINO's inference
precision to f32, so the actions equal PyTorch's fp32 ones to rounding (backend "openvino"). On CPUs with
AMX or AVX-512 BF16 OpenVINO would otherwise pick bf16 by itself; precision "bf16" asks for that
(backend "openvino-bf16"): faster, with the action difference benchmarks/inference.py reports.

One precision per process: OpenVINO's CPU plugin is loaded once per process and shared by every compiled
model. With an f32 and a bf16 compilation of one export in the same process (f32, then bf16, on a debug-p
export, on a CPU with AMX), the heap was corrupted and the process segfaulted minutes later in unrelated
code; either precision alone ran the same test suite clean. So the first OpenVinoPolicy of a process fixes
its precision and a policy of the other precision is refused with that reason (run it in another process,
as benchmarks/inference.py does).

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
_process_precision: Precision | None = None  # set by the first compilation in this process (module docstring)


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
        global _process_precision
        ov = import_openvino()
        if _process_precision not in (None, self.precision):
            raise RuntimeError(
                f"this process already runs OpenVINO in {_process_precision}; OpenVINO in {self.precision} "
                "must run in another process: the two precisions in one process corrupted its memory "
                "(see deco.backends.openvino_policy)"
            )
        _process_precision = self.precision  # claimed before compiling: a failed compilation counts too
        core = ov.Core()
        config = {
            "INFERENCE_PRECISION_HINT": _HINT[self.precision],
            "INFERENCE_NUM_THREADS": threads,
            "PERFORMANCE_HINT": "LATENCY",  # one request at a time: all threads on it
        }
        self._encode = core.compile_model(str(self.folder / ENCODE_FILE), "CPU", config)
        self._velocity = core.compile_model(str(self.folder / VELOCITY_FILE), "CPU", config)

    # Inputs and outputs are copied (CompiledModel.__call__ shares the inputs' memory by default), so the
    # compiled models never hold arrays that numpy reuses or frees; the copies cost microseconds a chunk.
    def run_encode(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        out = self._encode(feeds, share_inputs=False, share_outputs=False)
        return [out[port] for port in self._encode.outputs]

    def run_velocity(self, feeds: dict[str, np.ndarray]) -> np.ndarray:
        out = self._velocity(feeds, share_inputs=False, share_outputs=False)
        return out[self._velocity.outputs[0]]
