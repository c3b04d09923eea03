"""One live stream: a monitor's runner, its recent history, its recorder and its viewers.

A source (simulator, replay, ingest socket) hands :meth:`Stream.accept`
batches as they come (validated at once: the ingest ack) and calls
:meth:`Stream.tick` about 25 times a second. A tick runs the accepted samples
through the monitor and sends every viewer one ``frame`` message with them,
then one ``event`` message per fault event (docs/protocol.md).

The stream knows its monitor through a :class:`~hydrofdi.live.runner.MonitorRunner`:
in the server process (:class:`~hydrofdi.live.runner.LocalRunner`, whose heavy ticks
go to a worker thread) or in a monitor process of its own
(:class:`~hydrofdi.live.monitor_hosts.RemoteRunner`, awaited on the event loop). The
stream itself keeps the queue of accepted samples, the failure policy and the
publishing, the same for both.

Every call of the stream, and so of its runner, is made on the event loop, and one
:class:`asyncio.Lock` (the stream's *turn*) keeps the runner's awaited calls (a tick,
a detector switch, an observer restart, a restart after a failure) to one at a time:
a call that finds the runner busy awaits its turn on the loop, and no thread ever
waits on a lock (a threading lock would make the loop, or a worker thread, wait for a
heavy tick). Free, the lock is taken without giving way to the loop, so a usual tick
is still processed at once. The queue of accepted samples is touched on the loop only,
so it needs no lock. Validation (``accept``) touches only the monitor's contract state
(fields, last accepted ``t``, drop counts), so it runs at once, beside a tick; while
the runner is busy, :meth:`Stream.state` gives the last state taken.

The stream keeps its last :data:`EVENTS_KEPT` fault events (``events``,
each with ``diagnosis``: ``None`` until the monitor diagnoses), for
``GET /api/streams/{id}/events`` and a new viewer's hello. After a detector
switch the state's ``statistic`` and ``threshold`` are ``None`` until the new
detector has judged a tick (the old detector's numbers are not the new one's).
A loop of a simulation or replay restarts the observer from the first sample
after the seam, as after a jump in ``t`` (the monitor's initial estimate is
for the stream's start only).

A stream survives its monitor: an exception while processing is logged,
the batch is discarded, the stream gets a fresh runner (same detector,
calibrating again), and ``error`` in its state says what happened. After
:data:`MAX_FAILURES_IN_A_ROW` failures without a good tick in between it
stops (state ``stopped``). At most ``max_pending_s`` of accepted samples wait
for a tick; beyond that a batch is refused with a message.
"""

from __future__ import annotations

import asyncio
import logging
import re
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import orjson

from hydrofdi.errors import HydroFDIError
from hydrofdi.live.frames import History, PublishedFrame, empty_frame
from hydrofdi.live.recorder import Recorder
from hydrofdi.live.runner import MonitorRunner
from hydrofdi.monitor.contract import DROP_REASONS, MalformedBatch
from hydrofdi.runtime import run_in_thread

log = logging.getLogger("hydrofdi.live")

MAX_FAILURES_IN_A_ROW = 3
MAX_PENDING_S = 10.0  # stream time of accepted samples that may wait for a tick
MIN_PENDING_SAMPLES = 10_000
DEFAULT_DETECTOR = "monitor"
EVENTS_KEPT = 200  # the last fault events a stream keeps for the events endpoint and the hello

# (detector, options) -> a fresh runner; it may take a while (a calibration, a process to
# start), so a stream calls it in a worker thread.
RunnerFactory = Callable[[str, dict | None], MonitorRunner]


def stream_id_base(name: str, room: int = 8) -> str:
    """An allowed id made from ``name`` (a scenario or file name): other characters
    become ``_``, and ``room`` characters are left for a ``-N`` suffix."""
    return re.sub(r"^\.|[^A-Za-z0-9_.-]", "_", name)[: 64 - room] or "stream"


class Viewer(Protocol):
    """What a stream needs of a WebSocket client (see ``hydrofdi.api.ws.Subscriber``)."""

    def offer(self, text: str, droppable: bool = True) -> None: ...

    def end(self) -> None: ...


@dataclass(frozen=True)
class Accepted:
    """What :meth:`Stream.accept` did with a batch: samples kept, drops by reason, or why refused."""

    accepted: int
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))
    error: str | None = None


@dataclass(frozen=True)
class _Tick:
    """A tick's outcome, published on the event loop: the frame with its viewers' JSON, or
    the failure."""

    frame: PublishedFrame | None = None
    error: str | None = None
    samples: dict[str, np.ndarray] | None = None  # the accepted samples the frame was made of


class Stream:
    """A live stream ``stream_id`` from ``source`` (``simulator:<name>``, ``replay:<file>``, ``ingest``).

    ``make_runner(detector, options)`` builds the runner of its monitor (again after a
    failure; ``runner`` is the first one when already built); ``recorder``, when given,
    keeps the accepted samples; ``history_s`` is how much a new viewer gets first;
    ``executor`` runs the stream's blocking work (a fresh runner after a failure, the
    recorder's closing; the event loop's default executor when ``None``).
    """

    def __init__(self, stream_id: str, source: str, make_runner: RunnerFactory,
                 recorder: Recorder | None = None, history_s: float = 10.0,
                 executor: Executor | None = None, max_pending_s: float = MAX_PENDING_S,
                 runner: MonitorRunner | None = None) -> None:
        self.id = stream_id
        self.source = source
        self.runner = runner if runner is not None else make_runner(DEFAULT_DETECTOR, None)
        self.params = self.runner.params
        self.recorder = recorder
        self.history = History(history_s, max_samples=int(2 * history_s * self.params.sample_rate_hz))
        self.viewers: set[Viewer] = set()
        self.error: str | None = None  # the last failure, for the state and the page
        self.calibration_note = ""  # what the banner says about the calibration (set by the manager)
        self.stopped = False
        self.on_stop: Callable[[], None] | None = None  # set by the manager: ends the source
        # Integrations (MQTT, Foxglove, metrics): called on the event loop with every published
        # frame (times, events with their diagnosis, the viewers' JSON; a listener that needs
        # the columns calls to_json()) and the accepted samples it was made of; with
        # (None, None) once the stream closed.
        self.listeners: list[Callable[[Stream, PublishedFrame | None, dict | None], None]] = []
        self._make_runner = make_runner
        self._executor = executor
        self._turn = asyncio.Lock()  # the runner's awaited calls, one at a time (module docstring)
        self._accepted: list[tuple[dict[str, np.ndarray], dict[str, int]]] = []
        self._pending = 0
        self._max_pending = max(MIN_PENDING_SAMPLES, int(max_pending_s * self.params.sample_rate_hz))
        self._failures = 0
        self._restarts = 0
        self._state = self.runner.state()
        self._new_detector = False  # switched, and not judged a tick yet: no statistic nor threshold
        self._events: deque[dict] = deque(maxlen=EVENTS_KEPT)
        self._last_sample = time.monotonic()  # wall clock of the last accepted sample (or of the start)
        # Wall-clock ns of t = 0 s, from when the source handed over the first sample: the log
        # times of Foxglove live and of the recording (None before the first sample).
        self.clock_base_ns: int | None = None

    # ---------------------------------------------------------------- describing
    def state(self) -> dict:
        """The monitor's state plus ``error``; while the runner is busy, the last one taken."""
        if not self._turn.locked():
            self._state = self.runner.state()
        return self._described(self._state)

    def _described(self, monitor_state: dict) -> dict:
        """``monitor_state`` as the stream reports it (with ``error``; no judgement yet from a new detector)."""
        state = {**monitor_state, "error": self.error, "calibration_note": self.calibration_note}
        if self._new_detector:
            state["statistic"] = state["threshold"] = None
        if self.stopped:
            state["state"] = "stopped"
        return state

    def info(self) -> dict:
        """``{id, source, preset, sample_rate_hz, state, error, viewers}`` as ``GET /api/streams`` lists it."""
        state = self.state()
        return {"id": self.id, "source": self.source, "preset": self.params.name,
                "sample_rate_hz": self.params.sample_rate_hz, "state": state["state"], "error": self.error,
                "viewers": len(self.viewers)}

    def events(self) -> list[dict]:
        """The last :data:`EVENTS_KEPT` events, oldest first, as the WebSocket ``event`` messages carry them."""
        return list(self._events)

    def add_event(self, event: dict) -> None:
        """Keep ``event`` among the stream's events and send it to every viewer: a note of an
        integration (``samples-lost`` from MQTT), not of the monitor."""
        self._events.append(event)
        text = _text({"type": "event", "event": event})
        for viewer in list(self.viewers):
            viewer.offer(text, droppable=False)

    def idle_s(self) -> float:
        """Seconds since the last accepted sample (since the start when none came)."""
        return time.monotonic() - self._last_sample

    def hello(self) -> str:
        return _text({"type": "hello", "stream": self.info(), "state": self.state(), "events": self.events()})

    def history_message(self) -> str:
        return _text({"type": "history", **self.history.frame(empty_frame())})

    # ---------------------------------------------------------------- data path
    async def accept(self, batch: dict) -> Accepted:
        """Validate ``batch`` (parallel arrays, or scalars for one sample) now; it is
        processed at the next :meth:`tick`. Never raises for what the batch holds."""
        arrived_ns = time.time_ns()  # before validating: the first call of a cold contract is slow
        if self.stopped:
            return Accepted(0, error=f"stream {self.id} has stopped: {self.error}")
        if self._pending >= self._max_pending:
            return Accepted(0, error=f"stream {self.id} is behind: {self._pending} accepted samples wait "
                            "to be processed; this batch is refused, send more slowly")
        try:
            kept, counts = self.runner.accept(batch)
        except MalformedBatch as error:  # counted once by the runner's contract
            return Accepted(0, dict.fromkeys(DROP_REASONS, 0) | {"malformed_batch": 1}, str(error))
        except Exception as error:  # noqa: BLE001 - a bad batch must not end the stream
            log.warning("stream %s: a batch could not be read: %r", self.id, error)
            return Accepted(0, error=f"cannot read this batch ({type(error).__name__}: {error})")
        n = len(kept.get("t", ()))
        if n:
            if self.clock_base_ns is None:
                self.clock_base_ns = arrived_ns - round(float(kept["t"][0]) * 1e9)
            self._accepted.append((kept, counts))
            self._pending += n
            self._last_sample = time.monotonic()
        return Accepted(n, counts)

    async def tick(self) -> None:
        """Process what was accepted (where the runner runs it) and send it to every viewer."""
        if self.stopped or not self._accepted:
            return
        # Shielded: when the stream is removed meanwhile (its source's task cancelled), the
        # samples taken are still processed and recorded; close() waits for them.
        outcome = await asyncio.shield(self._process_in_turn())
        self._publish(outcome)

    async def _process_in_turn(self) -> _Tick:
        async with self._turn:
            return await self._process()

    async def restart_observer(self, from_rest: bool = False) -> None:
        """The rig jumped (a loop starts over): see ``Monitor.restart_observer``. The
        observer starts again from the first sample after the seam, not from the
        stream's initial estimate (that is the plant at rest, not where it is now),
        unless ``from_rest``: the plant starts over from rest (a thesis run), so the
        observer does too, from the stream's initial estimate where it has one, and
        detection goes on at once where the velocity is measured (a fault 0.15 s into the
        run is judged every pass); a fitted velocity starts over and keeps the pause."""
        async with self._turn:
            at_estimate = from_rest and self.runner.initial_estimate is not None
            # Without a velocity sensor the velocity fit starts over at the seam too, and its own
            # start-up is a transient (fig8.16 false-alarmed without the pause).
            measured_v = "v" in (self.runner.channels or ())
            await self.runner.restart_observer(not at_estimate, not (at_estimate and measured_v))

    async def set_detector(self, name: str, options: dict | None = None) -> dict:
        """Switch the detector (ParameterError for a bad name or option); returns the state of
        the switch, whose ``statistic`` and ``threshold`` are ``None`` until the new detector
        judged a tick. Never beside a tick (building a detector may take a while: the runner
        does it off the event loop)."""
        async with self._turn:
            self._state = await self.runner.set_detector(name, options)
            self._new_detector = True
            return self._described(self._state)

    def stop(self, reason: str) -> None:
        """Stop for good (the source failed): say why in the state and to the viewers."""
        if self.stopped:
            return
        self.stopped = True
        self.error = reason
        self._publish(_Tick(error=reason))

    async def close(self) -> None:
        """Stop: process what was accepted, end every viewer's connection, finish the recording."""
        async with self._turn:
            pass  # a tick under way ends first: its samples are recorded before the file is finished
        if not self.stopped and self._accepted:
            await self.tick()
        for viewer in list(self.viewers):
            viewer.end()
        self.viewers.clear()
        self._tell_listeners(None, None)
        if self.recorder is not None:
            await run_in_thread(self._close_recorder, executor=self._executor)
        async with self._turn:
            await self.runner.close()

    # ---------------------------------------------------------------- in its turn
    async def _process(self) -> _Tick:
        taken = self._take_accepted()
        if taken is None:
            return _Tick()
        kept, counts = taken
        try:
            frame = await self.runner.process(kept, counts)
        except Exception as error:  # noqa: BLE001 - the stream must outlive its monitor
            return await self._failed(error, kept["t"])
        return self._succeeded(kept, frame)

    def _take_accepted(self) -> tuple[dict[str, np.ndarray], dict[str, int]] | None:
        """The samples accepted since the last tick, as one batch, and their drop counts."""
        parts, self._accepted, self._pending = self._accepted, [], 0
        if not parts:
            return None
        kept = {k: np.concatenate([p[k] for p, _ in parts]) for k in parts[0][0]}
        counts = {reason: sum(c.get(reason, 0) for _, c in parts) for reason in DROP_REASONS}
        return kept, counts

    def _succeeded(self, kept: dict[str, np.ndarray], frame: PublishedFrame) -> _Tick:
        self._failures = 0
        self._state = self.runner.state()
        if not len(frame):
            return _Tick()
        self._new_detector = False
        if self.recorder is not None:
            self._record(self.recorder, kept, frame.to_json())
        return _Tick(frame, samples=kept)

    async def _failed(self, error: Exception, t: np.ndarray) -> _Tick:
        where = f"{len(t)} samples, t = {t[0]:.6g} to {t[-1]:.6g} s"
        log.error("stream %s: the monitor failed on %s", self.id, where, exc_info=error)
        self._failures += 1
        what = f"the monitor failed on {where} ({type(error).__name__}: {error})"
        if self._failures >= MAX_FAILURES_IN_A_ROW:
            self.stopped, self._accepted, self._pending = True, [], 0
            self.error = f"{what}; that was {self._failures} failures in a row, so the stream stopped"
            log.error("stream %s stopped: %s", self.id, self.error)
            return _Tick(error=self.error)
        fresh = await run_in_thread(self._fresh_runner, self.runner.detector, self.runner.options,
                                    executor=self._executor)
        # What the old runner accepted meanwhile goes with it.
        old, self.runner, self._accepted, self._pending = self.runner, fresh, [], 0
        await old.close()
        self._restarts += 1
        self.error = (f"{what}; those samples were discarded and the stream restarted with a fresh monitor, "
                      f"calibrating again (restart {self._restarts})")
        self._state = self.runner.state()
        return _Tick(error=self.error)

    def _fresh_runner(self, detector: str, options: dict | None) -> MonitorRunner:
        """A runner with the failed one's detector (the default one if that cannot be built)."""
        try:
            return self._make_runner(detector, options)
        except HydroFDIError:
            return self._make_runner(DEFAULT_DETECTOR, None)

    def _record(self, recorder: Recorder, kept: dict[str, np.ndarray], frame: dict) -> None:
        try:
            recorder.write(kept, frame, self.clock_base_ns)
        except (HydroFDIError, OSError, ValueError) as error:
            log.error("stream %s: recording to %s stopped: %s", self.id, recorder.path, error)
            self.recorder = None
            recorder.close()

    def _close_recorder(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    # ---------------------------------------------------------------- publishing
    def _publish(self, outcome: _Tick) -> None:
        """On the event loop: history and viewers get the frame (or the failure)."""
        if outcome.error is not None:
            text = _text({"type": "error", "detail": outcome.error, "state": self.state()})
            for viewer in list(self.viewers):
                viewer.offer(text, droppable=False)
            if self.stopped and self.on_stop is not None:
                self.on_stop()
            return
        if outcome.frame is None:
            return
        frame_events = outcome.frame.events
        self.history.add({"t": outcome.frame.t_s}, outcome.frame.body)
        self._events.extend(frame_events)
        state = orjson.dumps(self.state())
        message = (b'{"type":"frame","state":' + state + b"," + outcome.frame.body[1:]).decode()
        events = [_text({"type": "event", "event": e}) for e in frame_events]
        for viewer in list(self.viewers):
            viewer.offer(message)
            for event in events:
                viewer.offer(event, droppable=False)
        if self.listeners:
            self._tell_listeners(outcome.frame, outcome.samples)

    def _tell_listeners(self, frame: PublishedFrame | None, samples: dict | None) -> None:
        for listener in list(self.listeners):
            try:
                listener(self, frame, samples)
            except Exception as error:  # noqa: BLE001 - an integration must not break the stream
                log.error("stream %s: a frame listener failed", self.id, exc_info=error)


def _text(message: dict) -> str:
    return orjson.dumps(message).decode()


__all__ = ["Accepted", "RunnerFactory", "Stream", "Viewer", "stream_id_base"]
