"""Which class runs an ONNX export for each exported backend (deco.backends.EXPORTED_BACKENDS)."""

from __future__ import annotations

from deco.backends import check_backend


def exported_policy(name: str) -> tuple[type, dict]:
    """The class that runs an ONNX export on backend `name`, and its options. The backend's package is
    imported first, so a missing one is reported before a checkpoint is exported."""
    if check_backend(name) == "onnxruntime":
        from deco.backends.ort import OnnxPolicy, import_onnxruntime

        import_onnxruntime()
        return OnnxPolicy, {}
    if name in ("openvino", "openvino-bf16"):
        from deco.backends.openvino_policy import OpenVinoPolicy, import_openvino

        import_openvino()
        return OpenVinoPolicy, {"precision": "bf16" if name == "openvino-bf16" else "fp32"}
    raise ValueError(f"backend {name!r} runs no ONNX export")
