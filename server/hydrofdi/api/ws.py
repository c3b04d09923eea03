"""WebSockets: ``/ws/streams/{id}`` (viewers) and ``/ws/ingest/{id}`` (writers); docs/protocol.md.

Each viewer has a bounded queue and its own sender task. The stream offers
messages with ``put_nowait`` semantics; when a viewer's queue is full its
oldest frame is dropped and the viewer is told how many it lost (a
``dropped`` message). A stalled viewer never slows the stream or the others,
and is closed (code 1008) within about :data:`STALL_S`: when one send has
been stuck that long, or its queue has stayed full that long.

Closing a client that does not read cannot work the polite way: the close
frame waits behind what the socket already buffered (a 10 s history is about
3 MB), and uvicorn's ``transport.close()`` keeps the socket and that buffer
until they drain, which is never. So after :data:`CLOSE_TIMEOUT_S` the
connection is aborted (:func:`abort`: ``SO_LINGER`` 0 and ``transport.abort()``,
a TCP reset, the buffers freed at once), reached through the server's own ``send`` that
:class:`hydrofdi.api.access.AccessGuard` leaves in the scope. The same
holds for an ingest client that stops reading its acks.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import struct
import time
from collections import deque
from collections.abc import Awaitable, Mapping
from typing import Any

import orjson
from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.responses import JSONResponse

from hydrofdi.api.access import RAW_SEND
from hydrofdi.errors import ParameterError
from hydrofdi.live.limits import LimitReached
from hydrofdi.live.manager import StreamManager
from hydrofdi.live.stream import Stream
from hydrofdi.live.sources.ingest import decode_payload, hello_problem
from hydrofdi.monitor.contract import DROP_REASONS

STALL_S = 5.0  # a send stuck (or a queue full) this long closes the client (history: ~3 MB at 1 kHz)
CLOSE_TIMEOUT_S = 1.0  # then a close not delivered within this aborts the connection
QUEUE_FRAMES = 50  # 2 s of frames at 25 a second
UNKNOWN_STREAM = 4404
TRY_AGAIN_LATER = 1013  # close code: the server is at a limit
log = logging.getLogger("hydrofdi.api")
# What a send on a closed or broken socket raises (starlette: RuntimeError after
# close, WebSocketDisconnect or OSError on a dead connection).
SEND_ERRORS = (WebSocketDisconnect, RuntimeError, OSError)

router = APIRouter()


class Subscriber:
    """One viewer: ``preamble`` (hello, history) first, then offered messages in order."""

    def __init__(self, websocket: WebSocket, preamble: list[str], max_queued: int = QUEUE_FRAMES,
                 stall_s: float = STALL_S) -> None:
        self.websocket = websocket
        self.max_queued = max_queued
        self.stall_s = stall_s
        self.lost = 0
        self._items: deque[tuple[str, bool]] = deque((text, False) for text in preamble)
        self._ready = asyncio.Event()
        self._ready.set()
        self._ended = False
        self._stalled: str | None = None  # why this client is being closed for stalling
        self._full_since: float | None = None  # monotonic time since when every offer found the queue full

    def offer(self, text: str, droppable: bool = True) -> None:
        """Queue ``text`` without waiting; when full, drop the oldest frame (events are kept).
        A queue full for ``stall_s`` closes the client (see the module docstring)."""
        if self._ended or self._stalled:
            return
        if len(self._items) >= self.max_queued:
            now = time.monotonic()
            if self._full_since is None:
                self._full_since = now
            if now - self._full_since > self.stall_s:
                self._stall(f"client too slow: its queue stayed full for {self.stall_s:g} s")
                return
        else:
            self._full_since = None
        if len(self._items) >= self.max_queued:
            oldest = next((i for i, (_, d) in enumerate(self._items) if d), None)
            if oldest is not None:
                del self._items[oldest]
                self.lost += 1
            elif droppable:
                self.lost += 1
                return
        self._items.append((text, droppable))
        self._ready.set()

    def end(self) -> None:
        """Stop after what is queued (the stream is gone)."""
        self._ended = True
        self._ready.set()

    def _stall(self, reason: str) -> None:
        """Close this client for stalling: politely if the sender gets to it, else by abort."""
        self._stalled = reason
        self._items.clear()
        self._ready.set()
        asyncio.get_running_loop().call_later(CLOSE_TIMEOUT_S, abort, self.websocket)

    async def run(self) -> None:
        """Send until the socket breaks, stalls or the stream ends; then close it."""
        try:
            while True:
                await self._ready.wait()
                self._ready.clear()
                while self._items and not self._stalled:
                    if self.lost:
                        lost, self.lost = self.lost, 0
                        await _send(self.websocket, orjson.dumps({"type": "dropped", "frames": lost}).decode(),
                                    self.stall_s)
                    await _send(self.websocket, self._items.popleft()[0], self.stall_s)
                if self._stalled:
                    await _close_stalled(self.websocket, self._stalled)
                    return
                if self._ended:
                    await _close(self.websocket, 1001, "stream stopped")
                    return
        except TimeoutError:
            self._stalled = f"client too slow: a send was stuck for {self.stall_s:g} s"
            await _close_stalled(self.websocket, self._stalled)
        except SEND_ERRORS:
            return


def abort(websocket: WebSocket) -> bool:
    """Abort the connection under ``websocket``: a TCP reset, its buffers freed at once. False
    when the server does not let us reach its transport (the socket is left to the server then).

    ``transport.abort()`` alone closes the file descriptor, but the kernel keeps an orphaned
    socket in FIN_WAIT1 with the megabytes it could not deliver, for minutes; ``SO_LINGER``
    with a zero timeout makes the close a reset that drops them.
    """
    send = websocket.scope.get(RAW_SEND)
    transport = getattr(getattr(send, "__self__", None), "transport", None)
    if transport is None or not hasattr(transport, "abort"):
        return False
    sock = transport.get_extra_info("socket")
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    transport.abort()
    return True


async def _send(websocket: WebSocket, text: str, timeout_s: float = STALL_S) -> None:
    """Send ``text``; TimeoutError when stuck ``timeout_s``. ``asyncio.timeout``, not ``wait_for``:
    no task per message (Python 3.11's ``wait_for`` makes one, and a loop turn to run it)."""
    async with asyncio.timeout(timeout_s):
        await websocket.send_text(text)


async def _close(websocket: WebSocket, code: int, reason: str) -> bool:
    """Close politely within CLOSE_TIMEOUT_S; whether the close frame went out."""
    try:
        await asyncio.wait_for(websocket.close(code, reason), CLOSE_TIMEOUT_S)
    except (TimeoutError, *SEND_ERRORS):
        return False
    return True


async def _close_stalled(websocket: WebSocket, reason: str) -> None:
    """Close a client that stopped reading (1008); abort what is still open after CLOSE_TIMEOUT_S."""
    if await _close(websocket, 1008, reason):
        await asyncio.sleep(CLOSE_TIMEOUT_S)  # time to deliver the close to a client that reads at last
    client = websocket.client
    log.warning("closed %s: %s", f"{client.host}:{client.port}" if client else "a client", reason)
    abort(websocket)


async def _until_disconnect(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends, until it disconnects."""
    while (await websocket.receive())["type"] != "websocket.disconnect":
        pass


async def _first_of(*work: Awaitable[None]) -> None:
    """Run ``work`` concurrently until one finishes; cancel the rest."""
    tasks = [asyncio.ensure_future(w) for w in work]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


@router.websocket("/ws/streams/{stream_id}")
async def stream_socket(websocket: WebSocket, stream_id: str) -> None:
    """Viewer: hello, history, then frames, events and dropped notices (docs/protocol.md)."""
    manager: StreamManager = websocket.app.state.streams
    await websocket.accept()
    stream = manager.streams.get(stream_id)
    if stream is None:
        await _close(websocket, UNKNOWN_STREAM, f"no stream {stream_id!r}; see GET /api/streams")
        return
    subscriber = Subscriber(websocket, [stream.hello(), stream.history_message()])
    stream.viewers.add(subscriber)
    try:
        await _first_of(subscriber.run(), _until_disconnect(websocket))
    finally:
        stream.viewers.discard(subscriber)


@router.websocket("/ws/ingest/{stream_id}")
async def ingest_socket(websocket: WebSocket, stream_id: str) -> None:
    """Writer: samples or batches in, one ``ack`` per message out (docs/protocol.md). The
    token is checked in front of the route (``hydrofdi.api.access``)."""
    manager: StreamManager = websocket.app.state.streams
    try:
        manager.check_room_for(stream_id)
    except LimitReached as error:  # a new id on a full server: 429 at the handshake when possible
        if "websocket.http.response" in websocket.scope.get("extensions", {}):
            await websocket.send_denial_response(JSONResponse({"detail": str(error)}, status_code=429))
            return
    await websocket.accept()
    session = _IngestSession(websocket, manager, stream_id)
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = _decode(message)
            # Nothing of a message outlives its handling: an idle socket waiting for the next
            # one must not keep the last one's decoded lists (tens of MB for a 4 MB batch).
            del message
            keep_open = await session.handle(data)
            del data
            if not keep_open:
                return
    except TimeoutError:
        await _close_stalled(websocket, f"ingest client too slow: an ack was stuck for {STALL_S:g} s")
    except SEND_ERRORS:
        return



class _IngestSession:
    """One ingest socket's stream and the hello it was given (kept for a restart)."""

    def __init__(self, websocket: WebSocket, manager: StreamManager, stream_id: str) -> None:
        self.websocket = websocket
        self.manager = manager
        self.stream_id = stream_id
        self.stream: Stream | None = None
        self.hello: tuple[object, object] = (None, None)  # the preset and rate this rig said

    async def handle(self, data: dict | str) -> bool:
        """Take one decoded message and answer it; False when the socket was closed."""
        websocket = self.websocket
        if isinstance(data, str):
            await _send(websocket, _ack(0, error=data))
            return True
        try:
            if data.get("type") == "hello":
                problem = hello_problem(data)
                if problem:
                    await _send(websocket, _error(problem))
                    return True
                self.stream = await self.manager.ingest(self.stream_id, data.get("preset"),
                                                        data.get("sample_rate_hz"))
                self.hello = (data.get("preset"), data.get("sample_rate_hz"))
                await _send(websocket, _ack(0))
                return True
            if self.stream is None or self.stream.stopped:
                self.stream = await self.manager.ingest(self.stream_id, *self.hello)
        except ParameterError as error:
            await _send(websocket, _error(str(error)))
            await _close(websocket, 1008, "refused: see the error message")
            return False
        except LimitReached as error:
            await _send(websocket, _error(str(error)))
            await _close(websocket, TRY_AGAIN_LATER, "the server is at a limit: see the error message")
            return False
        outcome = await self.stream.accept(data)
        await _send(websocket, _ack(outcome.accepted, outcome.dropped, outcome.error))
        if self.stream.stopped:
            await _close(websocket, 1011, "the stream stopped: see the error message")
            return False
        return True

def _decode(message: Mapping[str, Any]) -> dict | str:
    """The JSON object of a message, or why it is not one (the rule MQTT shares)."""
    return decode_payload(message.get("text") or message.get("bytes") or b"")


def _error(detail: str) -> str:
    return orjson.dumps({"type": "error", "detail": detail}).decode()


def _ack(accepted: int, dropped: dict[str, int] | None = None, error: str | None = None) -> str:
    ack: dict = {"type": "ack", "accepted": accepted, "dropped": dropped or dict.fromkeys(DROP_REASONS, 0)}
    if error:
        ack["error"] = error
    return orjson.dumps(ack).decode()
