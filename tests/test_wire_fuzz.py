"""The bad-input campaign for the wire: the corpus under tests/corpus/wire replayed against a real server,
and a bounded hypothesis fuzz of the decoder and of the server's reply path.

The budget is fixed and the examples derandomized, so CI runs the same few hundred cases in seconds;
`DECO_FUZZ_EXAMPLES=20000 pytest tests/test_wire_fuzz.py` runs a longer, random campaign.
"""

import asyncio
import contextlib
import json
import os
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deco.runtime import PolicyRuntime
from deco.serve import wire
from deco.serve.client import open_connection
from deco.serve.server import PolicyServer
from test_runtime import make_checkpoint, make_obs

CORPUS = Path(__file__).parent / "corpus" / "wire"
MANIFEST = json.loads((CORPUS / "manifest.json").read_text())
EXAMPLES = int(os.environ.get("DECO_FUZZ_EXAMPLES", "0"))
ERROR_TYPES = {"BadMessage", "ObservationError", "NonFiniteAction", "InferenceError"}  # never InternalError


def budget(n: int):
    return settings(
        max_examples=EXAMPLES or n,
        derandomize=not EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@pytest.fixture(scope="module")
def running(tmp_path_factory):
    ckpt = make_checkpoint(tmp_path_factory.mktemp("fuzz") / "ckpt")
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=0)
    with PolicyServer(policy, port=0, max_message_bytes=2**20).run_in_thread() as server:
        yield server


def check_reply(reply: str | bytes, chunk_size: int = 8) -> str:
    """The reply's kind: "ok" for a valid reply (finite float32 actions), else the error type."""
    if isinstance(reply, str):
        kind, message = wire.parse_error_frame(reply)
        assert kind in ERROR_TYPES and message, reply
        return kind
    body = wire.unpackb(reply)
    if body == {"reset": True}:
        return "ok"
    actions = body["actions"]
    assert actions.dtype == np.float32 and actions.shape in ((chunk_size, 28), (1, 28))
    assert np.isfinite(actions).all(), "a non-finite action reached the client"
    return "ok"


# ---- the corpus ----------------------------------------------------------------------------------------
def test_every_corpus_frame_gets_the_answer_the_manifest_names(running):
    ws = open_connection(f"ws://127.0.0.1:{running.port}", max_size=None)
    wire.unpackb(ws.recv(timeout=30))
    good = (CORPUS / "ok_plain.msgpack").read_bytes()
    tried = handled = 0
    for name, want in sorted(MANIFEST.items()):
        ws.send((CORPUS / f"{name}.msgpack").read_bytes())
        reply = ws.recv(timeout=60)
        kind = check_reply(reply)
        tried += 1
        assert kind == want["expect"], f"{name}: got {kind}: {reply if isinstance(reply, str) else ''}"
        if isinstance(reply, str):
            assert want["match"] in wire.parse_error_frame(reply)[1], f"{name}: {reply}"
        ws.send(good)  # the connection is still usable
        assert check_reply(ws.recv(timeout=60)) == "ok", name
        handled += 1
    ws.close()
    assert tried == handled == len(MANIFEST) >= 80


def test_the_corpus_is_what_its_generator_writes(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_corpus", CORPUS.parent / "make_corpus.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, (frame, expect, match) in module.wire_cases().items():
        assert (CORPUS / f"{name}.msgpack").read_bytes() == frame, name
        assert MANIFEST[name] == {"expect": expect, "match": match}
    assert sorted(module.wire_cases()) == sorted(MANIFEST)


# ---- the decoder ---------------------------------------------------------------------------------------
@budget(400)
@given(st.binary(max_size=512))
def test_arbitrary_bytes_decode_or_raise_wire_error(data):
    with contextlib.suppress(wire.WireError):
        wire.unpackb(data)


DTYPES = ["<f4", "<f8", ">f4", "|u1", "<i8", "|b1", "<f2", "|O", "<U3", "|V4", "<c8", "x", "", "<f16", "|S3"]
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**64), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.binary(max_size=16),
)
fake_arrays = st.builds(
    lambda dtype, shape, data: {b"__ndarray__": True, b"dtype": dtype, b"shape": shape, b"data": data},
    st.sampled_from(DTYPES) | st.integers(-3, 3) | st.none(),
    st.lists(st.integers(-2, 40), max_size=4) | st.integers() | st.text(max_size=3),
    st.binary(max_size=64) | st.text(max_size=4),
)
fake_generics = st.builds(
    lambda dtype, data: {b"__npgeneric__": True, b"dtype": dtype, b"data": data},
    st.sampled_from(DTYPES),
    scalars,
)
values = st.recursive(
    scalars | fake_arrays | fake_generics,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=20,
)


@budget(300)
@given(values)
def test_structured_msgpack_decodes_to_plain_values_or_raises_wire_error(value):
    try:
        frame = msgpack.packb(value, use_bin_type=True)
    except (OverflowError, ValueError, TypeError):
        return  # not encodable as msgpack at all
    try:
        decoded = wire.unpackb(frame)
    except wire.WireError:
        return
    wire.packb(decoded)  # whatever decodes is plain enough to send back


# ---- the reply path ------------------------------------------------------------------------------------
OBS = make_obs(0, hw=(12, 20))
KEYS = sorted(OBS)
array_values = st.builds(
    lambda dtype, shape, seed: np.random.default_rng(seed).integers(0, 255, shape).astype(dtype),
    st.sampled_from(["uint8", "float32", "float64", "int64", "bool", "float16", "uint16"]),
    st.lists(st.integers(0, 30), max_size=3),
    st.integers(0, 2**16),
)
special = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, 3.5e38, 1e12, -1e12, 0.0, 1e-45])
mutations = st.one_of(
    st.tuples(st.just("set"), st.sampled_from([*KEYS, "mode", "reset", "extra"]), values | array_values),
    st.tuples(st.just("drop"), st.sampled_from(KEYS), st.none()),
    st.tuples(st.just("state"), st.integers(0, 27), special),
    st.tuples(st.just("mode"), st.sampled_from(["chunk", "action", "reset", ""]), st.booleans()),
)


def mutate(obs: dict, edits: list) -> dict:
    out = dict(obs)
    for kind, key, value in edits:
        if kind == "set":
            out[key] = value
        elif kind == "drop":
            out.pop(key, None)
        elif kind == "state" and isinstance(out.get("observation.state"), np.ndarray):
            state = out["observation.state"].astype(np.float64)
            if state.shape == (28,):
                state[key] = value
                out["observation.state"] = state
        elif kind == "mode":
            out["mode"], out["reset"] = key, value
    return out


@budget(120)
@given(st.lists(mutations, max_size=4))
def test_the_reply_path_answers_every_mutated_observation_without_raising(running, edits):
    server = running.server
    request = mutate(OBS, edits)
    try:
        frame = wire.packb(request)
    except TypeError:  # something numpy cannot put on the wire (e.g. float16 scalars are fine; objects)
        frame = msgpack.packb(request, default=lambda o: str(o), use_bin_type=True)
    session = server.policy.session()
    reply = asyncio.run_coroutine_threadsafe(server._reply(session, frame, None), running._loop).result(120)
    check_reply(reply)
