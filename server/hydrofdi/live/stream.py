"""One live stream: a Monitor, its recent history, its recorder and its viewers.

A source (simulator, replay, ingest socket) calls :meth:`Stream.feed` with
batches as they come and :meth:`Stream.flush` about 25 times a second; each
flush sends every viewer one ``frame`` message with every sample fed since
the previous flush, then one ``event`` message per fault event
(docs/protocol.md). Processing is synchronous and runs in the event loop: a
1 kHz stream costs about 0.4 ms per 40-sample batch (bench/bench_streams.py).
"""

from __future__ import annotations

import logging
import math
from typing import Protocol

import numpy as np
import orjson

from hydrofdi.errors import HydroFDIError
from hydrofdi.io import RecordingWriter
from hydrofdi.live.frames import History, merge
from hydrofdi.model.params import Params
from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.monitor.contract import as_arrays, clean

log = logging.getLogger("hydrofdi.live")

FRAME_KEYS = ("t", "u", "v_measured", "v_observed", "p_a_measured", "p_a_observed", "p_b_measured",
              "p_b_observed", "residual", "residual_sum", "line_lower", "line_upper", "statistic",
              "threshold", "alarm", "channel", "decision")
RECORD_CHUNK_BYTES = 64 * 1024  # a crash loses at most one chunk, about 1 s at 1 kHz


class Viewer(Protocol):
    """What a stream needs of a WebSocket client (see ``hydrofdi.api.ws.Subscriber``)."""

    def offer(self, text: str, droppable: bool = True) -> None: ...

    def end(self) -> None: ...


class Recorder:
    """Writes a stream's accepted samples to MCAP with small chunks."""

    def __init__(self, path: str, params: Params, source: str) -> None:
        self.path = path
        self._meta = {"preset": params.name, "sample_rate_hz": str(params.sample_rate_hz),
                      "source": source}
        self._writer: RecordingWriter | None = None

    def write(self, samples: dict[str, np.ndarray]) -> None:
        if self._writer is None:
            self._writer = RecordingWriter(self.path, self._meta, chunk_size=RECORD_CHUNK_BYTES,
                                           fields=list(samples))
        self._writer.write_batch(samples)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


class Stream:
    """A live stream ``stream_id`` from ``source`` (``simulator:<name>``, ``replay:<file>``, ``ingest``).

    ``monitor`` does the detection; ``recorder``, when given, keeps the
    accepted samples. ``history_s`` is how much a new viewer gets first.
    """

    def __init__(self, stream_id: str, source: str, monitor: Monitor,
                 recorder: Recorder | None = None, history_s: float = 10.0) -> None:
        self.id = stream_id
        self.source = source
        self.monitor = monitor
        self.params = monitor.params
        self.recorder = recorder
        self.history = History(history_s, max_samples=int(2 * history_s * self.params.sample_rate_hz))
        self.viewers: set[Viewer] = set()
        self._pending: list[dict] = []
        self._accepted: list[dict[str, np.ndarray]] = []  # ingested, not yet processed

    # ---------------------------------------------------------------- describing
    def info(self) -> dict:
        """``{id, source, preset, sample_rate_hz, state}`` as ``GET /api/streams`` lists it."""
        return {"id": self.id, "source": self.source, "preset": self.params.name,
                "sample_rate_hz": self.params.sample_rate_hz, "state": self.monitor.state()["state"]}

    def hello(self) -> str:
        return _text({"type": "hello", "stream": self.info(), "state": self.monitor.state()})

    def history_message(self) -> str:
        empty = {key: [] for key in FRAME_KEYS} | {"events": [], "dropped": {}}
        return _text({"type": "history", **self.history.frame(empty)})

    # ---------------------------------------------------------------- data path
    def feed(self, batch: dict) -> Frame:
        """Run one batch (dict of parallel arrays, or of scalars for one sample) through the monitor."""
        arrays, n = as_arrays(batch)
        last_t = self.monitor.state()["last_t_s"]
        frame = self.monitor.process(arrays)
        if len(frame):
            self._pending.append(frame.to_json())
            if self.recorder is not None:
                kept, _ = clean(arrays, n, -math.inf if last_t is None else last_t, self.monitor.channels)
                self._record(self.recorder, kept)
        return frame

    def ingest(self, batch: dict) -> tuple[int, dict[str, int]]:
        """A pushed batch: validated now (for the ack), processed at the next flush.

        Coalescing pushes per frame tick costs one monitor call per tick instead
        of one per message (a sample at a time at 1 kHz: ~0.2 ms each).
        Returns the accepted count and the drop counts of this batch.
        """
        kept, counts = self.monitor.accept(batch)
        n = len(kept.get("t", ()))
        if n:
            self._accepted.append(kept)
        return n, counts

    def _process_accepted(self) -> None:
        parts, self._accepted = self._accepted, []
        if not parts:
            return
        kept = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        frame = self.monitor.process_accepted(kept)
        if len(frame):
            self._pending.append(frame.to_json())
            if self.recorder is not None:
                self._record(self.recorder, kept)

    def flush(self) -> None:
        """Send every viewer what was fed since the last flush (nothing if no sample came)."""
        self._process_accepted()
        frames, self._pending = self._pending, []
        if not frames:
            return
        merged = merge(frames)
        body = orjson.dumps(merged)
        self.history.add(merged, body)
        state = orjson.dumps(self.monitor.state())
        message = (b'{"type":"frame","state":' + state + b"," + body[1:]).decode()
        events = [_text({"type": "event", "event": e}) for e in merged["events"]]
        for viewer in list(self.viewers):
            viewer.offer(message)
            for event in events:
                viewer.offer(event, droppable=False)

    def close(self) -> None:
        """Stop: process what was accepted, end every viewer's connection, finish the recording."""
        self._process_accepted()
        for viewer in list(self.viewers):
            viewer.end()
        self.viewers.clear()
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    def _record(self, recorder: Recorder, kept: dict[str, np.ndarray]) -> None:
        try:
            recorder.write(kept)
        except (HydroFDIError, OSError) as error:
            log.error("stream %s: recording to %s stopped: %s", self.id, recorder.path, error)
            self.recorder = None
            recorder.close()


def _text(message: dict) -> str:
    return orjson.dumps(message).decode()
