import os
import queue
import signal
import subprocess
import sys
import threading
import urllib.request

import msgpack
import numpy as np
import pytest
from openpi_client.websocket_client_policy import WebsocketClientPolicy
from websockets.exceptions import ConnectionClosedError

from deco.checkpoint import read_checkpoint_config
from deco.cli import main
from deco.constants import OBS_STATE, TASK_INDEX, image_key
from deco.runtime import PolicyRuntime
from deco.serve import wire
from deco.serve.client import PolicyClient, ServerError, open_connection
from deco.serve.server import PolicyServer
from test_runtime import make_checkpoint, make_obs

# openpi's client connects outside a `with`, which recent websockets warn about
pytestmark = pytest.mark.filterwarnings(
    "ignore:connect\\(\\) must be used as a context manager:DeprecationWarning"
)

LIMIT = 256 * 1024  # small, so that the over-size cases stay cheap
SEED = 0


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("serve") / "ckpt")


@pytest.fixture(scope="module")
def server(ckpt):
    policy = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    with PolicyServer(policy, port=0, max_message_bytes=LIMIT).run_in_thread() as running:
        yield running


@pytest.fixture(scope="module")
def expected(ckpt):
    """What a fresh seeded connection must answer to OBS[0], OBS[1], ...: a local PolicyRuntime's chunks."""
    local = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
    return [local.predict_action_chunk(o) for o in OBS]


OBS = [make_obs(i) for i in range(6)]


def assert_same(got, want, **kw):
    # Same seed, same weights, same preprocessing: equal up to float rounding (thread counts may differ
    # between the server's inference thread and this one on other machines).
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5, **kw)


def _raw(port):
    ws = open_connection(f"ws://127.0.0.1:{port}", max_size=None)
    meta = msgpack.unpackb(ws.recv())
    assert meta["chunk_size"] == 8
    return ws


def _assert_valid_reply(ws, obs, want=None):
    ws.send(wire.packb(obs))
    reply = ws.recv()
    assert isinstance(reply, bytes), reply
    actions = wire.unpackb(reply)["actions"]
    assert actions.shape == (8, 28) and actions.dtype == np.float32
    if want is not None:
        assert_same(actions, want)


def test_openpi_client_gets_metadata_and_the_local_policys_actions(server, ckpt, expected):
    client = WebsocketClientPolicy(host="127.0.0.1", port=server.port)
    meta = client.get_server_metadata()
    assert meta["checkpoint_sha256"] == read_checkpoint_config(ckpt)["weights_sha256"]
    assert meta["action_shape"] == [8, 28] and meta["fps"] == 30 and meta["max_message_bytes"] == LIMIT
    for obs, want in zip(OBS[:2], expected[:2]):
        reply = client.infer(obs)
        assert reply["actions"].shape == (8, 28) and reply["actions"].dtype == np.float32
        assert_same(reply["actions"], want)
        assert reply["server_timing"]["infer_ms"] > 0
    # openpi clients reset from inside an observation (their reset() sends nothing)
    assert_same(client.infer({**OBS[0], "reset": True})["actions"], expected[0])
    client._ws.close()


def test_our_client_infers_resets_and_steps_its_own_queue(server, ckpt, expected):
    with PolicyClient("127.0.0.1", server.port) as client:
        assert client.metadata["preset"] == "debug"
        assert_same(client.infer(OBS[0])["actions"], expected[0])
        assert_same(client.infer(OBS[1])["actions"], expected[1])
        client.reset()
        assert_same(client.infer(OBS[0])["actions"], expected[0])
        client.reset()
        local = PolicyRuntime.from_checkpoint(ckpt, seed=SEED)
        for obs in OBS:  # n_action_steps = 4: replans at OBS[0] and OBS[4]
            assert_same(client.select_action(obs), local.select_action(obs))


BAD_FRAMES = [
    (
        "missing key",
        wire.packb({k: v for k, v in OBS[0].items() if k != OBS_STATE}),
        "ObservationError",
        "missing key 'observation.state'",
    ),
    (
        "wrong shape",
        wire.packb({**OBS[0], OBS_STATE: np.zeros(27, np.float32)}),
        "ObservationError",
        r"expected shape [28], got [27]",
    ),
    (
        "wrong dtype",
        wire.packb({**OBS[0], image_key("left"): OBS[0][image_key("left")].astype(np.float32)}),
        "ObservationError",
        "expected dtype uint8",
    ),
    ("nan", wire.packb({**OBS[0], OBS_STATE: np.full(28, np.nan, np.float32)}), "ObservationError", "NaN"),
    ("task out of range", wire.packb({**OBS[0], TASK_INDEX: 7}), "ObservationError", "task_index"),
    ("not msgpack", b"\xc1 this is not msgpack", "BadMessage", "not valid msgpack"),
    ("text frame", '{"observation.state": [0]}', "BadMessage", "got a text frame"),
    ("ext type", msgpack.packb({"x": msgpack.ExtType(1, b"\x80\x04")}), "BadMessage", "extension type 1"),
    (
        "object array",
        msgpack.packb({"x": {b"__ndarray__": True, b"data": b"", b"dtype": "|O", b"shape": [0]}}),
        "BadMessage",
        "not accepted",
    ),
    ("not a map", wire.packb([1, 2, 3]), "BadMessage", "expected a msgpack map"),
    ("bad mode", wire.packb({**OBS[0], "mode": "turbo"}), "BadMessage", "'mode' must be one of"),
    ("bad reset", wire.packb({"reset": "yes"}), "BadMessage", "'reset' must be true or false"),
    ("empty", wire.packb({}), "BadMessage", "empty request"),
]


@pytest.mark.parametrize("name,frame,kind,message", BAD_FRAMES, ids=[b[0] for b in BAD_FRAMES])
def test_bad_input_gets_an_error_frame_and_the_connection_stays_usable(
    server, expected, name, frame, kind, message
):
    ws = _raw(server.port)
    ws.send(frame)
    reply = ws.recv()
    assert isinstance(reply, str), "errors are text frames"
    got_kind, got_message = wire.parse_error_frame(reply)
    assert got_kind == kind and message in got_message, got_message
    _assert_valid_reply(ws, OBS[0], expected[0])  # nothing was sampled for the bad request
    ws.close()


def test_openpi_client_sees_errors_as_runtime_errors_and_keeps_working(server, expected):
    client = WebsocketClientPolicy(host="127.0.0.1", port=server.port)
    with pytest.raises(RuntimeError, match=r"expected shape \[28\], got \[3\]"):
        client.infer({**OBS[0], OBS_STATE: np.zeros(3, np.float32)})
    assert_same(client.infer(OBS[0])["actions"], expected[0])
    client._ws.close()


def test_our_client_raises_server_error_with_the_type(server):
    with PolicyClient("127.0.0.1", server.port) as client:
        with pytest.raises(ServerError, match="missing key 'task_index'") as info:
            client.infer({k: v for k, v in OBS[0].items() if k != TASK_INDEX})
        assert info.value.kind == "ObservationError"
        assert client.infer(OBS[0])["actions"].shape == (8, 28)


def test_a_message_over_the_limit_closes_only_that_connection(server, expected):
    ws = _raw(server.port)
    ws.send(wire.packb({**OBS[0], image_key("left"): np.zeros((300, 300, 3), np.uint8)}))  # > LIMIT
    with pytest.raises(ConnectionClosedError) as info:
        ws.recv()
    assert info.value.rcvd is not None and info.value.rcvd.code == 1009  # message too big
    with PolicyClient("127.0.0.1", server.port) as client:
        assert_same(client.infer(OBS[0])["actions"], expected[0])


def test_many_clients_at_once_each_with_its_own_stream(server, expected):
    results: dict[int, list] = {}
    errors: list[BaseException] = []

    def run(i):
        try:
            if i % 2:
                client = WebsocketClientPolicy(host="127.0.0.1", port=server.port)
                results[i] = [client.infer(o)["actions"] for o in OBS]
                client._ws.close()
            else:
                with PolicyClient("127.0.0.1", server.port) as client:
                    results[i] = [client.infer(o)["actions"] for o in OBS]
        except BaseException as err:
            errors.append(err)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors
    assert sorted(results) == [0, 1, 2, 3]
    for i, chunks in results.items():  # every request answered, in order, from this connection's stream
        assert len(chunks) == len(OBS)
        for got, want in zip(chunks, expected):
            assert_same(got, want, err_msg=f"client {i}")


class GatedPolicy(PolicyRuntime):
    """The real policy, held inside inference until the test lets it go."""

    entered = threading.Event()
    release = threading.Event()

    def predict_batch(self, batches, noise):
        self.entered.set()
        assert self.release.wait(30)
        return super().predict_batch(batches, noise)


def test_inference_runs_off_the_event_loop(ckpt):
    policy = GatedPolicy(PolicyRuntime.from_checkpoint(ckpt).net)
    with PolicyServer(policy, port=0).run_in_thread() as running:
        replies = []
        busy = PolicyClient("127.0.0.1", running.port)
        worker = threading.Thread(target=lambda: replies.append(busy.infer(OBS[0])))
        worker.start()
        try:
            assert GatedPolicy.entered.wait(30)
            # while a chunk is being sampled the loop still answers health checks and new clients
            with urllib.request.urlopen(f"http://127.0.0.1:{running.port}/healthz", timeout=10) as resp:
                assert resp.status == 200 and resp.read() == b"OK\n"
            with PolicyClient("127.0.0.1", running.port, timeout=10) as other:
                assert other.metadata["action_shape"] == [8, 28]
            assert not replies
        finally:
            GatedPolicy.release.set()
            worker.join(30)
        assert replies[0]["actions"].shape == (8, 28)
        busy.close()


def test_a_client_vanishing_mid_request_does_not_stop_the_server(server, expected):
    ws = _raw(server.port)
    ws.send(wire.packb(OBS[0]))
    ws.close()
    with PolicyClient("127.0.0.1", server.port) as client:
        assert_same(client.infer(OBS[0])["actions"], expected[0])


def test_binds_to_loopback_by_default(server):
    assert PolicyServer.__init__.__kwdefaults__["host"] == "127.0.0.1"
    assert server.server._server.sockets[0].getsockname()[0] == "127.0.0.1"
    with pytest.raises(urllib.error.HTTPError) as info:  # plain HTTP elsewhere is not served
        urllib.request.urlopen(f"http://127.0.0.1:{server.port}/other", timeout=10)
    assert info.value.code == 404  # only / (the websocket) and /healthz are served
    info.value.close()  # an open HTTP response would hold the server's shutdown for close_timeout


def _drain(lines: queue.Queue) -> list[str]:
    out = []
    while True:
        try:
            out.append(lines.get(timeout=5))
        except queue.Empty:
            return out


def _default_sigint() -> None:
    # A shell without job control starts background commands with SIGINT ignored, and a Python started so
    # keeps ignoring it: give the server the Ctrl-C of an interactive terminal whatever ran this test.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_deco_serve_command(stop, ckpt, expected, tmp_path, capsys):
    assert main(["serve", str(tmp_path / "missing")]) == 2
    assert "cannot load" in capsys.readouterr().err
    # --clamp-state needs the state's min and max, which this checkpoint's statistics lack
    assert main(["serve", str(ckpt), "--clamp-state"]) == 2
    assert "min and max" in capsys.readouterr().err
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "deco", "serve", str(ckpt), "--port", "0", "--seed", str(SEED)],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=_default_sigint,
    )
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True).start()
    try:
        port, log = None, []
        while port is None:
            line = lines.get(timeout=60)
            log.append(line)
            if "serving" in line:
                port = int(line.rsplit(":", 1)[1])
        assert port is not None, "".join(log)
        with PolicyClient("127.0.0.1", port) as client:
            assert_same(client.infer(OBS[0])["actions"], expected[0])
        proc.send_signal(stop)
        assert proc.wait(90) == 0  # a loaded CI machine can take a while to shut the process down
        assert any("stopped" in line for line in _drain(lines))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
