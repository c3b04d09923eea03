"""WebSockets: ``/ws/streams/{id}`` (viewers) and ``/ws/ingest/{id}`` (writers); docs/protocol.md.

Each viewer has a bounded queue and its own sender task. The stream offers
messages with ``put_nowait`` semantics; when a viewer's queue is full its
oldest frame is dropped and the viewer is told how many it lost (a
``dropped`` message). A send stuck for more than ``STALL_S`` closes that
viewer (code 1008). A stalled viewer never slows the stream or the others.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Awaitable

import orjson
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from hydrofdi.errors import ParameterError
from hydrofdi.live.manager import StreamManager
from hydrofdi.model.params import PRESETS
from hydrofdi.monitor.contract import DROP_REASONS

STALL_S = 5.0  # a send stuck this long closes the client (the 10 s history is ~3 MB at 1 kHz)
CLOSE_TIMEOUT_S = 1.0
QUEUE_FRAMES = 50  # 2 s of frames at 25 a second
UNKNOWN_STREAM = 4404
# What a send on a closed or broken socket raises (starlette: RuntimeError after
# close, WebSocketDisconnect or OSError on a dead connection).
SEND_ERRORS = (WebSocketDisconnect, RuntimeError, OSError)

router = APIRouter()


class Subscriber:
    """One viewer: ``preamble`` (hello, history) first, then offered messages in order."""

    def __init__(self, websocket: WebSocket, preamble: list[str], max_queued: int = QUEUE_FRAMES) -> None:
        self.websocket = websocket
        self.max_queued = max_queued
        self.lost = 0
        self._items: deque[tuple[str, bool]] = deque((text, False) for text in preamble)
        self._ready = asyncio.Event()
        self._ready.set()
        self._ended = False

    def offer(self, text: str, droppable: bool = True) -> None:
        """Queue ``text`` without waiting; when full, drop the oldest frame (events are kept)."""
        if self._ended:
            return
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

    async def run(self) -> None:
        """Send until the socket breaks, stalls or the stream ends; then close it."""
        try:
            while True:
                await self._ready.wait()
                self._ready.clear()
                while self._items:
                    if self.lost:
                        lost, self.lost = self.lost, 0
                        await _send(self.websocket, orjson.dumps({"type": "dropped", "frames": lost}).decode())
                    await _send(self.websocket, self._items.popleft()[0])
                if self._ended:
                    await _close(self.websocket, 1001, "stream stopped")
                    return
        except TimeoutError:
            await _close(self.websocket, 1008, f"client too slow: a send was stuck for {STALL_S:g} s")
        except SEND_ERRORS:
            return


async def _send(websocket: WebSocket, text: str) -> None:
    await asyncio.wait_for(websocket.send_text(text), STALL_S)


async def _close(websocket: WebSocket, code: int, reason: str) -> None:
    try:
        await asyncio.wait_for(websocket.close(code, reason), CLOSE_TIMEOUT_S)
    except (TimeoutError, *SEND_ERRORS):
        pass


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
    await websocket.accept()
    stream = None
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = _decode(message)
            if isinstance(data, str):
                await _send(websocket, _ack(0, error=data))
                continue
            try:
                if data.get("type") == "hello":
                    problem = _hello_problem(data)
                    if problem:
                        await _send(websocket, _error(problem))
                        continue
                    stream = await manager.ingest(stream_id, data.get("preset"), data.get("sample_rate_hz"))
                    await _send(websocket, _ack(0))
                    continue
                if stream is None or stream.stopped:
                    stream = await manager.ingest(stream_id)
            except ParameterError as error:
                await _send(websocket, _error(str(error)))
                await _close(websocket, 1008, "refused: see the error message")
                return
            outcome = await stream.accept(data)
            await _send(websocket, _ack(outcome.accepted, outcome.dropped, outcome.error))
            if stream.stopped:
                await _close(websocket, 1011, "the stream stopped: see the error message")
                return
    except (TimeoutError, *SEND_ERRORS):
        return


def _decode(message: dict) -> dict | str:
    """The JSON object of a message, or why it is not one."""
    try:
        data = orjson.loads(message.get("text") or message.get("bytes") or b"")
    except orjson.JSONDecodeError as error:
        return f"not JSON: {error}"
    if not isinstance(data, dict):
        return "send a JSON object: a sample, a batch or a hello"
    return data


def _hello_problem(hello: dict) -> str | None:
    """Why a hello is malformed (answered, the socket kept open), or None."""
    name, rate = hello.get("preset"), hello.get("sample_rate_hz")
    if name is not None and not isinstance(name, str):
        return f"preset={name!r} is not allowed: a preset name, one of {', '.join(PRESETS)}"
    if rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float))):
        return f"sample_rate_hz={rate!r} is not allowed: a number of Hz"
    return None


def _error(detail: str) -> str:
    return orjson.dumps({"type": "error", "detail": detail}).decode()


def _ack(accepted: int, dropped: dict[str, int] | None = None, error: str | None = None) -> str:
    ack: dict = {"type": "ack", "accepted": accepted, "dropped": dropped or dict.fromkeys(DROP_REASONS, 0)}
    if error:
        ack["error"] = error
    return orjson.dumps(ack).decode()
