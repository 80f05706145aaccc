import datetime

import msgpack
import numpy as np
import pytest
from openpi_client import msgpack_numpy

from deco.serve import wire

ARRAYS = [
    np.arange(12, dtype=np.float32).reshape(3, 4),
    np.arange(24, dtype=np.uint8).reshape(2, 4, 3),
    np.arange(6, dtype=">i4").reshape(2, 3),  # big-endian survives
    np.array([True, False]),
    np.zeros((0, 5), np.float64),
    np.array(3.5, np.float16),  # 0-d
    np.arange(20, dtype=np.int16).reshape(4, 5)[:, ::2],  # not contiguous
]


@pytest.mark.parametrize("arr", ARRAYS, ids=lambda a: f"{a.dtype.str}{list(a.shape)}")
def test_arrays_round_trip_both_ways_with_openpi(arr):
    msg = {"x": arr, "nested": [arr, {"y": arr}], "scalar": np.float32(2.5), "n": 3, "s": "text"}
    for data in (msgpack_numpy.packb(msg), wire.packb(msg)):
        got = wire.unpackb(data)
        for a in (got["x"], got["nested"][0], got["nested"][1]["y"]):
            assert a.dtype == arr.dtype and a.shape == arr.shape
            np.testing.assert_array_equal(a, arr)
        assert got["scalar"] == np.float32(2.5) and got["scalar"].dtype == np.float32
        assert got["n"] == 3 and got["s"] == "text"
    theirs = msgpack_numpy.unpackb(wire.packb(msg))
    np.testing.assert_array_equal(theirs["x"], arr)
    assert theirs["x"].dtype == arr.dtype


def _array_map(dtype: str, shape, data: bytes) -> bytes:
    return msgpack.packb({"x": {b"__ndarray__": True, b"data": data, b"dtype": dtype, b"shape": shape}})


def _nested(depth: int) -> list:
    out: list = [1]
    for _ in range(depth):
        out = [out]
    return out


REFUSED = [
    ("object dtype", _array_map("|O", [1], b"\0" * 8), "dtype '|O' is not accepted"),
    ("structured dtype", _array_map("[('a', '<i4')]", [1], b"\0" * 4), "is not accepted"),
    ("complex dtype", _array_map("<c8", [1], b"\0" * 8), "is not accepted"),
    ("datetime dtype", _array_map("<M8[ns]", [1], b"\0" * 8), "is not accepted"),
    ("short data", _array_map("<f4", [2, 3], b"\0" * 20), r"needs 24 bytes, got 20"),
    ("negative shape", _array_map("<f4", [-1], b""), "non-negative integers"),
    ("data not bytes", _array_map("<f4", [1], "abcd"), "must be bytes"),  # type: ignore[arg-type]
    ("ext type", msgpack.packb({"x": msgpack.ExtType(7, b"payload")}), "extension type 7"),
    (
        "timestamp",
        msgpack.packb({"t": datetime.datetime.now(datetime.timezone.utc)}, datetime=True),
        "Timestamp",
    ),
    ("garbage", b"\xc1\xc1\xc1", "not valid msgpack"),
    ("truncated", msgpack.packb({"x": [1, 2, 3]})[:-1], "not valid msgpack"),
    ("trailing bytes", msgpack.packb(1) + b"\x01", "not valid msgpack"),
    ("deep nesting", msgpack.packb(_nested(40)), "deeper"),
]


@pytest.mark.parametrize("name,data,message", REFUSED, ids=[r[0] for r in REFUSED])
def test_unacceptable_frames_are_refused_with_a_reason(name, data, message):
    with pytest.raises(wire.WireError, match=message):
        wire.unpackb(data)


def test_packing_refuses_objects_and_unknown_types():
    with pytest.raises(TypeError, match="dtype object"):
        wire.packb({"x": np.array([object()])})
    with pytest.raises(TypeError, match="cannot send set"):
        wire.packb({"x": {1, 2}})


def test_error_frames_are_json_text_and_parse_back():
    frame = wire.error_frame("ObservationError", "observation.state: expected shape [28], got [27]")
    assert isinstance(frame, str)
    assert wire.parse_error_frame(frame) == (
        "ObservationError",
        "observation.state: expected shape [28], got [27]",
    )
    assert wire.parse_error_frame("Traceback ...") == ("ServerError", "Traceback ...")
