"""`deco export --format onnx`: a DECO policy as two ONNX graphs and a JSON that says how to run them.

The split is DECO's own (deco.model.deco): `encode` runs once per chunk, `velocity` once per Euler step.

    encode.onnx     the raw batch (uint8 images [B, 3, H, W], state [B, S], task [B], taxels [B, K], keyed
                    as in deco.constants) -> img [B, L_img, D], cond [B, D] and, per block and
                    cross-attention context, keys and values [B, H, L_ctx, Dh]. The input preparation of
                    DecoPolicy.model_inputs (ImageNet normalisation, state normalisation, taxel scaling) is
                    traced into it, so both backends prepare inputs through one code path.
    velocity.onnx   img, cond, the keys and values, x_t [B, T, A] and t [B] -> velocity [B, T, A]; the
                    RoPE tables are constants.
    onnx_policy.json  format, the model config, the checkpoint's config.json, the statistics (the
                    action de-normalisation and the runtime's range checks read them), cameras, tactile
                    sensors, the Euler schedule and the graphs' input and output names, dtypes and shapes.

The Euler loop and the action de-normalisation stay outside the graphs (deco.backends.ort). The batch axis
is dynamic in both graphs. Exported with the TorchScript exporter (dynamo=False), which torch <= 2.14
still ships: it needs only the `onnx` package and exports a debug preset in a few seconds, where the
torch.export-based exporter (which also needs onnxscript) takes about 25 s on this 2-core machine.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from deco.backends import require
from deco.model.block import CrossKV
from deco.model.deco import Context
from deco.policy import DecoPolicy

ONNX_FORMAT = "deco-onnx-policy"
ONNX_VERSION = 1
OPSET = 18
ENCODE_FILE = "encode.onnx"
VELOCITY_FILE = "velocity.onnx"
SPEC_FILE = "onnx_policy.json"
_DTYPES = {
    "image": ("uint8", torch.uint8),
    "vector": ("float32", torch.float32),
    "index": ("int64", torch.int64),
}


def observation_inputs(policy: DecoPolicy) -> list[dict[str, Any]]:
    """The encode graph's inputs: one per batch key the policy reads, as `PolicyRuntime.to_batch` makes it."""
    from deco.observation import observation_features

    inputs = []
    for key, f in observation_features(policy).items():
        dtype = _DTYPES[f.kind][0]
        shape: list[Any] = ["B"]
        if f.kind == "image":
            shape += [3, *f.fitted_to]  # type: ignore[misc]
        elif f.kind == "vector":
            shape.append(f.size)
        inputs.append({"name": key, "dtype": dtype, "shape": shape})
    return inputs


def cross_names(policy: DecoPolicy) -> list[str]:
    """Names of the per-block cross-attention keys and values, in the order the graphs pass them."""
    names = []
    for i, blk in enumerate(policy.model.blocks):
        for ctx in blk.cross:
            names += [f"block{i}.{ctx}.key", f"block{i}.{ctx}.value"]
    return names


class EncodeGraph(nn.Module):
    """The raw batch tensors, in `keys` order -> img, cond and the flattened cross-attention keys/values."""

    def __init__(self, policy: DecoPolicy, keys: list[str]) -> None:
        super().__init__()
        self.policy = policy
        self.keys = keys

    def forward(self, *inputs: Tensor) -> tuple[Tensor, ...]:
        ctx = self.policy.encode(dict(zip(self.keys, inputs)))
        flat = [x for kvs in ctx.cross for k, v, _ in kvs for x in (k, v)]
        return (ctx.img, ctx.cond, *flat)


class VelocityGraph(nn.Module):
    """img, cond, the flattened cross-attention keys/values, x_t, t -> velocity; RoPE tables as constants."""

    def __init__(self, policy: DecoPolicy) -> None:
        super().__init__()
        self.model = policy.model
        h, w = policy.cfg.feature_hw
        cos, sin = self.model.rope.tables(h, w, torch.device("cpu"), torch.float32)
        self.register_buffer("rope_cos", cos.clone(), persistent=False)
        self.register_buffer("rope_sin", sin.clone(), persistent=False)
        self.num_cross = [len(blk.cross) for blk in self.model.blocks]

    def forward(self, img: Tensor, cond: Tensor, *rest: Tensor) -> Tensor:
        *flat, x_t, t = rest
        cross: list[list[CrossKV]] = []
        i = 0
        for n in self.num_cross:
            cross.append([(flat[i + 2 * j], flat[i + 2 * j + 1], None) for j in range(n)])
            i += 2 * n
        ctx = Context(img, cond, (self.rope_cos, self.rope_sin), cross)
        return self.model.velocity(ctx, x_t, t)  # [B, T, A]


def _check_exportable(policy: DecoPolicy) -> None:
    if not isinstance(policy, DecoPolicy):
        raise ValueError(
            f"only DECO policies export to ONNX; got {type(policy).__name__} (DP and ACT run on torch)"
        )
    if policy.cfg.prompt_dim:
        raise ValueError(
            f"this checkpoint attends to language prompts (prompt_dim={policy.cfg.prompt_dim}); the ONNX "
            "export has no prompt input yet"
        )
    if policy.cfg.obs_horizon != 1:
        raise ValueError(
            f"the ONNX export takes one frame per observation, got obs_horizon={policy.cfg.obs_horizon}"
        )


def example_batch(inputs: list[dict[str, Any]], b: int = 2) -> list[Tensor]:
    """Zero tensors shaped as the encode graph's inputs, with batch b (tracing, tests, benchmarks)."""
    dtypes = {name: dt for name, dt in _DTYPES.values()}
    return [torch.zeros(b, *spec["shape"][1:], dtype=dtypes[spec["dtype"]]) for spec in inputs]


def _tensor_spec(name: str, x: Tensor) -> dict[str, Any]:
    return {"name": name, "dtype": str(x.dtype).removeprefix("torch."), "shape": ["B", *x.shape[1:]]}


def export_policy(policy: DecoPolicy, out_dir: str | Path, *, adapter_sha256: str | None = None) -> Path:
    """Write encode.onnx, velocity.onnx and onnx_policy.json for a CPU `policy` into `out_dir` (atomically;
    an earlier export there is replaced, any other non-empty folder is refused)."""
    import shutil

    from deco.checkpoint import commit_dir, staging_dir

    _check_exportable(policy)
    require("onnx", "the ONNX export")  # what torch.onnx.export writes the graphs with
    if policy.device.type != "cpu":
        raise ValueError(f"export a policy on the CPU (policy.to('cpu')), got one on {policy.device}")
    final = Path(out_dir)
    if final.exists() and not (final / SPEC_FILE).is_file() and (not final.is_dir() or any(final.iterdir())):
        raise ValueError(
            f"{final} exists and is not an ONNX export (no {SPEC_FILE}); refusing to replace it: choose a new "
            "or empty folder"
        )
    tmp = staging_dir(final)
    training = policy.training
    try:
        _write_export(policy.eval(), tmp, adapter_sha256)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        policy.train(training)
    commit_dir(tmp, final)
    return final


def _write_export(policy: DecoPolicy, tmp: Path, adapter_sha256: str | None) -> None:
    from deco.checkpoint import write_json
    from deco.config import to_dict

    obs_inputs = observation_inputs(policy)
    keys = [spec["name"] for spec in obs_inputs]
    ctx_names = ["img", "cond", *cross_names(policy)]
    vel_inputs = [*ctx_names, "x_t", "t"]
    encode = EncodeGraph(policy, keys).eval()
    velocity = VelocityGraph(policy).eval()
    batch = example_batch(obs_inputs)  # batch 2, so that no size of 1 is taken for a broadcast
    with torch.no_grad():
        ctx_out = encode(*batch)
        x_t = torch.zeros(2, policy.cfg.chunk_size, policy.cfg.action_dim)  # [B, T, A]
        t = torch.ones(2)  # [B]
        _export(encode, tuple(batch), tmp / ENCODE_FILE, keys, ctx_names)
        _export(velocity, (*ctx_out, x_t, t), tmp / VELOCITY_FILE, vel_inputs, ["velocity"])
    write_json(
        tmp / SPEC_FILE,
        {
            "format": ONNX_FORMAT,
            "version": ONNX_VERSION,
            "opset": OPSET,
            "torch_version": torch.__version__,
            "model": to_dict(policy.cfg),
            "checkpoint_config": policy.checkpoint_config,  # {} for a policy not loaded from a checkpoint
            "stats": policy.normalizer.stats,
            "adapter_sha256": adapter_sha256,
            "cameras": list(policy.cameras),
            "tactile_sensors": list(policy.tactile_sensors),
            "num_steps": policy.num_steps,
            "schedule_kind": policy.schedule_kind,
            "schedule": policy.schedule().tolist(),
            "encode": {
                "file": ENCODE_FILE,
                "inputs": obs_inputs,
                "outputs": [_tensor_spec(n, x) for n, x in zip(ctx_names, ctx_out)],
            },
            "velocity": {
                "file": VELOCITY_FILE,
                "inputs": [_tensor_spec(n, x) for n, x in zip(vel_inputs, (*ctx_out, x_t, t))],
                "outputs": [_tensor_spec("velocity", x_t)],
            },
        },
    )


def _export(
    module: nn.Module, args: tuple[Tensor, ...], path: Path, inputs: list[str], outputs: list[str]
) -> None:
    with warnings.catch_warnings():
        # The exporter's notes on tracing (shape checks read as constants, which they are) and on its own
        # deprecation; the graphs are checked against eager PyTorch in tests/test_onnx_backend.py.
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module,
            args,
            str(path),
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={name: {0: "B"} for name in (*inputs, *outputs)},
            opset_version=OPSET,
            dynamo=False,
            do_constant_folding=True,
        )


def export_checkpoint(
    checkpoint: str | Path, out_dir: str | Path, *, adapter: str | Path | None = None
) -> Path:
    """`deco export CKPT [--adapter A] --format onnx OUT`: load the checkpoint on the CPU and export it."""
    from deco.baselines.policies import load_policy
    from deco.checkpoint import read_json

    policy = load_policy(checkpoint, adapter=adapter, device="cpu")
    adapter_sha = read_json(Path(adapter) / "adapter_config.json").get("adapter_sha256") if adapter else None
    return export_policy(policy, out_dir, adapter_sha256=adapter_sha)  # type: ignore[arg-type]
