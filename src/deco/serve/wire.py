"""The wire format of the policy server: msgpack with numpy arrays in openpi's encoding, and error frames.

Frames on one websocket connection:

    server -> client  binary  msgpack map: the metadata (first frame, on connect), then one reply per request
    server -> client  text    JSON {"error": {"type": ..., "message": ...}}: that request failed; the
                              connection stays open. openpi_client's WebsocketClientPolicy raises
                              RuntimeError("Error in inference server:\\n<the JSON>") on a text frame.
    client -> server  binary  msgpack map: an observation, and/or the control keys below

Control keys (popped before the observation is checked):

    "reset": true     reset this connection's action state first (queue, ensemble, seeded stream); a
                      message with only this key is answered {"reset": true}
    "mode": "chunk"   reply {"actions": (T, A) float32, "server_timing": {...}} (the default); the timing
                      has infer_ms (the forward), queue_ms (waiting for the inference thread),
                      prev_total_ms (the previous request, receive to send), as openpi's server reports,
                      and batch_size (requests of all clients in that forward; 0 when no chunk was sampled)
    "mode": "action"  reply {"actions": (1, A)}: one `select_action` step of this connection's queue

Arrays are maps {b"__ndarray__": True, b"data": bytes, b"dtype": "<f4", b"shape": [...]} and numpy scalars
{b"__npgeneric__": True, b"data": value, b"dtype": "<i8"}, exactly as `openpi_client.msgpack_numpy`
writes them. Decoding is stricter than openpi's: only bool/int/uint/float dtypes, a shape that matches
the byte count, no msgpack extension types or timestamps, and a bounded number of values (maps of at
most 1024 keys, lists of at most 65536 items, 2**17 values in all): send arrays as numpy arrays. Its
cost is bounded by the frame's size, never by Python work per value. Nothing is ever unpickled.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import msgpack
import numpy as np

RESET_KEY = "reset"
MODE_KEY = "mode"
MODES = ("chunk", "action")

_DTYPE = re.compile(r"^[<>|=]?[biuf][1248]$")  # bool, signed/unsigned int, float; no objects or structs
_MAX_DEPTH = 32  # nesting of maps/lists; observations are flat
_MAX_MAP_LEN = 1024  # keys of one map
_MAX_ARRAY_LEN = 2**16  # items of one list (a plain list of taxels fits; an image does not)
_MAX_VALUES = 2**17  # keys, values and items of the whole message


class WireError(ValueError):
    """A frame that is not a valid message of this protocol."""


# ---- encoding -------------------------------------------------------------------------------------------
def _pack_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise TypeError(f"cannot send arrays of dtype {obj.dtype} (only bool, int, uint, float)")
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        if obj.dtype.kind not in "biuf":
            raise TypeError(f"cannot send numpy scalars of dtype {obj.dtype}")
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot send {type(obj).__name__} over the wire")


def packb(obj: Any) -> bytes:
    """msgpack bytes of `obj` (dicts, lists, str, bytes, numbers, None, numpy arrays and scalars)."""
    return msgpack.packb(obj, default=_pack_default, use_bin_type=True)


# ---- decoding -------------------------------------------------------------------------------------------
def _refuse_ext(code: int, data: bytes) -> Any:
    raise WireError(f"msgpack extension type {code} is not accepted (only plain msgpack and numpy maps)")


def _dtype(raw: Any) -> np.dtype:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw
    if not isinstance(text, str) or not _DTYPE.match(text):
        raise WireError(f"array dtype {raw!r} is not accepted (only bool, int, uint and float, e.g. '<f4')")
    return np.dtype(text)


def _unpack_numpy(obj: dict) -> Any:
    if b"__ndarray__" in obj:
        dtype = _dtype(obj.get(b"dtype"))
        shape, data = obj.get(b"shape"), obj.get(b"data")
        if not isinstance(shape, (list, tuple)) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape
        ):
            raise WireError(f"array shape must be a list of non-negative integers, got {shape!r}")
        if not isinstance(data, bytes):
            raise WireError(f"array data must be bytes, got {type(data).__name__}")
        if math.prod(shape) * dtype.itemsize != len(data):
            raise WireError(
                f"array of shape {list(shape)} and dtype {dtype.str} needs "
                f"{math.prod(shape) * dtype.itemsize} bytes, got {len(data)}"
            )
        return np.frombuffer(data, dtype=dtype).reshape(shape)
    if b"__npgeneric__" in obj:
        dtype = _dtype(obj.get(b"dtype"))
        value = obj.get(b"data")
        if isinstance(value, (list, dict, str, bytes)) or value is None:
            raise WireError(f"numpy scalar data must be a number, got {type(value).__name__}")
        try:
            with np.errstate(over="raise", invalid="raise"):
                return dtype.type(value)
        except (OverflowError, ValueError, TypeError, FloatingPointError) as err:
            raise WireError(f"numpy scalar {value!r} does not fit dtype {dtype.str}: {err}") from None
    return obj


_PLAIN = (str, bytes, int, float, bool, type(None), np.ndarray, np.generic)


def _check_tree(obj: Any) -> None:
    # msgpack turns timestamps into Timestamp objects without calling ext_hook: refuse anything unplain.
    # The budget is spent before any per-item Python work, and types are gathered at C speed.
    budget = _MAX_VALUES
    stack: list[tuple[Any, int]] = [(obj, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > _MAX_DEPTH:
            raise WireError(f"message nested deeper than {_MAX_DEPTH} levels")
        items = [*node.keys(), *node.values()] if isinstance(node, dict) else node
        budget -= len(items)
        if budget < 0:
            raise WireError(
                f"message has more than {_MAX_VALUES} values in maps and lists; send arrays as numpy arrays"
            )
        for kind in set(map(type, items)):
            if kind is not dict and kind is not list and not issubclass(kind, _PLAIN):
                raise WireError(f"msgpack value of type {kind.__name__} is not accepted")
        stack.extend((v, depth + 1) for v in items if type(v) is dict or type(v) is list)


def unpackb(data: bytes) -> Any:
    """Decode one binary frame; WireError when it is not msgpack of the accepted kinds."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"expected a binary frame, got {type(data).__name__}")
    try:
        obj = msgpack.unpackb(
            bytes(data),
            object_hook=_unpack_numpy,
            ext_hook=_refuse_ext,
            raw=False,
            max_map_len=_MAX_MAP_LEN,
            max_array_len=_MAX_ARRAY_LEN,
        )
    except WireError:
        raise
    except Exception as err:  # msgpack raises ValueError subclasses, TypeError, StackError, ...
        raise WireError(f"frame is not valid msgpack ({type(err).__name__}: {err})") from None
    _check_tree([obj])
    return obj


# ---- errors ---------------------------------------------------------------------------------------------
def error_frame(kind: str, message: str) -> str:
    """The text frame that answers a failed request."""
    return json.dumps({"error": {"type": kind, "message": message}})


def parse_error_frame(text: str) -> tuple[str, str]:
    """(type, message) of an error frame; any other text comes back as ("ServerError", text)."""
    try:
        err = json.loads(text)["error"]
        return str(err["type"]), str(err["message"])
    except (ValueError, KeyError, TypeError):
        return "ServerError", text
