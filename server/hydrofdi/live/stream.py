"""One live stream: a Monitor, its recent history, its recorder and its viewers.

A source (simulator, replay, ingest socket) hands :meth:`Stream.accept`
batches as they come (validated at once: the ingest ack) and calls
:meth:`Stream.tick` about 25 times a second. A tick runs the accepted samples
through the monitor and sends every viewer one ``frame`` message with them,
then one ``event`` message per fault event (docs/protocol.md).

A heavy tick never runs on the event loop: it runs in a worker thread
(``executor``), so it delays neither the server nor the other streams. Heavy
is a tick with more than :data:`INLINE_MAX_SAMPLES` samples, one whose
samples span a jump in ``t``, or any tick of a stream whose last tick took
over :data:`INLINE_MAX_COST_S`. A usual tick (about 0.4 ms for 40 samples)
is processed at once: a thread hop and the GIL hand-overs around it would
cost the event loop more than the work, at 25 ticks a second per stream,
and the ingest-to-viewer latency stays what bench_latency measures. A
per-stream lock keeps the monitor's processing to one caller at a time (a
call that finds it busy waits in a worker thread). Validation
(``Monitor.accept``) touches only the monitor's contract state (fields, last
accepted ``t``, drop counts), so it runs at once on the event loop, beside
a tick, under a short queue lock.

The stream keeps its last :data:`EVENTS_KEPT` fault events (``events``,
each with ``diagnosis``: ``None`` until the monitor diagnoses), for
``GET /api/streams/{id}/events`` and a new viewer's hello. After a detector
switch the state's ``statistic`` and ``threshold`` are ``None`` until the new
detector has judged a tick (the old detector's numbers are not the new one's).
A loop of a simulation or replay restarts the observer from the first sample
after the seam, as after a jump in ``t`` (the monitor's initial estimate is
for the stream's start only).

The monitor may run in another process (:mod:`hydrofdi.live.monitor_hosts`,
for streams beyond the first few): then a tick sends the samples there and
awaits the frame, and the event loop goes on meanwhile (no thread waits).

A stream survives its monitor: an exception while processing is logged,
the batch is discarded, the stream gets a fresh monitor (same detector,
calibrating again), and ``error`` in its state says what happened. After
:data:`MAX_FAILURES_IN_A_ROW` failures without a good tick in between it
stops (state ``stopped``). At most ``max_pending_s`` of accepted samples wait
for a tick; beyond that a batch is refused with a message.
"""

from __future__ import annotations

import asyncio
import logging
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np
import orjson

from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.live.frames import History, PublishedFrame, empty_frame
from hydrofdi.live.monitor_hosts import RemoteMonitor
from hydrofdi.live.recorder import Recorder
from hydrofdi.monitor.contract import DROP_REASONS, FIELDS
from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.monitor import Monitor

log = logging.getLogger("hydrofdi.live")

STREAM_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
STREAM_ID_RULE = "1 to 64 characters, each a letter A-Z or a-z, a digit, '_', '.' or '-'"
MAX_FAILURES_IN_A_ROW = 3
INLINE_MAX_SAMPLES = 2000  # more in one tick: processed in a worker thread
INLINE_MAX_COST_S = 0.005  # a stream whose last tick took longer: its ticks go to a worker thread
INLINE_MAX_JUMP_S = 1.0  # samples spanning a jump in t longer than this: to a worker thread
MAX_PENDING_S = 10.0  # stream time of accepted samples that may wait for a tick
MIN_PENDING_SAMPLES = 10_000
DEFAULT_DETECTOR = "monitor"
EVENTS_KEPT = 200  # the last fault events a stream keeps for the events endpoint and the hello

T = TypeVar("T")
AnyMonitor = Monitor | RemoteMonitor
MonitorFactory = Callable[[str, "dict | None"], AnyMonitor]  # (detector, options) -> a fresh monitor


def check_stream_id(value: object) -> str:
    """``value`` if it is an allowed stream id; ParameterError saying what is allowed otherwise."""
    if not isinstance(value, str) or not STREAM_ID.fullmatch(value):
        raise ParameterError("stream_id", value, STREAM_ID_RULE)
    return value


def stream_id_base(name: str, room: int = 8) -> str:
    """An allowed id made from ``name`` (a scenario or file name): other characters
    become ``_``, and ``room`` characters are left for a ``-N`` suffix."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)[: 64 - room] or "stream"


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
    """A tick's outcome, built in the worker (or the monitor's process) and published on the
    event loop: the frame with its viewers' JSON, or the failure."""

    frame: PublishedFrame | None = None
    error: str | None = None
    samples: dict[str, np.ndarray] | None = None  # the accepted samples the frame was made of


class Stream:
    """A live stream ``stream_id`` from ``source`` (``simulator:<name>``, ``replay:<file>``, ``ingest``).

    ``make_monitor(detector, options)`` builds its monitor (again after a
    failure; ``monitor`` is the first one when already built); ``recorder``,
    when given, keeps the accepted samples;
    ``history_s`` is how much a new viewer gets first; ``executor`` runs the
    monitor (the event loop's default executor when ``None``).
    """

    def __init__(self, stream_id: str, source: str, make_monitor: MonitorFactory,
                 recorder: Recorder | None = None, history_s: float = 10.0,
                 executor: Executor | None = None, max_pending_s: float = MAX_PENDING_S,
                 monitor: AnyMonitor | None = None) -> None:
        self.id = stream_id
        self.source = source
        self.monitor = monitor if monitor is not None else make_monitor(DEFAULT_DETECTOR, None)
        self.params = self.monitor.params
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
        self._make_monitor = make_monitor
        self._executor = executor
        self._lock = threading.Lock()  # one processing call at a time
        self._remote_turn = asyncio.Lock()  # one tick at a time of a monitor in another process
        self._queue = threading.Lock()  # the accepted samples and the monitor reference; held briefly
        self._accepted: list[tuple[dict[str, np.ndarray], dict[str, int]]] = []
        self._pending = 0
        self._max_pending = max(MIN_PENDING_SAMPLES, int(max_pending_s * self.params.sample_rate_hz))
        self._failures = 0
        self._restarts = 0
        self._last_cost_s = 0.0  # of the last tick's processing
        self._processed_t = -np.inf  # t of the last processed sample
        self._state = self.monitor.state()
        self._new_detector = False  # switched, and not judged a tick yet: no statistic nor threshold
        self._events: deque[dict] = deque(maxlen=EVENTS_KEPT)
        self._last_sample = time.monotonic()  # wall clock of the last accepted sample (or of the start)

    # ---------------------------------------------------------------- describing
    def state(self) -> dict:
        """``Monitor.state()`` plus ``error``; while the monitor is busy, the last one taken."""
        if self._lock.acquire(blocking=False):
            try:
                self._state = self.monitor.state()
            finally:
                self._lock.release()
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
        if self.stopped:
            return Accepted(0, error=f"stream {self.id} has stopped: {self.error}")
        if self._pending >= self._max_pending:
            return Accepted(0, error=f"stream {self.id} is behind: {self._pending} accepted samples wait "
                            "to be processed; this batch is refused, send more slowly")
        problem = _shape_problem(batch)
        if problem:
            return Accepted(0, error=problem)
        try:
            return self._accept(batch)
        except Exception as error:  # noqa: BLE001 - a bad batch must not end the stream
            log.warning("stream %s: a batch could not be read: %r", self.id, error)
            return Accepted(0, error=f"cannot read this batch ({type(error).__name__}: {error})")

    async def tick(self) -> None:
        """Process what was accepted (at once, in a worker thread, or in the monitor's own
        process) and send it to every viewer."""
        if self.stopped or not self._accepted:
            return
        monitor = self.monitor
        if isinstance(monitor, RemoteMonitor):
            outcome = await self._process_remotely(monitor)
        else:
            outcome = await (self._call(self._process) if self._light() else self._offload(self._process))
        self._publish(outcome)

    async def restart_observer(self, from_rest: bool = False) -> None:
        """The rig jumped (a loop starts over): see ``Monitor.restart_observer``. The
        observer starts again from the first sample after the seam, not from the
        stream's initial estimate (that is the plant at rest, not where it is now),
        unless ``from_rest``: the plant starts over from rest (a thesis run), so the
        observer does too, from the stream's initial estimate where it has one, and
        detection goes on at once where the velocity is measured (a fault 0.15 s into the
        run is judged every pass); a fitted velocity starts over and keeps the pause."""
        await self._call(self._restart_observer, from_rest)

    async def set_detector(self, name: str, options: dict | None = None) -> dict:
        """Switch the detector (ParameterError for a bad name or option); returns the new state,
        whose ``statistic`` and ``threshold`` are ``None`` until the new detector judged a tick.
        Runs in a worker thread (building a detector may take a while), never beside a tick.
        The state is the one taken in the switch: a tick may judge before this coroutine resumes."""
        return await self._offload(self._set_detector, name, options)

    def stop(self, reason: str) -> None:
        """Stop for good (the source failed): say why in the state and to the viewers."""
        if self.stopped:
            return
        self.stopped = True
        self.error = reason
        self._publish(_Tick(error=reason))

    async def close(self) -> None:
        """Stop: process what was accepted, end every viewer's connection, finish the recording."""
        if not self.stopped and self._accepted:
            self._publish(await self._offload(self._process))
        for viewer in list(self.viewers):
            viewer.end()
        self.viewers.clear()
        self._tell_listeners(None, None)
        if self.recorder is not None:
            await self._offload(self._close_recorder)
        await self._offload(release, self.monitor)

    # ---------------------------------------------------------------- in the lock
    def _restart_observer(self, from_rest: bool) -> None:
        at_estimate = from_rest and self.monitor.initial_estimate is not None
        # Without a velocity sensor the velocity fit starts over at the seam too, and its own
        # start-up is a transient (fig8.16 false-alarmed without the pause).
        measured_v = "v" in (self.monitor.channels or ())
        self.monitor.restart_observer(from_first_sample=not at_estimate,
                                      pause=not (at_estimate and measured_v))

    def _set_detector(self, name: str, options: dict | None) -> dict:
        self.monitor.set_detector(name, options)
        self._new_detector = True
        self._state = self.monitor.state()
        return self._described(self._state)

    def _accept(self, batch: dict) -> Accepted:
        with self._queue:
            kept, counts = self.monitor.accept(batch)
            n = len(kept.get("t", ()))
            if n:
                self._accepted.append((kept, counts))
                self._pending += n
                self._last_sample = time.monotonic()
        return Accepted(n, counts)

    def _light(self) -> bool:
        """Whether the next tick is predictably quick (see the module docstring)."""
        with self._queue:
            parts = list(self._accepted)
        if not parts or self._last_cost_s > INLINE_MAX_COST_S or self._pending > INLINE_MAX_SAMPLES:
            return not parts
        rate = self.params.sample_rate_hz
        t = np.concatenate([kept["t"] for kept, _ in parts]) if len(parts) > 1 else parts[0][0]["t"]
        steps = np.diff(t) if self._processed_t == -np.inf else np.diff(t, prepend=self._processed_t)
        return not (len(steps) and steps.max() > max(INLINE_MAX_JUMP_S, 4.0 / rate))

    def _process(self) -> _Tick:
        start = time.perf_counter()
        try:
            return self._process_accepted()
        finally:
            self._last_cost_s = time.perf_counter() - start

    def _process_accepted(self) -> _Tick:
        taken = self._take_accepted()
        if taken is None:
            return _Tick()
        kept, counts = taken
        try:
            tick = self._tick_of(kept, self.monitor.process_accepted(kept, counts))
        except Exception as error:  # noqa: BLE001 - the stream must outlive its monitor
            return self._failed(error, kept["t"])
        return self._succeeded(kept, tick)

    async def _process_remotely(self, monitor: RemoteMonitor) -> _Tick:
        """:meth:`_process_accepted` for a monitor in another process, awaited on the event loop."""
        async with self._remote_turn:
            taken = self._take_accepted()
            if taken is None:
                return _Tick()
            kept, counts = taken
            try:
                tick = self._tick_of(kept, await monitor.process_soon(kept, counts))
            except Exception as error:  # noqa: BLE001 - the stream must outlive its monitor
                return await self._offload(self._failed, error, kept["t"])
            return self._succeeded(kept, tick)

    def _take_accepted(self) -> tuple[dict[str, np.ndarray], dict[str, int]] | None:
        """The samples accepted since the last tick, as one batch, and their drop counts."""
        with self._queue:
            parts, self._accepted, self._pending = self._accepted, [], 0
        if not parts:
            return None
        self._processed_t = float(parts[-1][0]["t"][-1])
        kept = {k: np.concatenate([p[k] for p, _ in parts]) for k in parts[0][0]}
        counts = {reason: sum(c.get(reason, 0) for _, c in parts) for reason in DROP_REASONS}
        return kept, counts

    @staticmethod
    def _tick_of(kept: dict[str, np.ndarray], frame: Frame | PublishedFrame) -> _Tick:
        """The tick of ``frame`` (its viewers' JSON made here for a monitor's Frame)."""
        if not len(frame):
            return _Tick()
        return _Tick(frame if isinstance(frame, PublishedFrame) else PublishedFrame.of(frame), samples=kept)

    def _succeeded(self, kept: dict[str, np.ndarray], tick: _Tick) -> _Tick:
        self._failures = 0
        if tick.frame is not None:
            self._new_detector = False
            if self.recorder is not None:
                self._record(self.recorder, kept, tick.frame.to_json())
        self._state = self.monitor.state()
        return tick

    def _failed(self, error: Exception, t: np.ndarray) -> _Tick:
        where = f"{len(t)} samples, t = {t[0]:.6g} to {t[-1]:.6g} s"
        log.error("stream %s: the monitor failed on %s", self.id, where, exc_info=error)
        self._failures += 1
        what = f"the monitor failed on {where} ({type(error).__name__}: {error})"
        if self._failures >= MAX_FAILURES_IN_A_ROW:
            with self._queue:
                self.stopped, self._accepted, self._pending = True, [], 0
            self.error = f"{what}; that was {self._failures} failures in a row, so the stream stopped"
            log.error("stream %s stopped: %s", self.id, self.error)
            return _Tick(error=self.error)
        detector, options = self.monitor.detector, self.monitor.options
        try:
            fresh = self._make_monitor(detector, options)
        except HydroFDIError:
            fresh = self._make_monitor(DEFAULT_DETECTOR, None)
        with self._queue:  # what the old monitor accepted meanwhile goes with it
            old, self.monitor, self._accepted, self._pending = self.monitor, fresh, [], 0
        release(old)
        self._restarts += 1
        self.error = (f"{what}; those samples were discarded and the stream restarted with a fresh monitor, "
                      f"calibrating again (restart {self._restarts})")
        self._state = self.monitor.state()
        return _Tick(error=self.error)

    def _record(self, recorder: Recorder, kept: dict[str, np.ndarray], frame: dict) -> None:
        try:
            recorder.write(kept, frame)
        except (HydroFDIError, OSError, ValueError) as error:
            log.error("stream %s: recording to %s stopped: %s", self.id, recorder.path, error)
            self.recorder = None
            recorder.close()

    def _close_recorder(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    # ---------------------------------------------------------------- plumbing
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

    async def _call(self, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)`` holding the lock: at once when free, else in a worker thread."""
        if self._lock.acquire(blocking=False):
            try:
                return fn(*args)
            finally:
                self._lock.release()
        return await self._offload(fn, *args)

    async def _offload(self, fn: Callable[..., T], *args: Any) -> T:
        return await asyncio.get_running_loop().run_in_executor(self._executor, self._locked, fn, args)

    def _locked(self, fn: Callable[..., T], args: tuple) -> T:
        with self._lock:
            return fn(*args)


def release(monitor: AnyMonitor) -> None:
    """Let ``monitor`` go: one in another process is dropped there."""
    if isinstance(monitor, RemoteMonitor):
        monitor.close()


def _shape_problem(batch: dict) -> str | None:
    """Why ``batch`` is not a sample or a batch of flat parallel arrays (None if it is)."""
    for key in FIELDS:
        value = batch.get(key)
        if isinstance(value, dict) or (isinstance(value, list)
                                       and any(isinstance(x, (list, dict)) for x in value)):
            return (f"field {key!r} holds nested lists or objects: send one number per sample, "
                    "as a number or a flat list of numbers")
    return None


def _text(message: dict) -> str:
    return orjson.dumps(message).decode()


__all__ = ["Accepted", "AnyMonitor", "MonitorFactory", "Stream", "Viewer", "check_stream_id", "release",
           "stream_id_base"]
