"""The live streams' memory: their episodes, events, state and health written to the rig store.

:class:`RigMemory` listens to every stream of a registry (the
:class:`~hydrofdi.live.manager.StreamManager`): a stream is a rig of its id and
preset; each ``fault-detected`` opens an episode and its ``fault-cleared``
closes it with the final diagnosis; every event is kept; the rig's state is
written when it changes (looked at once a second) and its health points
(``rigs.health.health_points``) once a minute. Times are the wall clock (UTC)
when the frame was published.

After each minute's health points of a rig, :attr:`RigMemory.latest` holds its
last estimates with their trend and forecast (fitted again at most every
:data:`FORECAST_EVERY_S`, over the last :data:`FORECAST_SPAN_DAYS`), and each
callback of :attr:`RigMemory.on_health` gets them, on the writer thread (the
Prometheus gauges and the retained MQTT ``hydrofdi/rigs/{id}/health`` read them).

Nothing here waits for the database on the event loop: the writes go to a
queue that one thread writes in batches, one transaction each, at most
:data:`FLUSH_S` after they were queued, so a server killed with -9 loses at most
about a second of them. A database that fails is logged and the batch tried again.

In the server's lifespan::

    memory = RigMemory(store, manager)   # watches the streams there are and those to come
    ...
    memory.close()                       # the last writes, then the thread ends
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from typing import Any, Protocol

import sqlalchemy as sa

from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.live.frames import PublishedFrame
from hydrofdi.live.healthy_tail import HealthyTail, is_rigs_own
from hydrofdi.live.stream import Stream
from hydrofdi.rigs.reports import health_reports
from hydrofdi.rigs.health import health_points as _health_points
from hydrofdi.rigs.store import RigStore
from hydrofdi.rigs.writes import Writes

log = logging.getLogger("hydrofdi.rigs")
FLUSH_S = 0.5  # a write waits at most this long for others to join its batch
HEALTH_EVERY_S = 60.0  # health points of a running rig, once a minute
COMMISSION_KEEP_S = 300.0  # a rig's own stream keeps its last healthy seconds for commissioning
STATE_EVERY_S = 1.0  # how often a stream's state is looked at
RETRY_S = 1.0  # a batch the database refused is tried again after this long
FORECAST_EVERY_S = 3600.0  # a rig's trend and forecast are fitted again at most this often
FORECAST_SPAN_DAYS = 7.0  # ... over this many days of its health points
MAX_QUEUED = 200_000  # writes waiting; beyond, new ones are dropped (and logged) until the database catches up
STOP = object()


class Registry(Protocol):
    """What the memory needs of the stream manager."""

    @property
    def streams(self) -> dict[str, Stream]: ...

    @property
    def on_new_stream(self) -> list[Callable[[Stream], None]]: ...


def health_points(stream: Stream) -> list:
    """The stream's health points now, from its monitor when it runs in this process (else none)."""
    monitor = getattr(stream.runner, "monitor", None)
    return [] if monitor is None else _health_points(monitor)


class _Watch:
    """What the memory remembers of one stream between frames."""

    def __init__(self, tail: HealthyTail | None = None) -> None:
        self.tail = tail  # a rig's own stream: its last healthy samples, for commissioning
        self.open_starts: dict[str, datetime] = {}  # an open episode's wall-clock start, by channel
        self.state: str | None = None
        self.state_checked = 0.0
        self.health_at = time.monotonic()  # the first health points a minute after the start


class RigMemory:
    """Writes what the registry's streams do to ``store``; see the module docstring.

    ``health_every_s`` is how often a running stream's health points are taken, by
    ``sample_health(stream)`` (:func:`health_points`, from its monitor).
    """

    def __init__(self, store: RigStore, registry: Registry, health_every_s: float = HEALTH_EVERY_S,
                 sample_health: Callable[[Stream], list] = health_points,
                 commission_keep_s: float = COMMISSION_KEEP_S) -> None:
        self.store = store
        self.commission_keep_s = commission_keep_s
        self.registry = registry
        self.health_every_s = health_every_s
        self.sample_health = sample_health
        self.written = 0  # writes committed (for the tests and the bench)
        self.latest: dict[str, dict] = {}  # rig -> {parameter: {unit, t, estimate, interval, limit, trend, forecast}}
        self.on_health: list[Callable[[str, dict], None]] = []  # called on the writer thread
        self._fitted_at: dict[str, float] = {}  # rig -> when its trend was last fitted (monotonic)
        self._queue: queue.Queue = queue.Queue()
        self._watched: dict[str, _Watch] = {}
        self._thread = threading.Thread(target=self._write_forever, name="hydrofdi-rig-memory", daemon=True)
        self._thread.start()
        for stream in list(registry.streams.values()):
            self.watch(stream)
        registry.on_new_stream.append(self.watch)

    def close(self) -> None:
        """Write what is queued, then stop the writer."""
        if self.watch in self.registry.on_new_stream:
            self.registry.on_new_stream.remove(self.watch)
        self._queue.put(STOP)
        self._thread.join(timeout=30)

    def flushed(self, timeout_s: float = 10.0) -> bool:
        """Wait until every write queued so far is committed (tests and benches)."""
        done = threading.Event()
        self._queue.put(done)
        return done.wait(timeout_s)

    # ---------------------------------------------------------------- on the event loop
    def watch(self, stream: Stream) -> None:
        keep = self.commission_keep_s > 0 and is_rigs_own(stream.source)
        self._watched[stream.id] = _Watch(HealthyTail(self.commission_keep_s) if keep else None)
        self._put(Writes.ensure_rig, stream.id, stream.params.name, datetime.now(UTC))
        stream.listeners.append(self._on_frame)

    def _put(self, method: Callable[..., None], *args: Any) -> None:
        if self._queue.qsize() >= MAX_QUEUED:
            log.error("rig memory: %d writes waiting for the database; %s dropped", MAX_QUEUED, method.__name__)
            return
        self._queue.put((method, args))

    def _on_frame(self, stream: Stream, frame: PublishedFrame | None, samples: dict | None) -> None:
        now = datetime.now(UTC)
        watch = self._watched.get(stream.id)
        if watch is None:
            return
        if frame is None:  # the stream ended
            self._watched.pop(stream.id, None)
            self._put(Writes.set_state, stream.id, None, now)
            return
        for event in frame.events:
            self._remember(stream.id, watch, event, now)
        clock = time.monotonic()
        if frame.events or clock - watch.state_checked >= STATE_EVERY_S:
            watch.state_checked = clock
            state = stream.state()["state"]
            if state != watch.state:
                watch.state = state
                self._put(Writes.set_state, stream.id, state, now)
        if watch.tail is not None:
            watch.tail.add(samples, None if frame.events else watch.state)  # an event: start afresh
        if clock - watch.health_at >= self.health_every_s:
            watch.health_at = clock
            self._put(Writes.record_health, stream.id, now, self.sample_health(stream))

    def healthy_samples(self, rig_id: str, seconds: float) -> dict | None:
        """The last ``seconds`` rig ``rig_id``'s live stream ran healthy (:class:`HealthyTail`),
        None when it has fewer. ParameterError when it has no live stream of its own here."""
        watch = self._watched.get(rig_id)
        if watch is None or watch.tail is None:
            raise ParameterError("rig", rig_id, "a rig whose own live stream (ingest socket or MQTT) runs on "
                                 "this server with HYDROFDI_COMMISSION_KEEP_S > 0; or upload a healthy "
                                 "recording (multipart field 'file')")
        return watch.tail.take(seconds)

    def healthy_seconds(self, rig_id: str) -> float:
        """How many seconds of healthy live samples are kept for the rig."""
        watch = self._watched.get(rig_id)
        return 0.0 if watch is None or watch.tail is None else watch.tail.seconds

    def _remember(self, rig_id: str, watch: _Watch, event: dict, now: datetime) -> None:
        self._put(Writes.record_event, rig_id, event, now)
        channel = event.get("channel") or ""
        if event.get("type") == "fault-detected":
            watch.open_starts[channel] = now
            self._put(Writes.record_episode, rig_id, {"start": now, "end": None, "channel": channel or None,
                                                      "diagnosis": event.get("diagnosis")}, now)
        elif event.get("type") == "fault-cleared":
            start = watch.open_starts.pop(channel, None)
            if start is None and watch.open_starts:  # cleared without its channel: the oldest open one
                start = watch.open_starts.pop(min(watch.open_starts, key=watch.open_starts.__getitem__))
            if start is not None:
                self._put(Writes.record_episode, rig_id, {"start": start, "end": now, "channel": channel or None,
                                                          "diagnosis": event.get("diagnosis")}, now)

    # ---------------------------------------------------------------- on the writer thread
    def _write_forever(self) -> None:
        stopping = False
        while not stopping:
            batch, waiters, stopping = self._next_batch()
            while batch:
                try:
                    with self.store.transaction() as writes:
                        for method, args in batch:
                            method(writes, *args)
                    self.written += len(batch)
                    self._health_written(batch)
                    batch = []
                except Exception as error:  # noqa: BLE001 - the database may come back; the loop must not die
                    if _refused(error):
                        log.error("rig memory: a write was refused and is dropped", exc_info=error)
                        batch = self._without_refused(batch)
                    else:
                        log.error("rig memory: the database failed; trying again in %g s", RETRY_S,
                                  exc_info=error)
                        time.sleep(RETRY_S)
            for waiter in waiters:
                waiter.set()

    def _health_written(self, batch: list) -> None:
        """Update :attr:`latest` with the health points of ``batch`` and tell :attr:`on_health`."""
        for method, args in batch:
            if method is not Writes.record_health or not args[2]:
                continue
            rig_id, at, points = args
            try:
                self._update_latest(rig_id, at, points)
            except Exception as error:  # noqa: BLE001 - a failed fit must not stop the writes
                log.error("rig memory: the health summary of %s failed", rig_id, exc_info=error)
                continue
            for callback in list(self.on_health):
                try:
                    callback(rig_id, self.latest[rig_id])
                except Exception as error:  # noqa: BLE001 - an integration must not stop the writes
                    log.error("rig memory: a health listener failed", exc_info=error)

    def _update_latest(self, rig_id: str, at: datetime, points: list) -> None:
        # A new dict, swapped in whole: the scrape threads read it meanwhile.
        summary = {name: dict(entry) for name, entry in self.latest.get(rig_id, {}).items()}
        clock = time.monotonic()
        if clock - self._fitted_at.get(rig_id, -FORECAST_EVERY_S) >= FORECAST_EVERY_S:
            self._fitted_at[rig_id] = clock
            reports = health_reports(self.store, rig_id, since=at - timedelta(days=FORECAST_SPAN_DAYS), now=at)
            for name, report in reports.items():
                summary[name] = {"limit": report["limit"], "trend": report["trend"],
                                 "forecast": report["forecast"]}
        for p in points:
            summary.setdefault(p.parameter, {"limit": None, "trend": None, "forecast": None}).update(
                unit=p.unit, t=at.isoformat(), estimate=p.estimate,
                interval=[_finite(p.low), _finite(p.high)])
        self.latest[rig_id] = summary

    def _next_batch(self) -> tuple[list, list[threading.Event], bool]:
        """The writes queued within :data:`FLUSH_S` of the first, the flush waiters, and whether to stop."""
        batch: list = []
        waiters: list[threading.Event] = []
        item = self._queue.get()
        deadline = time.monotonic() + FLUSH_S
        while True:
            if item is STOP:
                return batch, waiters, True
            if isinstance(item, threading.Event):
                waiters.append(item)
                return batch, waiters, False
            batch.append(item)
            try:
                item = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return batch, waiters, False

    def _without_refused(self, batch: list) -> list:
        """``batch`` less the writes the database refuses one by one (each then tried alone)."""
        kept = []
        for method, args in batch:
            try:
                with self.store.transaction() as writes:
                    method(writes, *args)
                self.written += 1
            except Exception as error:  # noqa: BLE001 - see _write_forever
                if not _refused(error):
                    kept.append((method, args))
                else:
                    log.error("rig memory: %s for %s refused: %s", method.__name__, args[0], error)
        return kept


def _finite(value: float) -> float | None:
    return value if value == value and abs(value) != float("inf") else None


def _refused(error: Exception) -> bool:
    """Whether ``error`` is about the write itself (bad data, unknown rig), not the database being away."""
    return isinstance(error, HydroFDIError | ValueError | sa.exc.IntegrityError | sa.exc.DataError)


__all__ = ["FLUSH_S", "FORECAST_EVERY_S", "HEALTH_EVERY_S", "RigMemory", "health_points"]
