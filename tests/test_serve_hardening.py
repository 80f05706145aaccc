"""The policy server under hostile or broken input (issue 12, items 1-6): every request gets an answer
that a robot can act on, never a non-finite action, and no client can exhaust the server."""

import contextlib
import socket
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
import torch
from openpi_client.websocket_client_policy import WebsocketClientPolicy
from websockets.exceptions import ConnectionClosed, InvalidStatus

from deco.cli import main
from deco.constants import OBS_STATE
from deco.runtime import NonFiniteActionError, PolicyRuntime
from deco.serve import wire
from deco.serve.batching import Batcher
from deco.serve.client import PolicyClient, ServerError, open_connection
from deco.serve.server import PolicyServer
from test_runtime import make_checkpoint, make_obs

pytestmark = pytest.mark.filterwarnings(
    "ignore:connect\\(\\) must be used as a context manager:DeprecationWarning"
)

SEED = 0
OBS = [make_obs(i) for i in range(4)]


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("hardening") / "ckpt")


@pytest.fixture(scope="module")
def expected(ckpt):
    local = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    return [local.predict_action_chunk(o) for o in OBS]


@pytest.fixture(scope="module")
def server(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    with PolicyServer(policy, port=0, max_message_bytes=2**20).run_in_thread() as running:
        yield running


def assert_same(got, want, **kw):
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5, **kw)


def _error_of(ws, frame) -> tuple[str, str]:
    ws.send(frame)
    reply = ws.recv(timeout=60)
    assert isinstance(reply, str), "expected an error frame"
    return wire.parse_error_frame(reply)


def _connect(port, **kw):
    ws = open_connection(f"ws://127.0.0.1:{port}", max_size=None, **kw)
    wire.unpackb(ws.recv(timeout=30))  # metadata
    return ws


# ---- item 1: control keys of any type -----------------------------------------------------------------
@pytest.mark.parametrize(
    "control",
    [
        {"mode": np.frombuffer(b"chunk", np.uint8)},
        {"mode": np.zeros(3)},
        {"mode": np.ones(2, bool)},
        {"mode": ["chunk"]},
        {"mode": {"a": 1}},
        {"reset": np.ones(2, bool)},
    ],
    ids=["mode-bytes-array", "mode-float-array", "mode-bool-array", "mode-list", "mode-map", "reset-array"],
)
def test_control_keys_of_any_type_get_an_error_frame(server, expected, control):
    ws = _connect(server.port)
    kind, message = _error_of(ws, wire.packb({**OBS[0], **control}))
    assert kind == "BadMessage" and ("'mode' must be" in message or "'reset' must be" in message), message
    ws.send(wire.packb(OBS[0]))
    assert_same(wire.unpackb(ws.recv(timeout=60))["actions"], expected[0])
    ws.close()


# ---- item 2: nothing non-finite in, nothing non-finite out ---------------------------------------------
@pytest.mark.parametrize(
    "state,needle",
    [
        (np.full(28, 1e300), "within float32 range"),
        (np.full(28, 3.5e38), "within float32 range"),
        (np.full(28, -1e39), "within float32 range"),
        (np.full(28, 1e12), "far outside the training range"),
        (np.concatenate([np.zeros(27), [1e7]]).astype(np.float32), "far outside the training range"),
    ],
    ids=["1e300", "3.5e38", "-1e39", "1e12", "one-dim-1e7"],
)
def test_states_that_overflow_or_lie_far_outside_training_are_refused(server, expected, state, needle):
    ws = _connect(server.port)
    kind, message = _error_of(ws, wire.packb({**OBS[0], OBS_STATE: state}))
    assert kind == "ObservationError" and needle in message, message
    ws.send(wire.packb(OBS[0]))
    assert_same(wire.unpackb(ws.recv(timeout=60))["actions"], expected[0])
    ws.close()


def test_normal_states_pass_the_range_check(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    for i in range(20):
        policy.check_observation(make_obs(100 + i))
    policy.check_observation({**OBS[0], OBS_STATE: np.full(28, 50.0)})  # well outside, not far outside
    loose = PolicyRuntime.from_checkpoint(ckpt, range_tolerance=None)
    loose.check_observation({**OBS[0], OBS_STATE: np.full(28, 1e12)})  # the check can be turned off


@pytest.fixture
def nan_policy(ckpt):
    """A policy whose network has gone bad after loading (a flipped bit, a broken GPU): NaN actions."""
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    with torch.no_grad():
        next(p for n, p in policy.net.named_parameters() if n.endswith("weight")).fill_(float("nan"))
    return policy


def test_a_non_finite_chunk_never_leaves_the_runtime(nan_policy):
    with pytest.raises(NonFiniteActionError, match="NaN/inf action values"):
        nan_policy.predict_action_chunk(OBS[0])
    with pytest.raises(NonFiniteActionError):
        nan_policy.select_action(OBS[0])


def test_a_non_finite_chunk_is_an_error_frame_and_the_server_keeps_serving(nan_policy):
    with (
        PolicyServer(nan_policy, port=0).run_in_thread() as running,
        PolicyClient("127.0.0.1", running.port, timeout=60) as client,
    ):
        for send in (client.infer, client.select_action):
            with pytest.raises(ServerError, match="NaN/inf") as info:
                send(OBS[0])
            assert info.value.kind == "NonFiniteAction"
        assert client.metadata["action_dim"] == 28


# ---- item 3: decoding is bounded and off the event loop ------------------------------------------------
def test_a_frame_of_millions_of_values_is_refused_quickly(server, expected):
    n = 2**20 - 16
    frame = b"\xdd" + n.to_bytes(4, "big") + b"\xc0" * n  # one list of a million nils, under the limit
    ws = _connect(server.port)
    kind, message = _error_of(ws, frame)
    assert kind == "BadMessage" and "exceeds max_array_len" in message, message
    nested = b"\xdc\x00\x10" + (b"\xdc\x40\x00" + b"\xc0" * 2**14) * 16  # 16 lists of 16384 nils
    kind, message = _error_of(ws, nested)
    assert kind == "BadMessage" and "more than 131072 values" in message, message
    ws.send(wire.packb(OBS[0]))
    assert_same(wire.unpackb(ws.recv(timeout=60))["actions"], expected[0])
    ws.close()


class GatedPolicy(PolicyRuntime):
    """The real policy, held inside the forward until the test lets it go; records each batch size."""

    def __init__(self, net, **kw):
        super().__init__(net, **kw)
        self.entered = threading.Event()
        self.release = threading.Event()
        self.sizes: list[int] = []

    def predict_batch(self, batches, noise):
        self.sizes.append(len(batches))
        self.entered.set()
        assert self.release.wait(30)
        return super().predict_batch(batches, noise)


def test_requests_that_arrive_together_share_one_forward_and_get_their_own_chunks(ckpt, expected):
    policy = GatedPolicy(PolicyRuntime.from_checkpoint(ckpt).net, seed=SEED)
    with PolicyServer(policy, port=0, batch_wait_ms=0).run_in_thread() as running:
        clients = [PolicyClient("127.0.0.1", running.port, timeout=60) for _ in range(4)]
        replies: dict[int, list] = {i: [] for i in range(4)}

        def run(i, obs):
            replies[i].append(clients[i].infer(obs))

        first = threading.Thread(target=run, args=(0, OBS[0]))
        first.start()
        assert policy.entered.wait(30)  # client 0's forward is running and held
        others = [threading.Thread(target=run, args=(i, OBS[i])) for i in (1, 2, 3)]
        for t in others:
            t.start()
        deadline = time.monotonic() + 30  # the three requests are decoded and queued behind the held forward
        while running.server._batcher._jobs.qsize() < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        policy.release.set()
        for t in [first, *others]:
            t.join(60)
        assert policy.sizes[:2] == [1, 3], policy.sizes  # the three waiting clients went through one forward
        for i in range(4):
            reply = replies[i][0]
            # each fresh seeded connection draws the first noise of its own stream: client i's chunk for
            # OBS[i] is what a lone fresh runtime gives for OBS[i]
            alone = PolicyRuntime.from_checkpoint(ckpt, seed=SEED).predict_action_chunk(OBS[i])
            assert_same(reply["actions"], alone, err_msg=f"client {i}")
        assert replies[1][0]["server_timing"]["batch_size"] == 3
        # a second round: each client's stream has moved on by exactly one chunk
        second = [c.infer(OBS[0])["actions"] for c in clients]
        for i, got in enumerate(second):
            assert_same(got, _second_chunk(ckpt, OBS[i], OBS[0]), err_msg=f"client {i}")
        for c in clients:
            c.close()


def _second_chunk(ckpt, first_obs, second_obs):
    local = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    local.predict_action_chunk(first_obs)
    return local.predict_action_chunk(second_obs)


def test_batched_chunks_equal_the_chunks_sampled_alone(ckpt):
    runtime = PolicyRuntime.from_checkpoint(ckpt)
    sessions = [runtime.session() for _ in range(3)]
    for i, s in enumerate(sessions):
        s._generator = torch.Generator().manual_seed(10 + i)
    noises = [s.draw_noise() for s in sessions]
    batcher = Batcher(runtime, max_batch=8, max_wait_s=0.5, in_progress=lambda: 3)
    try:
        futures = [batcher.submit(runtime.to_batch(o), n) for o, n in zip(OBS, noises)]
        done = [f.result(60) for f in futures]
    finally:
        batcher.close()
    assert [d.batch_size for d in done] == [3, 3, 3]
    for o, n, d in zip(OBS, noises, done):
        assert_same(d.chunk, runtime.predict_action_chunk(o, noise=n))


# ---- item 4: bounded connections, bytes and idleness ---------------------------------------------------
def test_connections_beyond_the_cap_are_refused_until_one_closes(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    with PolicyServer(policy, port=0, max_connections=2).run_in_thread() as running:
        a, b = _connect(running.port), _connect(running.port)
        with pytest.raises(InvalidStatus) as info:
            _connect(running.port)
        assert info.value.response.status_code == 503
        a.close()
        deadline = time.monotonic() + 10
        while running.server._connections > 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        c = _connect(running.port)
        c.close()
        b.close()


def _masked_frame_header(length: int) -> bytes:
    # FIN + binary; a client frame is masked, here with a zero key (payload unchanged)
    return b"\x82\xff" + length.to_bytes(8, "big") + b"\x00\x00\x00\x00"


def test_a_stalled_partial_frame_and_an_idle_client_are_closed(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    with PolicyServer(policy, port=0, idle_timeout=0.5).run_in_thread() as running:
        idle = _connect(running.port)
        stalled = _connect(running.port)
        stalled.socket.sendall(_masked_frame_header(100_000) + b"\x00" * 1000)  # never finished
        for ws in (idle, stalled):
            with pytest.raises(ConnectionClosed) as info:
                ws.recv(timeout=30)
            assert info.value.rcvd is not None and info.value.rcvd.code == 1001
        with PolicyClient("127.0.0.1", running.port, timeout=30) as client:  # others are unaffected
            assert client.infer(OBS[0])["actions"].shape == (8, 28)


def test_a_frame_announcing_more_than_the_limit_is_refused_before_it_is_buffered(server):
    ws = _connect(server.port)
    ws.socket.sendall(_masked_frame_header(2 * 2**20))  # twice the limit announced, nothing sent
    with pytest.raises(ConnectionClosed) as info:
        ws.recv(timeout=30)
    assert info.value.rcvd is not None and info.value.rcvd.code == 1009


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0", "1e9"])
def test_deco_serve_refuses_message_limits_out_of_range(ckpt, capsys, value):
    assert main(["serve", str(ckpt), "--max-message-mb", value]) == 2
    err = capsys.readouterr().err
    assert "--max-message-mb must be in (0, 2048]" in err and "Traceback" not in err


def test_deco_serve_refuses_other_options_out_of_range(ckpt, capsys):
    assert main(["serve", str(ckpt), "--max-connections", "0"]) == 2
    assert "max_connections must be >= 1" in capsys.readouterr().err
    assert main(["serve", str(ckpt), "--idle-timeout", "inf"]) == 2
    assert "--idle-timeout" in capsys.readouterr().err


# ---- item 5: API key, Origin, paths --------------------------------------------------------------------
@pytest.fixture(scope="module")
def keyed(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    server = PolicyServer(policy, port=0, api_key="s3cret-key", allowed_origins=["http://localhost:3000"])
    with server.run_in_thread() as running:
        yield running


def test_openpi_client_with_the_api_key_is_served_unchanged(keyed, expected):
    client = WebsocketClientPolicy(host="127.0.0.1", port=keyed.port, api_key="s3cret-key")
    assert_same(client.infer(OBS[0])["actions"], expected[0])
    client._ws.close()
    with PolicyClient("127.0.0.1", keyed.port, api_key="s3cret-key") as ours:
        assert_same(ours.infer(OBS[0])["actions"], expected[0])


@pytest.mark.parametrize(
    "headers",
    [None, {"Authorization": "Api-Key wrong"}, {"Authorization": "Bearer s3cret-key"}, {"Authorization": ""}],
    ids=["none", "wrong-key", "other-scheme", "empty"],
)
def test_a_connection_without_the_right_key_is_refused(keyed, headers):
    with pytest.raises(InvalidStatus) as info:
        open_connection(f"ws://127.0.0.1:{keyed.port}", additional_headers=headers)
    assert info.value.response.status_code == 401


def test_openpi_client_without_the_key_is_refused(keyed):
    with pytest.raises(InvalidStatus):
        WebsocketClientPolicy(host="127.0.0.1", port=keyed.port)


def test_browser_origins_are_refused_unless_allowed(keyed, server):
    key = {"Authorization": "Api-Key s3cret-key"}
    for running, extra in ((keyed, key), (server, {})):
        with pytest.raises(InvalidStatus) as info:
            open_connection(
                f"ws://127.0.0.1:{running.port}",
                additional_headers={**extra, "Origin": "https://evil.example"},
            )
        assert info.value.response.status_code == 403
    ws = open_connection(
        f"ws://127.0.0.1:{keyed.port}", additional_headers={**key, "Origin": "http://localhost:3000"}
    )
    assert wire.unpackb(ws.recv(timeout=30))["action_dim"] == 28
    ws.close()
    with pytest.raises(InvalidStatus) as info:  # the default server allows no browser origin at all
        open_connection(
            f"ws://127.0.0.1:{server.port}", additional_headers={"Origin": "http://localhost:3000"}
        )
    assert info.value.response.status_code == 403


def test_only_the_documented_paths_are_served(server):
    for path in ("/ws", "/healthz/x", "/..", "/admin"):
        with pytest.raises(InvalidStatus) as info:
            open_connection(f"ws://127.0.0.1:{server.port}{path}")
        assert info.value.response.status_code == 404, path
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/healthz", timeout=10) as resp:
        assert resp.status == 200
    ws = open_connection(f"ws://127.0.0.1:{server.port}/?client=robot1")  # a query string is fine
    ws.close()


def test_health_needs_no_key_but_a_browser_origin_is_refused_there_too(keyed):
    with urllib.request.urlopen(f"http://127.0.0.1:{keyed.port}/healthz", timeout=10) as resp:
        assert resp.read() == b"OK\n"
    req = urllib.request.Request(
        f"http://127.0.0.1:{keyed.port}/healthz", headers={"Origin": "https://x.example"}
    )
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(req, timeout=10)
    assert info.value.code == 403
    info.value.close()


def test_deco_serve_takes_the_key_from_the_environment(monkeypatch):
    from deco.cli import build_parser

    monkeypatch.setenv("DECO_API_KEY", "from-env")
    args = build_parser().parse_args(["serve", "ckpt"])
    assert args.api_key == "from-env" and args.allow_origin == []


def test_raw_tcp_garbage_does_not_disturb_the_server(server, expected):
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
        sock.sendall(b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + b"\x00" * 200)  # a TLS hello
        with contextlib.suppress(OSError):
            sock.recv(1024)
    with PolicyClient("127.0.0.1", server.port, timeout=30) as client:
        assert_same(client.infer(OBS[0])["actions"], expected[0])
