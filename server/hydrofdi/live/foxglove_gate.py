"""The public Foxglove port: an Origin check and both subprotocols in front of the SDK's server.

Foxglove's SDK server speaks only the subprotocol ``foxglove.sdk.v1``; Foxglove's
client library ``@foxglove/ws-protocol``, older Foxglove apps and Lichtblick
offer the classic ``foxglove.websocket.v1``, which names the same protocol
(same messages, same binary frames). :class:`FoxgloveGate` listens on the
public address, reads a client's WebSocket handshake, and

- refuses a page from a foreign origin (403 with a ``{"detail"}`` body): the
  request's ``Origin`` must pass the main server's rule (its own origin or
  ``HYDROFDI_ALLOWED_ORIGINS``) or be Foxglove's web app
  (:data:`FOXGLOVE_APP_ORIGINS`); a client without ``Origin`` (a desktop app, a
  script) is let through, as on the main server;
- asks the SDK's server (listening on the loopback, on a port of its own) for
  ``foxglove.sdk.v1`` and answers the client with the subprotocol it offered;
- then copies bytes both ways unchanged, so the SDK's own protocol code (and its
  handling of slow clients: TCP back-pressure reaches it) serves every client.

Example (what :class:`~hydrofdi.live.foxglove.FoxgloveLive` does)::

    gate = FoxgloveGate("0.0.0.0", 8765, sdk_port, lambda headers: None)
    gate.start()   # raises OSError when the port is taken
    ...
    gate.stop()
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import threading
from collections.abc import Callable

import orjson

log = logging.getLogger("hydrofdi.foxglove")

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
CLASSIC_SUBPROTOCOL = "foxglove.websocket.v1"
SUBPROTOCOLS = (SDK_SUBPROTOCOL, CLASSIC_SUBPROTOCOL)  # preferred first
FOXGLOVE_APP_ORIGINS = frozenset({"https://app.foxglove.dev"})
MAX_HANDSHAKE_BYTES = 16 * 1024
HANDSHAKE_TIMEOUT_S = 10.0
COPY_BYTES = 256 * 1024

# Why a handshake's page may not connect (None when it may), from its headers: a list of
# (lower-case name, value) pairs, repeated names kept.
OriginCheck = Callable[[list[tuple[str, str]]], "str | None"]


class Handshake:
    """An HTTP request or response head: its first line and its header lines."""

    def __init__(self, head: bytes) -> None:
        lines = head.decode("latin-1").split("\r\n")
        self.first = lines[0]
        self.headers = [tuple(part.strip() for part in line.split(":", 1)) for line in lines[1:] if ":" in line]

    def values(self, name: str) -> list[str]:
        return [value for key, value in self.headers if key.lower() == name]

    def offered(self) -> list[str]:
        """The subprotocols the client offers, in its order."""
        return [p.strip() for value in self.values("sec-websocket-protocol") for p in value.split(",") if p.strip()]

    def with_subprotocol(self, subprotocol: str) -> bytes:
        """The head again, its ``Sec-WebSocket-Protocol`` lines replaced by one naming ``subprotocol``."""
        kept = [f"{k}: {v}" for k, v in self.headers if k.lower() != "sec-websocket-protocol"]
        return "\r\n".join([self.first, *kept, f"Sec-WebSocket-Protocol: {subprotocol}", "", ""]).encode("latin-1")


class FoxgloveGate:
    """Serves ``host:port`` in a thread of its own, forwarding to the SDK's server on
    ``127.0.0.1:sdk_port``; ``origin_problem`` is the main server's Origin rule."""

    def __init__(self, host: str, port: int, sdk_port: int, origin_problem: OriginCheck) -> None:
        self.host = host
        self.port = port
        self.sdk_port = sdk_port
        self.origin_problem = origin_problem
        self._loop = asyncio.new_event_loop()
        self._server: asyncio.Server | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Listen (``OSError`` when the address cannot be had) and serve until :meth:`stop`."""
        listening = socket.create_server((self.host, self.port))
        self.port = listening.getsockname()[1]
        started = threading.Event()

        def serve() -> None:
            asyncio.set_event_loop(self._loop)
            self._server = self._loop.run_until_complete(
                asyncio.start_server(self._serve, sock=listening, limit=MAX_HANDSHAKE_BYTES))
            started.set()
            self._loop.run_forever()

        self._thread = threading.Thread(target=serve, name="foxglove-gate", daemon=True)
        self._thread.start()
        started.wait(timeout=10)

    def stop(self) -> None:
        if self._thread is None:
            self._loop.close()
            return
        asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(timeout=10)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)
        self._thread = None
        self._loop.close()

    async def _shutdown(self) -> None:
        assert self._server is not None
        self._server.close()
        for task in [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]:
            task.cancel()
        await asyncio.sleep(0)

    # ---------------------------------------------------------------- one client
    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            async with asyncio.timeout(HANDSHAKE_TIMEOUT_S):
                request = Handshake(await reader.readuntil(b"\r\n\r\n"))
            problem = self.refusal(request)
            if problem is not None:
                await _answer(writer, 403, problem)
                return
            await self._forward(request, reader, writer)
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, TimeoutError, ConnectionError):
            pass  # a client that went away or sent no handshake: nothing to answer
        finally:
            writer.close()
            with contextlib.suppress(ConnectionError):
                await writer.wait_closed()

    def refusal(self, request: Handshake) -> str | None:
        """Why this handshake's page may not connect (None when it may)."""
        origins = request.values("origin")
        if len(origins) == 1 and origins[0].strip().rstrip("/").lower() in FOXGLOVE_APP_ORIGINS:
            return None
        problem = self.origin_problem([(k.lower(), v) for k, v in request.headers])
        if problem is not None:
            log.warning("Foxglove live refused a connection: %s", problem)
            return f"Foxglove live refused: {problem}"
        return None

    async def _forward(self, request: Handshake, reader: asyncio.StreamReader,
                       writer: asyncio.StreamWriter) -> None:
        offered = request.offered()
        chosen = next((p for p in SUBPROTOCOLS if p in offered), None)
        # Without a subprotocol it knows, the SDK's server answers the handshake itself (400).
        head = request.with_subprotocol(SDK_SUBPROTOCOL) if chosen else _raw(request)
        try:
            sdk_reader, sdk_writer = await asyncio.open_connection("127.0.0.1", self.sdk_port,
                                                                   limit=MAX_HANDSHAKE_BYTES)
        except OSError as error:
            await _answer(writer, 503, f"Foxglove live is not serving ({error})")
            return
        try:
            sdk_writer.write(head)
            response = Handshake(await sdk_reader.readuntil(b"\r\n\r\n"))
            answered = response.values("sec-websocket-protocol")
            writer.write(response.with_subprotocol(chosen) if chosen and answered else _raw(response))
            await writer.drain()
            await asyncio.gather(_copy(reader, sdk_writer), _copy(sdk_reader, writer))
        finally:
            sdk_writer.close()


def _raw(head: Handshake) -> bytes:
    return "\r\n".join([head.first, *(f"{k}: {v}" for k, v in head.headers), "", ""]).encode("latin-1")


async def _copy(source: asyncio.StreamReader, sink: asyncio.StreamWriter) -> None:
    """Bytes from ``source`` to ``sink`` until either end closes (then both are closed)."""
    try:
        while data := await source.read(COPY_BYTES):
            sink.write(data)
            await sink.drain()
    except ConnectionError:
        pass
    finally:
        sink.close()


async def _answer(writer: asyncio.StreamWriter, status: int, detail: str) -> None:
    body = orjson.dumps({"detail": detail})
    reason = {403: "Forbidden", 503: "Service Unavailable"}[status]
    writer.write(f"HTTP/1.1 {status} {reason}\r\ncontent-type: application/json\r\ncontent-length: {len(body)}\r\n"
                 "connection: close\r\n\r\n".encode() + body)
    await writer.drain()
