"""The onnxruntime backend: an exported DECO policy (deco.backends.onnx_export) run by ONNX Runtime.
(deco.backends.openvino_policy runs the same export, and this module's Euler loop, on OpenVINO.)

`OnnxPolicy` offers what PolicyRuntime reads of a DecoPolicy (cfg, normalizer, cameras, tactile_sensors,
num_steps, checkpoint_config, predict_action_chunk(batch, noise=...)), so `deco serve` and `deco eval` run
it unchanged. One chunk is one run of encode.onnx, then the Euler loop in numpy with one run of
velocity.onnx per step, exactly as deco.flow.euler_sample integrates; the starting noise is drawn by torch
as DecoPolicy draws it, so a seed gives the same chunk on both backends. A checkpoint (not an exported
folder) is exported once into $XDG_CACHE_HOME/deco/onnx/, keyed by its files and the exporting code.

onnxruntime is imported only here, when the backend is asked for: the torch backend never needs it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

try:
    import fcntl
except ImportError:  # Windows has none: exports into the cache are then not serialised between processes
    fcntl = None  # type: ignore[assignment]

from deco.backends import require
from deco.backends.onnx_export import ENCODE_FILE, ONNX_FORMAT, ONNX_VERSION, SPEC_FILE, VELOCITY_FILE
from deco.config import model_config_from_dict
from deco.constants import OBS_STATE
from deco.data.normalize import Normalizer
from deco.flow import make_noise
from deco.policy import check_policy_args


def import_onnxruntime() -> Any:
    """The onnxruntime module, or MissingBackendError saying how to install it."""
    return require("onnxruntime", "the onnxruntime backend")


# Fields of onnx_policy.json that loading reads, with the JSON types they must have.
_SPEC_FIELDS: dict[str, type] = {
    "model": dict,
    "checkpoint_config": dict,
    "stats": dict,
    "cameras": list,
    "tactile_sensors": list,
    "num_steps": int,
    "schedule_kind": str,
    "schedule": list,
    "encode": dict,
    "velocity": dict,
}


def read_spec(folder: str | Path) -> dict[str, Any]:
    """onnx_policy.json of an exported folder, checked for its format, its fields and its graph files."""
    from deco.checkpoint import CheckpointError, read_json

    folder = Path(folder)
    where = folder / SPEC_FILE
    spec = read_json(where, finite=True)
    if spec.get("format") != ONNX_FORMAT or spec.get("version") != ONNX_VERSION:
        raise CheckpointError(
            f"{where} is not a deco ONNX export of version {ONNX_VERSION} "
            f"(format={spec.get('format')!r}, version={spec.get('version')!r}); export it again with "
            "`deco export CKPT --format onnx OUT`"
        )
    problems = [
        f"{key!r} must be {t.__name__}, got {type(spec.get(key)).__name__}"
        for key, t in _SPEC_FIELDS.items()
        if not isinstance(spec.get(key), t) or isinstance(spec.get(key), bool)
    ]
    if not problems and len(spec["schedule"]) != spec["num_steps"] + 1:
        problems.append(f"'schedule' has {len(spec['schedule'])} times for {spec['num_steps']} steps")
    if problems:
        raise CheckpointError(f"{where} is not a valid ONNX export description: " + "; ".join(problems))
    for name in (ENCODE_FILE, VELOCITY_FILE):
        if not (folder / name).is_file():
            raise CheckpointError(f"{folder} has {SPEC_FILE} but no {name}")
    return spec


class OnnxPolicy:
    """A DECO policy on two ONNX Runtime sessions (CPU), with DecoPolicy's inference interface."""

    device = torch.device("cpu")

    def __init__(self, folder: str | Path, *, threads: int | None = None) -> None:
        from deco.checkpoint import CheckpointError

        self.folder = Path(folder)
        spec = read_spec(self.folder)
        self.spec = spec
        self.checkpoint_config: dict[str, Any] = spec["checkpoint_config"]
        try:
            self.cfg = model_config_from_dict({**spec["model"], "pretrained": None})
        except (TypeError, ValueError, KeyError) as err:
            raise CheckpointError(
                f"{self.folder / SPEC_FILE}: 'model' is not a valid model config ({err})"
            ) from None
        self.cameras = tuple(spec["cameras"])
        self.tactile_sensors = tuple(spec["tactile_sensors"]) if self.cfg.uses_tactile else ()
        self.num_steps = spec["num_steps"]
        self.schedule_kind = spec["schedule_kind"]
        check_policy_args(self.cfg, self.cameras, self.tactile_sensors, self.num_steps, self.schedule_kind)
        self.adapter_sha256: str | None = spec.get("adapter_sha256")
        taxel_sensors = self.tactile_sensors if self.cfg.tactile in ("taxels", "coupled") else ()
        self.normalizer = Normalizer(
            spec["stats"],
            self.cfg.state_dim,
            self.cfg.action_dim,
            taxel_sensors,
            tactile_scale=self.cfg.tactile_scale,
            action_frame=self.cfg.action_frame,
        )
        self.times = [float(t) for t in spec["schedule"]]  # float32 values, as DecoPolicy.schedule()
        self.encode_inputs: list[dict[str, Any]] = spec["encode"]["inputs"]
        self.velocity_inputs = [s["name"] for s in spec["velocity"]["inputs"]]
        # torch's thread count (OMP_NUM_THREADS, torch.set_num_threads) unless told otherwise
        self.open_graphs(threads or torch.get_num_threads())

    def open_graphs(self, threads: int) -> None:
        """Load encode.onnx and velocity.onnx into the runtime (a subclass may use another one)."""
        ort = import_onnxruntime()
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        providers = ["CPUExecutionProvider"]
        self._velocity = ort.InferenceSession(str(self.folder / VELOCITY_FILE), options, providers=providers)
        # encode runs once per chunk: its threads sleep after it instead of spinning against velocity's
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self._encode = ort.InferenceSession(str(self.folder / ENCODE_FILE), options, providers=providers)

    def run_encode(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        return self._encode.run(None, feeds)

    def run_velocity(self, feeds: dict[str, np.ndarray]) -> np.ndarray:
        return self._velocity.run(None, feeds)[0]

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        *,
        adapter: str | Path | None = None,
        cache_dir: str | Path | None = None,
        threads: int | None = None,
        **options: Any,
    ) -> OnnxPolicy:
        """An exported folder as it is, or a checkpoint (plus adapter) exported into the cache first;
        `options` go to the class (OpenVinoPolicy's precision)."""
        return cls(exported_folder(path, adapter=adapter, cache_dir=cache_dir), threads=threads, **options)

    # ---- inference ----------------------------------------------------------------------------------
    def feeds(self, batch: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """The encode graph's inputs from a batch keyed as DecoPolicy's (tensors or arrays)."""
        feeds = {}
        for spec in self.encode_inputs:
            key = spec["name"]
            if key not in batch:
                raise KeyError(f"batch has no {key!r}; keys: {sorted(batch)}")
            value = batch[key]
            x = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
            want = list(spec["shape"][1:])
            if x.ndim != len(want) + 1 or list(x.shape[1:]) != want:
                raise ValueError(f"{key}: expected [B, {', '.join(map(str, want))}], got {list(x.shape)}")
            if spec["dtype"] == "uint8" and x.dtype != np.uint8:
                raise ValueError(f"{key}: expected uint8 images (0-255), got {x.dtype}")
            feeds[key] = np.ascontiguousarray(x, dtype=spec["dtype"])
        return feeds

    def encode(self, batch: Mapping[str, Any]) -> list[np.ndarray]:
        """img, cond and the cross-attention keys/values of a batch (velocity.onnx's first inputs)."""
        return self.run_encode(self.feeds(batch))

    def sample_chunk(
        self,
        batch: Mapping[str, Any],
        *,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Normalised action chunk [B, T, A]: Euler from noise (t=1) to data (t=0), as DecoPolicy's."""
        ctx = self.encode(batch)
        b = ctx[0].shape[0]
        if noise is None:
            noise = make_noise((b, self.cfg.chunk_size, self.cfg.action_dim), generator=generator)
        x = noise.detach().cpu().float().numpy()
        for t_cur, t_next in zip(self.times[:-1], self.times[1:]):
            t = np.full((b,), t_cur, dtype=np.float32)
            v = self.run_velocity(dict(zip(self.velocity_inputs, (*ctx, x, t))))
            x = x + np.float32(t_next - t_cur) * v  # float32, as torch scales a float32 tensor
        return torch.from_numpy(x)

    def predict_action_chunk(self, batch: Mapping[str, Any], **kw: Any) -> torch.Tensor:
        """De-normalised action chunk [B, T, A] (float32, CPU)."""
        state = batch.get(OBS_STATE)
        return self.normalizer.unnormalize_action(
            self.sample_chunk(batch, **kw), None if state is None else torch.as_tensor(state)
        )


# ---- the export cache --------------------------------------------------------------------------------
def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "deco" / "onnx"


def _export_key(path: Path, adapter: Path | None) -> str:
    """sha256 of what an export depends on: the checkpoint's (and adapter's) files, the code that builds
    and exports the network, and the torch version: a changed checkpoint or network code exports again."""
    import deco.backends.onnx_export as export_module
    import deco.data.normalize as normalize_module
    import deco.model as model_package
    import deco.policy as policy_module

    h = hashlib.sha256(f"{ONNX_FORMAT} {ONNX_VERSION} torch {torch.__version__}\n".encode())
    files = [path / n for n in ("config.json", "model.safetensors", "normalization.json")]
    if adapter is not None:
        files += [adapter / n for n in ("adapter_config.json", "adapter.safetensors", "normalization.json")]
    code = [Path(m.__file__) for m in (export_module, normalize_module, policy_module)]  # type: ignore[arg-type]
    code += sorted(Path(model_package.__file__).parent.glob("*.py"))  # type: ignore[arg-type]
    for f in files + code:
        h.update(f"{f.name}\n".encode())
        if f.is_file():
            with open(f, "rb") as fh:
                while block := fh.read(1 << 20):
                    h.update(block)
    return h.hexdigest()


def exported_folder(
    path: str | Path, *, adapter: str | Path | None = None, cache_dir: str | Path | None = None
) -> Path:
    """`path` when it is an exported folder; else the checkpoint's export in the cache, made if missing."""
    from deco.backends.onnx_export import export_checkpoint

    path = Path(path)
    if (path / SPEC_FILE).is_file():
        if adapter is not None:
            raise ValueError(
                f"{path} is an ONNX export (its adapter, if any, is built in): load it without an adapter, "
                "or export the checkpoint with --adapter"
            )
        return path
    require("onnx", "the ONNX export")  # before a long export that could not be written
    adapter = Path(adapter) if adapter is not None else None
    folder = Path(cache_dir or default_cache_dir()) / _export_key(path, adapter)[:32]
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f".{folder.name}.lock", "w") as lock:
        if fcntl is not None:  # two servers started at once: one exports, the other waits and loads it
            fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / SPEC_FILE).is_file():
            export_checkpoint(path, folder, adapter=adapter)
    return folder
