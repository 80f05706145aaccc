"""The robot-facing policy server: openpi's websocket protocol in front of a deco PolicyRuntime.

On connect the server sends the policy's metadata; then each binary msgpack observation is answered
with {"actions": (T, A) float32, "server_timing": {...}} (see deco.serve.wire for the frames and the
control keys). Bad input of any kind is answered with a text error frame and the connection stays
usable (openpi's own server sends a traceback and closes the connection instead); a chunk with NaN or
inf is never sent (error frame NonFiniteAction). Every connection gets its own PolicyRuntime session
(queue, ensemble, seeded stream) over one shared network.

Nothing heavy runs on the event loop, so it keeps answering health checks, pings and other clients:
frames are decoded, checked and prepared (images fitted) on a small thread pool, and chunks are sampled
on the inference thread of deco.serve.batching, which puts requests that arrive together from several
clients through one forward.

Paths: `ws://HOST:PORT/` is the websocket (what openpi's client opens), `GET /healthz` answers "OK";
anything else is 404. Access: with an API key, a websocket handshake must carry the header
`Authorization: Api-Key <key>` (as openpi_client's WebsocketClientPolicy(api_key=...) sends it), else
401. A request with an `Origin` header (what a browser adds to a page's requests) is refused with 403
unless that origin is allowed, so a web page open on the robot's computer cannot query the policy.

Resources are bounded: a message over `max_message_bytes` closes that connection (code 1009) as soon as
its header says so; at most `max_connections` clients (503 beyond), each with at most two frames
buffered, so the server holds at most about max_connections x 2 x max_message_bytes of client data; a
connection that completes no message for `idle_timeout` seconds (a silent or stalled client) is closed.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import http
import logging
import math
import signal
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from deco.observation import ObservationError
from deco.runtime import NonFiniteActionError, PolicyRuntime, check_actions
from deco.serve import wire
from deco.serve.batching import Batcher

log = logging.getLogger("deco.serve")

DEFAULT_MAX_MESSAGE_BYTES = 32 * 2**20  # two 1080p frames plus taxels fit with room to spare
MAX_MESSAGE_BYTES = 2**31  # 2 GiB: above this a "limit" protects nothing
WS_PATH = "/"
HEALTH_PATH = "/healthz"
_FRAMES_BUFFERED = 2  # per connection: websockets stops reading the socket beyond this
_PREPARE_WORKERS = 4  # threads decoding and fitting images (PIL and numpy release the GIL)


class PolicyServer:
    """Serve one PolicyRuntime to any number of websocket clients (up to `max_connections`).

    `port=0` picks a free port; read it from `.port` once started. Binds to 127.0.0.1 unless told
    otherwise. `api_key` (None: no key) and `allowed_origins` (browser origins let in, e.g.
    "http://localhost:3000") guard access; see the module docstring.
    """

    def __init__(
        self,
        policy: PolicyRuntime,
        *,
        host: str = "127.0.0.1",
        port: int = 8000,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        max_connections: int = 16,
        idle_timeout: float | None = 600.0,
        api_key: str | None = None,
        allowed_origins: Sequence[str] = (),
        max_batch: int = 16,
        batch_wait_ms: float = 5.0,
    ) -> None:
        self.check_options(
            max_message_bytes=max_message_bytes,
            max_connections=max_connections,
            idle_timeout=idle_timeout,
            api_key=api_key,
            max_batch=max_batch,
            batch_wait_ms=batch_wait_ms,
        )
        self.policy = policy
        self.host = host
        self.requested_port = port
        self.max_message_bytes = max_message_bytes
        self.max_connections = max_connections
        self.idle_timeout = idle_timeout
        self.api_key = api_key
        self.allowed_origins = frozenset(o.rstrip("/") for o in allowed_origins)
        self.max_batch = max_batch
        self.batch_wait_ms = batch_wait_ms
        self.metadata = {**policy.metadata, "max_message_bytes": max_message_bytes, "max_batch": max_batch}
        self._metadata_frame = wire.packb(self.metadata)
        self._prepare: ThreadPoolExecutor | None = None
        self._batcher: Batcher | None = None
        self._server: Server | None = None
        self._connections = 0  # open websocket sessions (touched on the event loop only)
        self._in_progress = 0  # requests received and not yet answered

    @staticmethod
    def check_options(
        *,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        max_connections: int = 16,
        idle_timeout: float | None = 600.0,
        api_key: str | None = None,
        max_batch: int = 16,
        batch_wait_ms: float = 5.0,
        **_: Any,
    ) -> None:
        """ValueError naming the first option out of range (`deco serve` checks before loading)."""
        if isinstance(max_message_bytes, bool) or not isinstance(max_message_bytes, int):
            raise ValueError(f"max_message_bytes must be an int, got {type(max_message_bytes).__name__}")
        if not 1 <= max_message_bytes <= MAX_MESSAGE_BYTES:
            raise ValueError(
                f"max_message_bytes must be in [1, {MAX_MESSAGE_BYTES}], got {max_message_bytes}"
            )
        if max_connections < 1:
            raise ValueError(f"max_connections must be >= 1, got {max_connections}")
        if idle_timeout is not None and not (math.isfinite(idle_timeout) and idle_timeout > 0):
            raise ValueError(f"idle_timeout must be a positive number of seconds or None, got {idle_timeout}")
        if api_key is not None and (not api_key or api_key != api_key.strip() or not api_key.isprintable()):
            raise ValueError("api_key must be a non-empty printable string without surrounding spaces")
        if not 0 <= batch_wait_ms <= 1000:
            raise ValueError(f"batch_wait_ms must be in [0, 1000], got {batch_wait_ms}")
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch}")

    @property
    def port(self) -> int:
        if self._server is None:
            raise RuntimeError("the server is not started")
        return self._server.sockets[0].getsockname()[1]

    # ---- lifecycle ----------------------------------------------------------------------------------
    async def start(self) -> None:
        """Bind and start accepting connections (returns once listening)."""
        self._prepare = ThreadPoolExecutor(_PREPARE_WORKERS, thread_name_prefix="deco-prepare")
        self._batcher = Batcher(
            self.policy,
            max_batch=self.max_batch,
            max_wait_s=self.batch_wait_ms / 1e3,
            in_progress=lambda: self._in_progress,
        )
        self._server = await serve(
            self._handle,
            self.host,
            self.requested_port,
            compression=None,  # camera frames do not deflate well, and inflating costs the loop
            max_size=self.max_message_bytes,
            max_queue=_FRAMES_BUFFERED,
            process_request=self._process_request,
        )
        if self.host not in ("127.0.0.1", "localhost", "::1"):
            log.warning(
                "listening on %s: anyone who can reach this address can query the policy%s",
                self.host,
                "" if self.api_key else " (no API key set)",
            )
        adapter = self.metadata.get("adapter_sha256")
        what = (self.metadata.get("preset") or "policy") + (f" + adapter {adapter[:12]}" if adapter else "")
        log.info("serving %s on ws://%s:%d", what, self.host, self.port)

    async def serve_forever(self) -> None:
        assert self._server is not None, "call start() first"
        await self._server.serve_forever()

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
        if self._batcher is not None:
            self._batcher.close()
        if self._prepare is not None:
            self._prepare.shutdown(wait=True)

    def run(self) -> None:
        """Serve until interrupted (Ctrl-C) or terminated (SIGTERM: `kill`, systemd, `docker stop`), then
        close the connections and the inference thread: the blocking entry point of `deco serve`."""

        async def main() -> None:
            await self.start()
            task = asyncio.current_task()
            # SIGTERM stops the server as Ctrl-C does (not on Windows, whose loops have no signal handlers)
            with contextlib.suppress(NotImplementedError, RuntimeError):
                asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, task.cancel)  # type: ignore[union-attr]
            try:
                await self.serve_forever()
            finally:
                await self.close()

        try:
            asyncio.run(main())
        except (KeyboardInterrupt, asyncio.CancelledError):
            log.info("stopped")

    def run_in_thread(self) -> ServerThread:
        """Start serving on a background thread (tests, notebooks, benchmarks); returns once listening."""
        return ServerThread(self)

    # ---- HTTP ---------------------------------------------------------------------------------------
    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        origins = request.headers.get_all("Origin")
        refused = [o for o in origins if o.rstrip("/") not in self.allowed_origins]
        if refused:
            log.info("refused a request from origin %r", refused[0])
            return connection.respond(
                http.HTTPStatus.FORBIDDEN,
                f"origin {refused[0]!r} is not allowed (browsers may not reach the policy; "
                "deco serve --allow-origin ORIGIN lets one in)\n",
            )
        if path == HEALTH_PATH:
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        if path != WS_PATH:
            return connection.respond(
                http.HTTPStatus.NOT_FOUND, f"not found: this server serves {WS_PATH} and {HEALTH_PATH}\n"
            )
        if self.api_key is not None and not _key_matches(
            request.headers.get_all("Authorization"), self.api_key
        ):
            log.info("refused a connection without the API key from %s", connection.remote_address)
            return connection.respond(
                http.HTTPStatus.UNAUTHORIZED, "this server needs the header 'Authorization: Api-Key <key>'\n"
            )
        if self._connections >= self.max_connections:
            return connection.respond(
                http.HTTPStatus.SERVICE_UNAVAILABLE,
                f"this server already has {self.max_connections} clients (deco serve --max-connections)\n",
            )
        return None  # go on with the websocket handshake

    # ---- websocket ----------------------------------------------------------------------------------
    async def _handle(self, ws: ServerConnection) -> None:
        if self._connections >= self.max_connections:  # handshakes that raced past _process_request
            await ws.close(1013, "too many clients; try again later")
            return
        self._connections += 1
        session = self.policy.session()
        peer = ws.remote_address
        log.info("client %s connected", peer)
        try:
            await ws.send(self._metadata_frame)
            prev_total_ms: float | None = None
            while True:
                try:
                    async with asyncio.timeout(self.idle_timeout):
                        message = await ws.recv()
                except TimeoutError:
                    log.info("closing client %s: no complete message in %g s", peer, self.idle_timeout)
                    await ws.close(1001, f"idle for {self.idle_timeout:g} s")
                    return
                start = time.perf_counter()
                self._in_progress += 1
                try:
                    reply = await self._reply(session, message, prev_total_ms)
                except Exception as err:  # a bug here must cost one error frame, not the connection
                    log.exception("request failed")
                    reply = _error("InternalError", f"{type(err).__name__}: {err}")
                finally:
                    self._in_progress -= 1
                await ws.send(reply)
                prev_total_ms = (time.perf_counter() - start) * 1e3
        except ConnectionClosed:
            pass
        finally:
            self._connections -= 1
            log.info("client %s disconnected", peer)

    async def _reply(
        self, session: PolicyRuntime, message: str | bytes, prev_total_ms: float | None
    ) -> str | bytes:
        """The frame that answers one message on one connection (never raises for bad input)."""
        assert self._prepare is not None and self._batcher is not None, "call start() first"
        if isinstance(message, str):
            return _error("BadMessage", "expected a binary msgpack frame, got a text frame")
        loop = asyncio.get_running_loop()
        try:
            request = await loop.run_in_executor(self._prepare, wire.unpackb, message)
        except wire.WireError as err:
            return _error("BadMessage", str(err))
        if not isinstance(request, dict):
            return _error("BadMessage", f"expected a msgpack map of features, got {type(request).__name__}")

        reset, mode = request.pop(wire.RESET_KEY, False), request.pop(wire.MODE_KEY, "chunk")
        if not isinstance(reset, bool):
            return _error("BadMessage", f"'reset' must be true or false, got {_show(reset)}")
        if not isinstance(mode, str) or mode not in wire.MODES:
            return _error("BadMessage", f"'mode' must be one of {list(wire.MODES)}, got {_show(mode)}")
        if not request:
            if reset:
                session.reset()
                return wire.packb({"reset": True})
            return _error("BadMessage", "empty request: send an observation, or {'reset': true}")
        sample = mode == "chunk" or reset or session.needs_chunk()
        if reset:
            session.reset()  # first: a new episode's observation history starts with this frame
        try:  # checked (and prepared when a chunk is sampled) off the loop; a bad request never queues
            batch = await loop.run_in_executor(self._prepare, session.observe, request, sample)
        except ObservationError as err:
            return _error("ObservationError", str(err))

        reply: dict[str, Any] = {}
        chunk = None
        if sample:
            queued = time.perf_counter()
            try:
                done = await asyncio.wrap_future(self._batcher.submit(batch, session.draw_noise()))
                chunk = check_actions(done.chunk)
            except NonFiniteActionError as err:
                return _error("NonFiniteAction", str(err))
            except Exception as err:
                # the policy failed on input that passed the checks: report, keep serving
                return _error("InferenceError", f"{type(err).__name__}: {err}")
            timing: dict[str, float] = {
                "infer_ms": (done.end - done.begin) * 1e3,
                "queue_ms": (done.begin - queued) * 1e3,
                "batch_size": done.batch_size,
            }
        else:
            timing = {"infer_ms": 0.0, "queue_ms": 0.0, "batch_size": 0}
        if prev_total_ms is not None:
            timing["prev_total_ms"] = prev_total_ms
        actions = chunk if mode == "chunk" else session.take_action(chunk)[None]
        reply["actions"] = np.ascontiguousarray(actions, dtype=np.float32)
        reply["server_timing"] = timing
        if reset:
            reply["reset"] = True
        return wire.packb(reply)


def _key_matches(headers: list[str], key: str) -> bool:
    want = f"Api-Key {key}".encode()
    return len(headers) == 1 and hmac.compare_digest(headers[0].strip().encode(), want)


def _show(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of {value.dtype}, shape {list(value.shape)}"
    return f"{value!r:.80}"


def _error(kind: str, message: str) -> str:
    log.info("rejected request: %s: %s", kind, message.splitlines()[0] if message else "")
    return wire.error_frame(kind, message)


class ServerThread:
    """A PolicyServer running its own event loop on a daemon thread. Use as a context manager."""

    def __init__(self, server: PolicyServer, timeout: float = 30.0) -> None:
        self.server = server
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._stopped: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="deco-serve", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise TimeoutError(f"the policy server did not start within {timeout} s")
        if self._error is not None:
            raise self._error

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.server.host}:{self.port}"

    def _main(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._serve())
        self._loop.close()

    async def _serve(self) -> None:
        self._stopped = asyncio.Event()
        try:
            await self.server.start()
        except BaseException as err:  # e.g. the port is taken: hand it to the starting thread
            self._error = err
            self._ready.set()
            return
        self._ready.set()
        try:
            await self._stopped.wait()
        finally:
            await self.server.close()

    def stop(self) -> None:
        if self._thread.is_alive() and self._stopped is not None:
            self._loop.call_soon_threadsafe(self._stopped.set)
        self._thread.join()

    def __enter__(self) -> ServerThread:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
