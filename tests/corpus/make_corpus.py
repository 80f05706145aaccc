"""Write the bad-input corpus under tests/corpus/ (run from the repository root; deterministic).

    python tests/corpus/make_corpus.py

wire/NAME.msgpack           one client frame each; wire/manifest.json says what the server must answer:
                            {"name": {"expect": "ok" | error type, "match": substring of the message}}
checkpoints/NAME.safetensors  damaged safetensors files, each used as model.safetensors and as
                            adapter.safetensors; checkpoints/json/NAME.json damaged JSON files, each used
                            as config.json, adapter_config.json and normalization.json;
                            checkpoints/manifest.json lists them and the config edits (dotted key -> value)
                            that loading must refuse (or, under "loads", accept without acting on them)

Frames are built around the observation of the debug preset used by the tests: two 12x20 cameras, a
28-D state and a task index in [0, 2). Nothing here is pickled except the one file that is a pickle on
purpose (checkpoints/pickle_renamed.safetensors); the loader must refuse it unread.
"""

from __future__ import annotations

import json
import pickle
import struct
from pathlib import Path

import msgpack
import numpy as np

ROOT = Path(__file__).parent
STATE, TASK = "observation.state", "task_index"
LEFT, RIGHT = "observation.images.left", "observation.images.right"


def obs(seed: int = 0) -> dict:
    g = np.random.default_rng(seed)
    return {
        LEFT: g.integers(0, 256, (12, 20, 3), dtype=np.uint8),
        RIGHT: g.integers(0, 256, (12, 20, 3), dtype=np.uint8),
        STATE: g.standard_normal(28).astype(np.float32),
        TASK: 1,
    }


def nd(arr: np.ndarray) -> dict:
    return {b"__ndarray__": True, b"data": arr.tobytes(), b"dtype": arr.dtype.str, b"shape": list(arr.shape)}


def packb(o) -> bytes:
    def default(x):
        if isinstance(x, np.ndarray):
            return nd(x)
        if isinstance(x, np.generic):
            return {b"__npgeneric__": True, b"data": x.item(), b"dtype": x.dtype.str}
        raise TypeError(type(x))

    return msgpack.packb(o, default=default, use_bin_type=True)


def with_(key, value) -> bytes:
    return packb({**obs(), key: value})


def raw_array(dtype: str, shape, data: bytes):
    return {b"__ndarray__": True, b"data": data, b"dtype": dtype, b"shape": shape}


def wire_cases() -> dict[str, tuple[bytes, str, str]]:
    good = packb(obs())
    deep: object = 0
    for _ in range(40):
        deep = [deep]
    c: dict[str, tuple[bytes, str, str]] = {
        # framing
        "empty": (b"", "BadMessage", "not valid msgpack"),
        "not_msgpack": (b"\xc1", "BadMessage", "not valid msgpack"),
        "truncated": (good[:-7], "BadMessage", "not valid msgpack"),
        "trailing_bytes": (good + b"\x00", "BadMessage", "not valid msgpack"),
        "array_header_4g": (b"\xdd\xff\xff\xff\xff", "BadMessage", "not valid msgpack"),
        "map_header_4g": (b"\xdf\xff\xff\xff\xff", "BadMessage", "not valid msgpack"),
        "str_header_4g": (b"\xdb\xff\xff\xff\xff", "BadMessage", "not valid msgpack"),
        "bin_header_4g": (b"\xc6\xff\xff\xff\xff", "BadMessage", "not valid msgpack"),
        "many_nils": (b"\x92" + (b"\xdc\xff\xff" + b"\xc0" * 65535) * 2, "BadMessage", "values"),
        "deep_nesting": (packb({"x": deep}), "BadMessage", "nested deeper"),
        "ext_type": (msgpack.packb({"x": msgpack.ExtType(7, b"\x80\x04N.")}), "BadMessage", "extension"),
        "timestamp": (msgpack.packb({"x": msgpack.Timestamp(1, 0)}), "BadMessage", "Timestamp"),
        "int_map_key": (msgpack.packb({1: 2}), "BadMessage", "not valid msgpack"),
        # top level
        "top_list": (packb([1, 2, 3]), "BadMessage", "expected a msgpack map"),
        "top_int": (packb(7), "BadMessage", "expected a msgpack map"),
        "top_nil": (packb(None), "BadMessage", "expected a msgpack map"),
        "top_str": (packb("observation"), "BadMessage", "expected a msgpack map"),
        "empty_map": (packb({}), "BadMessage", "empty request"),
        # numpy encoding
        "dtype_object": (with_(STATE, raw_array("|O", [1], b"\x00" * 8)), "BadMessage", "not accepted"),
        "dtype_unicode": (with_(STATE, raw_array("<U4", [1], b"\x00" * 16)), "BadMessage", "not accepted"),
        "dtype_void": (with_(STATE, raw_array("|V8", [1], b"\x00" * 8)), "BadMessage", "not accepted"),
        "dtype_complex": (with_(STATE, raw_array("<c8", [28], b"\x00" * 224)), "BadMessage", "not accepted"),
        "dtype_struct": (
            with_(STATE, raw_array("[('a','<f4')]", [1], b"\x00" * 4)),
            "BadMessage",
            "not accepted",
        ),
        "dtype_int_code": (with_(STATE, raw_array(5, [1], b"\x00" * 4)), "BadMessage", "not accepted"),
        "dtype_missing": (
            with_(STATE, {b"__ndarray__": True, b"data": b"", b"shape": [0]}),
            "BadMessage",
            "dtype",
        ),
        "shape_bytes_mismatch": (
            with_(STATE, raw_array("<f4", [28], b"\x00" * 100)),
            "BadMessage",
            "needs 112",
        ),
        "shape_negative": (with_(STATE, raw_array("<f4", [-28], b"")), "BadMessage", "non-negative"),
        "shape_not_list": (with_(STATE, raw_array("<f4", 28, b"\x00" * 112)), "BadMessage", "shape must be"),
        "shape_bool": (with_(STATE, raw_array("<f4", [True], b"\x00" * 4)), "BadMessage", "shape must be"),
        "shape_overflow": (with_(STATE, raw_array("<f4", [2**62, 2**62], b"")), "BadMessage", "needs"),
        "data_not_bytes": (with_(STATE, raw_array("<f4", [1], "abcd")), "BadMessage", "data must be bytes"),
        "data_missing": (
            with_(STATE, {b"__ndarray__": True, b"dtype": "<f4", b"shape": [0]}),
            "BadMessage",
            "data",
        ),
        "generic_str_data": (
            with_(TASK, {b"__npgeneric__": True, b"data": "1", b"dtype": "<i8"}),
            "BadMessage",
            "must be a number",
        ),
        "generic_overflow": (
            with_(TASK, {b"__npgeneric__": True, b"data": 1000, b"dtype": "|i1"}),
            "BadMessage",
            "does not fit",
        ),
        # control keys
        "mode_unknown": (with_("mode", "turbo"), "BadMessage", "'mode' must be one of"),
        "mode_int": (with_("mode", 1), "BadMessage", "'mode' must be one of"),
        "mode_array": (with_("mode", np.zeros(3)), "BadMessage", "'mode' must be one of"),
        "mode_bool_array": (with_("mode", np.ones(2, bool)), "BadMessage", "'mode' must be one of"),
        "mode_list": (with_("mode", ["chunk"]), "BadMessage", "'mode' must be one of"),
        "reset_str": (packb({"reset": "yes"}), "BadMessage", "'reset' must be true or false"),
        "reset_array": (with_("reset", np.ones(2, bool)), "BadMessage", "'reset' must be true or false"),
        "reset_generic_bool": (with_("reset", np.bool_(True)), "BadMessage", "'reset' must be true or false"),
        # observation checks
        "missing_state": (
            packb({k: v for k, v in obs().items() if k != STATE}),
            "ObservationError",
            "missing key",
        ),
        "unexpected_key": (
            with_("observation.images.wrist", obs()[LEFT]),
            "ObservationError",
            "unexpected key",
        ),
        "state_short": (with_(STATE, np.zeros(27, np.float32)), "ObservationError", "expected shape [28]"),
        "state_2d": (with_(STATE, np.zeros((1, 28), np.float32)), "ObservationError", "expected shape [28]"),
        "state_bool": (with_(STATE, np.ones(28, bool)), "ObservationError", "numeric dtype"),
        "state_nan": (with_(STATE, np.full(28, np.nan, np.float32)), "ObservationError", "NaN"),
        "state_inf_f64": (with_(STATE, np.full(28, np.inf)), "ObservationError", "NaN/inf"),
        "state_1e300_f64": (with_(STATE, np.full(28, 1e300)), "ObservationError", "float32 range"),
        "state_3.5e38_f64": (with_(STATE, np.full(28, 3.5e38)), "ObservationError", "float32 range"),
        "state_1e12": (with_(STATE, np.full(28, 1e12, np.float32)), "ObservationError", "far outside"),
        "state_str": (with_(STATE, "0" * 28), "ObservationError", "expected shape [28]"),
        "state_nested_list": (with_(STATE, [[0.0] * 28]), "ObservationError", "expected shape [28]"),
        "state_mixed_list": (with_(STATE, [0.0] * 27 + ["x"]), "ObservationError", "numeric dtype"),
        "state_map": (with_(STATE, {"a": 1}), "ObservationError", "expected shape [28]"),
        "state_nil": (with_(STATE, None), "ObservationError", "expected shape [28]"),
        "image_float": (with_(LEFT, obs()[LEFT].astype(np.float32)), "ObservationError", "dtype uint8"),
        "image_chw": (with_(LEFT, np.zeros((3, 12, 20), np.uint8)), "ObservationError", "channel-first"),
        "image_empty": (with_(LEFT, np.zeros((0, 20, 3), np.uint8)), "ObservationError", "expected an image"),
        "image_gray": (with_(LEFT, np.zeros((12, 20), np.uint8)), "ObservationError", "expected an image"),
        "image_rgba": (with_(LEFT, np.zeros((12, 20, 4), np.uint8)), "ObservationError", "expected an image"),
        "image_bytes": (with_(LEFT, b"\xff\xd8\xff\xe0 a jpeg"), "ObservationError", "expected an image"),
        "task_negative": (with_(TASK, -1), "ObservationError", "task_index"),
        "task_too_big": (with_(TASK, 2), "ObservationError", "task_index"),
        "task_float": (with_(TASK, 1.0), "ObservationError", "task_index"),
        "task_bool": (with_(TASK, True), "ObservationError", "task_index"),
        "task_array": (with_(TASK, np.array([0, 1])), "ObservationError", "task_index"),
        "task_huge": (with_(TASK, 2**63), "ObservationError", "task_index"),
        # accepted variants: the same observation in other legitimate encodings
        "ok_plain": (good, "ok", ""),
        "ok_state_f64": (with_(STATE, obs()[STATE].astype(np.float64)), "ok", ""),
        "ok_state_big_endian": (with_(STATE, obs()[STATE].astype(">f4")), "ok", ""),
        "ok_state_int": (with_(STATE, np.zeros(28, np.int64)), "ok", ""),
        "ok_state_list": (with_(STATE, obs()[STATE].tolist()), "ok", ""),
        "ok_task_generic": (with_(TASK, np.int64(1)), "ok", ""),
        "ok_task_array_of_one": (with_(TASK, np.array([1])), "ok", ""),
        "ok_odd_image_size": (with_(LEFT, np.zeros((7, 301, 3), np.uint8)), "ok", ""),
        "ok_mode_action": (with_("mode", "action"), "ok", ""),
        "ok_reset_in_obs": (with_("reset", True), "ok", ""),
        "ok_reset_only": (packb({"reset": True}), "ok", ""),
    }
    return c


# ---- checkpoints -------------------------------------------------------------------------------------
def _st(
    header: object, data: bytes = b"", *, raw_header: bytes | None = None, length: int | None = None
) -> bytes:
    h = raw_header if raw_header is not None else json.dumps(header).encode()
    return struct.pack("<Q", len(h) if length is None else length) + h + data


def safetensors_cases() -> dict[str, bytes]:
    one = {"w": {"dtype": "F32", "shape": [4], "data_offsets": [0, 16]}}
    valid = _st(one, b"\x00" * 16)
    return {
        "empty": b"",
        "seven_bytes": b"\x10\x00\x00\x00\x00\x00\x00",
        "header_length_past_file": _st(one, b"\x00" * 16, length=10**6),
        "header_length_2_63": _st(one, b"\x00" * 16, length=2**63),
        "header_length_zero": _st(one, b"\x00" * 16, length=0),
        "header_not_utf8": _st(None, b"", raw_header=b'{"w": "\xff\xfe\xfd"}'),
        "header_not_json": _st(None, b"", raw_header=b'{"w": {"dtype": '),
        "header_is_list": _st([1, 2, 3]),
        "offsets_past_end": _st(
            {"w": {"dtype": "F32", "shape": [4], "data_offsets": [0, 1600]}}, b"\x00" * 16
        ),
        "offsets_reversed": _st({"w": {"dtype": "F32", "shape": [4], "data_offsets": [16, 0]}}, b"\x00" * 16),
        "offsets_not_shape": _st({"w": {"dtype": "F32", "shape": [4], "data_offsets": [0, 8]}}, b"\x00" * 16),
        "offsets_overlap": _st(
            {
                "a": {"dtype": "F32", "shape": [4], "data_offsets": [0, 16]},
                "b": {"dtype": "F32", "shape": [4], "data_offsets": [8, 24]},
            },
            b"\x00" * 24,
        ),
        "unknown_dtype": _st({"w": {"dtype": "Q7", "shape": [4], "data_offsets": [0, 16]}}, b"\x00" * 16),
        "truncated": valid[:-5],
        "pickle_renamed": pickle.dumps({"model": [1.0, 2.0, 3.0]}, protocol=2),
        "zip_renamed": b"PK\x03\x04" + b"\x00" * 60,
        "text": b"this is not a checkpoint\n",
    }


def json_cases() -> dict[str, bytes]:
    return {
        "empty": b"",
        "list": b"[1, 2, 3]",
        "string": b'"deco"',
        "number": b"42",
        "null": b"null",
        "truncated": b'{"format": "deco-checkpoint", "model": {',
        "not_utf8": b'{"format": "\xff\xfe"}',
        "nan_literal": b'{"format": NaN}',
    }


# Edits of a valid config.json (dotted key -> JSON value) that loading must refuse with a CheckpointError,
# and edits it must accept without acting on them.
CONFIG_REFUSED = {
    "model_is_list": {"model": [1, 2]},
    "model_is_string": {"model": "debug"},
    "dim_is_string": {"model.dim": "64"},
    "depth_is_float": {"model.depth": 1.5},
    "heads_negative": {"model.heads": -2},
    "image_size_string": {"model.image_size": "big"},
    "backbone_unknown": {"model.backbone": "resnet1000"},
    "model_unknown_field": {"model.flux_capacitor": 1},
    "train_is_string": {"train": "fast"},
    "data_is_list": {"data": ["left", "right"]},
    "num_steps_zero": {"train.num_steps": 0},
    "num_steps_huge": {"train.num_steps": 10**7},
    "num_steps_string": {"train.num_steps": "5"},
    "num_steps_bool": {"train.num_steps": True},
    "cameras_string": {"data.cameras": "lr"},
    "cameras_numbers": {"data.cameras": [1, 2]},
    "hash_number": {"weights_sha256": 5},
    "hash_mismatch": {"weights_sha256": "0" * 64},
    "format_other": {"format": "lerobot"},
    "preset_number": {"preset": 3},
}
CONFIG_LOADS = {
    "pretrained_torchvision": {"model.pretrained": "torchvision"},
    "pretrained_missing_file": {"model.pretrained": "/nonexistent/resnet18.pth"},
    "pretrained_system_file": {"model.pretrained": "/etc/hostname"},
}
ADAPTER_REFUSED = {
    "base_is_string": {"base": "runs/vision/best"},
    "base_is_list": {"base": [1]},
    "base_hash_number": {"base.weights_sha256": 7},
    "base_hash_missing": {"base": {"path": "x"}},
    "model_is_string": {"model": "debug-p"},
    "adapter_hash_mismatch": {"adapter_sha256": "f" * 64},
    "format_other": {"format": "deco-checkpoint"},
}


def main() -> None:
    wire_dir = ROOT / "wire"
    wire_dir.mkdir(parents=True, exist_ok=True)
    manifest = {}
    for name, (frame, expect, match) in wire_cases().items():
        (wire_dir / f"{name}.msgpack").write_bytes(frame)
        manifest[name] = {"expect": expect, "match": match}
    (wire_dir / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    ck = ROOT / "checkpoints"
    (ck / "json").mkdir(parents=True, exist_ok=True)
    for name, data in safetensors_cases().items():
        (ck / f"{name}.safetensors").write_bytes(data)
    for name, data in json_cases().items():
        (ck / "json" / f"{name}.json").write_bytes(data)
    (ck / "manifest.json").write_text(
        json.dumps(
            {
                "safetensors": sorted(safetensors_cases()),
                "json": sorted(json_cases()),
                "config_refused": CONFIG_REFUSED,
                "config_loads": CONFIG_LOADS,
                "adapter_refused": ADAPTER_REFUSED,
            },
            indent=1,
            sort_keys=True,
        )
        + "\n"
    )
    print(
        f"wrote {len(manifest)} frames and {len(safetensors_cases()) + len(json_cases())} files under {ROOT}"
    )


if __name__ == "__main__":
    main()
