"""A small synchronous client for `deco serve`: numpy, websockets and msgpack only (no torch).

    with PolicyClient("127.0.0.1", 8000, api_key=None) as client:
        print(client.metadata["action_shape"])
        chunk = client.infer(obs)["actions"]  # (T, A) float32
        client.reset()                        # at the start of an episode

openpi's `WebsocketClientPolicy` works against the same server unchanged; send `"reset": True` inside
an observation to reset from it (its own `reset()` does nothing).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import numpy as np
from websockets.sync.client import ClientConnection, connect

from deco.serve import wire


def open_connection(uri: str, **kwargs: Any) -> ClientConnection:
    """A plain synchronous websocket connection, uncompressed (frames are mostly image bytes)."""
    # Recent websockets warn on a connect() outside a `with` unless legacy=True, a flag older ones lack.
    if "legacy" in inspect.signature(connect).parameters:
        kwargs.setdefault("legacy", True)
    return connect(uri, compression=None, **kwargs)


class ServerError(RuntimeError):
    """The server answered a request with an error frame; the connection is still usable."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        self.message = message
        super().__init__(f"{kind}: {message}")


class PolicyClient:
    """One connection to a policy server, with its own action state there."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8000,
        *,
        open_timeout: float = 10.0,
        timeout: float | None = None,
        max_reply_bytes: int = 64 * 2**20,
        api_key: str | None = None,
    ) -> None:
        self.uri = host if host.startswith(("ws://", "wss://")) else f"ws://{host}:{port}"
        self.timeout = timeout
        headers = {"Authorization": f"Api-Key {api_key}"} if api_key else None  # as openpi_client sends it
        self._ws = open_connection(
            self.uri, max_size=max_reply_bytes, open_timeout=open_timeout, additional_headers=headers
        )
        self.metadata: dict[str, Any] = self._receive()

    def _receive(self) -> Any:
        frame = self._ws.recv(timeout=self.timeout)
        if isinstance(frame, str):
            raise ServerError(*wire.parse_error_frame(frame))
        return wire.unpackb(frame)

    def _request(self, message: Mapping[str, Any]) -> dict[str, Any]:
        self._ws.send(wire.packb(dict(message)))
        return self._receive()

    def infer(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """{"actions": (T, A) float32, "server_timing": {...}} for one observation. Raises ServerError
        when the server rejects it (the message says what was wrong)."""
        return self._request(obs)

    def select_action(self, obs: Mapping[str, Any]) -> np.ndarray:
        """One step of this connection's server-side action queue: the action (A,) to execute now."""
        return self._request({**obs, wire.MODE_KEY: "action"})["actions"][0]

    def reset(self) -> None:
        """Start a new episode: clears this connection's queue and rewinds a seeded server's stream."""
        self._request({wire.RESET_KEY: True})

    def close(self) -> None:
        self._ws.close()

    def __enter__(self) -> PolicyClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
