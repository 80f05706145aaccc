"""The robot-facing policy server: openpi's websocket protocol in front of a deco Policy.

On connect the server sends the policy's metadata; then each binary msgpack observation is answered
with {"actions": (T, A) float32, "server_timing": {...}} (see deco.serve.wire for the frames and the
control keys). Bad input of any kind is answered with a text error frame and the connection stays
usable (openpi's own server sends a traceback and closes the connection instead). Every connection
gets its own Policy session (queue, ensemble, seeded stream) over one shared network; inference runs
in a thread pool so that the event loop keeps answering health checks (`GET /healthz`), pings and
other clients while a chunk is sampled.

Message sizes: a message over `max_message_bytes` is answered with an error frame; one over
`_HARD_LIMIT_FACTOR` times that is refused by the websocket layer (close code 1009), since nothing can be
answered without first buffering it.
"""

from __future__ import annotations

import asyncio
import http
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from deco.runtime import ObservationError, Policy
from deco.serve import wire

log = logging.getLogger("deco.serve")

DEFAULT_MAX_MESSAGE_BYTES = 32 * 2**20  # two 1080p frames plus taxels fit with room to spare
_HARD_LIMIT_FACTOR = 4
HEALTH_PATH = "/healthz"


class PolicyServer:
    """Serve one Policy to any number of websocket clients.

    `port=0` picks a free port; read it from `.port` once started. Binds to 127.0.0.1 unless told
    otherwise: the protocol has no authentication.
    """

    def __init__(
        self,
        policy: Policy,
        *,
        host: str = "127.0.0.1",
        port: int = 8000,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        inference_workers: int = 1,
    ) -> None:
        if max_message_bytes < 1:
            raise ValueError(f"max_message_bytes must be >= 1, got {max_message_bytes}")
        if inference_workers < 1:
            raise ValueError(f"inference_workers must be >= 1, got {inference_workers}")
        self.policy = policy
        self.host = host
        self.requested_port = port
        self.max_message_bytes = max_message_bytes
        self.inference_workers = inference_workers
        self.metadata = {**policy.metadata, "max_message_bytes": max_message_bytes}
        self._metadata_frame = wire.packb(self.metadata)
        self._executor: ThreadPoolExecutor | None = None
        self._server: Server | None = None

    @property
    def port(self) -> int:
        if self._server is None:
            raise RuntimeError("the server is not started")
        return self._server.sockets[0].getsockname()[1]

    # ---- lifecycle ----------------------------------------------------------------------------------
    async def start(self) -> None:
        """Bind and start accepting connections (returns once listening)."""
        # One worker by default: on a CPU, chunks computed side by side only share the same cores.
        self._executor = ThreadPoolExecutor(self.inference_workers, thread_name_prefix="deco-infer")
        self._server = await serve(
            self._handle,
            self.host,
            self.requested_port,
            compression=None,  # camera frames do not deflate well, and inflating costs the loop
            max_size=self.max_message_bytes * _HARD_LIMIT_FACTOR,
            process_request=self._process_request,
        )
        if self.host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("listening on %s: anyone who can reach this address can query the policy", self.host)
        log.info("serving %s on ws://%s:%d", self.metadata.get("preset") or "policy", self.host, self.port)

    async def serve_forever(self) -> None:
        assert self._server is not None, "call start() first"
        await self._server.serve_forever()

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
        if self._executor is not None:
            self._executor.shutdown(wait=True)

    def run(self) -> None:
        """Serve until interrupted (Ctrl-C): the blocking entry point of `deco serve`."""

        async def main() -> None:
            await self.start()
            try:
                await self.serve_forever()
            finally:
                await self.close()

        try:
            asyncio.run(main())
        except KeyboardInterrupt:
            log.info("stopped")

    def run_in_thread(self) -> ServerThread:
        """Start serving on a background thread (tests, notebooks, benchmarks); returns once listening."""
        return ServerThread(self)

    # ---- HTTP ---------------------------------------------------------------------------------------
    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        if request.path.split("?", 1)[0] == HEALTH_PATH:
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        return None  # go on with the websocket handshake

    # ---- websocket ----------------------------------------------------------------------------------
    async def _handle(self, ws: ServerConnection) -> None:
        session = self.policy.session()
        peer = ws.remote_address
        log.info("client %s connected", peer)
        try:
            await ws.send(self._metadata_frame)
            prev_total_ms: float | None = None
            async for message in ws:
                start = time.perf_counter()
                await ws.send(await self._reply(session, message, prev_total_ms))
                prev_total_ms = (time.perf_counter() - start) * 1e3
        except ConnectionClosed:
            pass
        finally:
            log.info("client %s disconnected", peer)

    async def _reply(self, session: Policy, message: str | bytes, prev_total_ms: float | None) -> str | bytes:
        if isinstance(message, str):
            return _error("BadMessage", "expected a binary msgpack frame, got a text frame")
        if len(message) > self.max_message_bytes:
            return _error(
                "MessageTooLarge",
                f"message of {len(message)} bytes is over this server's limit of {self.max_message_bytes} "
                "bytes (deco serve --max-message-mb)",
            )
        try:
            request = wire.unpackb(message)
        except wire.WireError as err:
            return _error("BadMessage", str(err))
        if not isinstance(request, dict):
            return _error("BadMessage", f"expected a msgpack map of features, got {type(request).__name__}")

        reset, mode = request.pop(wire.RESET_KEY, False), request.pop(wire.MODE_KEY, "chunk")
        if not isinstance(reset, bool):
            return _error("BadMessage", f"'reset' must be true or false, got {reset!r}")
        if mode not in wire.MODES:
            return _error("BadMessage", f"'mode' must be one of {list(wire.MODES)}, got {mode!r}")
        if not request:
            if reset:
                session.reset()
                return wire.packb({"reset": True})
            return _error("BadMessage", "empty request: send an observation, or {'reset': true}")
        try:
            session.check_observation(request)  # cheap; a bad request does not wait for the pool
        except ObservationError as err:
            return _error("ObservationError", str(err))
        if reset:
            session.reset()

        queued = time.perf_counter()

        def infer() -> tuple[np.ndarray, float, float]:
            begin = time.perf_counter()
            out = (
                session.predict_action_chunk(request)
                if mode == "chunk"
                else session.select_action(request)[None]
            )
            return out, begin, time.perf_counter()

        try:
            actions, begin, end = await asyncio.get_running_loop().run_in_executor(self._executor, infer)
        except ObservationError as err:
            return _error("ObservationError", str(err))
        except Exception as err:  # the policy failed on input that passed the checks: report, keep serving
            log.exception("inference failed")
            return _error("InferenceError", f"{type(err).__name__}: {err}")
        timing = {"infer_ms": (end - begin) * 1e3, "queue_ms": (begin - queued) * 1e3}
        if prev_total_ms is not None:
            timing["prev_total_ms"] = prev_total_ms
        reply: dict[str, Any] = {
            "actions": np.ascontiguousarray(actions, dtype=np.float32),
            "server_timing": timing,
        }
        if reset:
            reply["reset"] = True
        return wire.packb(reply)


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
