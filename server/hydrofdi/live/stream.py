"""One live stream: a Monitor, its recent history, its recorder and its viewers.

A source (simulator, replay, ingest socket) hands :meth:`Stream.accept`
batches as they come (validated once, at once: the ingest ack) and calls
:meth:`Stream.tick` about 25 times a second. A tick runs the accepted samples
through the monitor, records them, and sends every viewer one ``frame``
message with them, then one ``event`` message per fault event
(docs/protocol.md). Processing is synchronous and runs in the event loop: a
1 kHz stream costs about 0.4 ms per 40-sample batch (bench/bench_streams.py).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import orjson

from hydrofdi.errors import HydroFDIError
from hydrofdi.live.frames import History, empty_frame
from hydrofdi.live.recorder import Recorder
from hydrofdi.monitor.contract import DROP_REASONS
from hydrofdi.monitor.monitor import Monitor

log = logging.getLogger("hydrofdi.live")

DEFAULT_DETECTOR = "monitor"
MonitorFactory = Callable[[str, "dict | None"], Monitor]  # (detector, options) -> a fresh Monitor


class Viewer(Protocol):
    """What a stream needs of a WebSocket client (see ``hydrofdi.api.ws.Subscriber``)."""

    def offer(self, text: str, droppable: bool = True) -> None: ...

    def end(self) -> None: ...


@dataclass(frozen=True)
class Accepted:
    """What :meth:`Stream.accept` did with a batch: samples kept and drops by reason."""

    accepted: int
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))


class Stream:
    """A live stream ``stream_id`` from ``source`` (``simulator:<name>``, ``replay:<file>``, ``ingest``).

    ``make_monitor(detector, options)`` builds its monitor; ``recorder``,
    when given, keeps the accepted samples; ``history_s`` is how much a new
    viewer gets first.
    """

    def __init__(self, stream_id: str, source: str, make_monitor: MonitorFactory,
                 recorder: Recorder | None = None, history_s: float = 10.0) -> None:
        self.id = stream_id
        self.source = source
        self.monitor = make_monitor(DEFAULT_DETECTOR, None)
        self.params = self.monitor.params
        self.recorder = recorder
        self.history = History(history_s, max_samples=int(2 * history_s * self.params.sample_rate_hz))
        self.viewers: set[Viewer] = set()
        self._accepted: list[tuple[dict[str, np.ndarray], dict[str, int]]] = []

    # ---------------------------------------------------------------- describing
    def state(self) -> dict:
        """``Monitor.state()``, as ``GET /api/streams/{id}/state`` answers."""
        return self.monitor.state()

    def info(self) -> dict:
        """``{id, source, preset, sample_rate_hz, state}`` as ``GET /api/streams`` lists it."""
        return {"id": self.id, "source": self.source, "preset": self.params.name,
                "sample_rate_hz": self.params.sample_rate_hz, "state": self.state()["state"]}

    def hello(self) -> str:
        return _text({"type": "hello", "stream": self.info(), "state": self.state()})

    def history_message(self) -> str:
        return _text({"type": "history", **self.history.frame(empty_frame())})

    # ---------------------------------------------------------------- data path
    async def accept(self, batch: dict) -> Accepted:
        """Validate ``batch`` (parallel arrays, or scalars for one sample) now, through
        ``Monitor.accept``; the kept samples are processed at the next :meth:`tick`."""
        kept, counts = self.monitor.accept(batch)
        n = len(kept.get("t", ()))
        if n:
            self._accepted.append((kept, counts))
        return Accepted(n, counts)

    async def tick(self) -> None:
        """Process what was accepted and send it to every viewer."""
        self._process()

    async def restart_observer(self) -> None:
        """The rig jumped (a loop starts over): see ``Monitor.restart_observer``."""
        self.monitor.restart_observer()

    async def set_detector(self, name: str, options: dict | None = None) -> dict:
        """Switch the detector (ParameterError for a bad name or option); returns the new state."""
        self.monitor.set_detector(name, options)
        return self.state()

    async def close(self) -> None:
        """Stop: process what was accepted, end every viewer's connection, finish the recording."""
        self._process()
        for viewer in list(self.viewers):
            viewer.end()
        self.viewers.clear()
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    # ---------------------------------------------------------------- helpers
    def _process(self) -> None:
        parts, self._accepted = self._accepted, []
        if not parts:
            return
        kept = {k: np.concatenate([p[k] for p, _ in parts]) for k in parts[0][0]}
        counts = {reason: sum(c.get(reason, 0) for _, c in parts) for reason in DROP_REASONS}
        frame = self.monitor.process_accepted(kept, counts)
        if not len(frame):
            return
        if self.recorder is not None:
            self._record(self.recorder, kept)
        message = frame.to_json()
        body = orjson.dumps(message)
        self.history.add(message, body)
        state = orjson.dumps(self.state())
        text = (b'{"type":"frame","state":' + state + b"," + body[1:]).decode()
        events = [_text({"type": "event", "event": e}) for e in message["events"]]
        for viewer in list(self.viewers):
            viewer.offer(text)
            for event in events:
                viewer.offer(event, droppable=False)

    def _record(self, recorder: Recorder, kept: dict[str, np.ndarray]) -> None:
        try:
            recorder.write(kept)
        except (HydroFDIError, OSError) as error:
            log.error("stream %s: recording to %s stopped: %s", self.id, recorder.path, error)
            self.recorder = None
            recorder.close()


def _text(message: dict) -> str:
    return orjson.dumps(message).decode()
