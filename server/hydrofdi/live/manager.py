"""The set of live streams: start them from sources, look them up, stop them.

Every stream runs one asyncio task, its source's ``run``
(:mod:`hydrofdi.live.sources`); which source a ``HYDROFDI_STREAMS`` spec
means is the table :data:`~hydrofdi.live.sources.SOURCES`. The monitors of
the first ``streams_in_server`` (2) streams run in the server process, and those
of up to ``rigs_in_server`` (8) rigs' own streams (ingest, MQTT) whenever they start; those of
the streams beyond, in ``monitor_processes`` processes of their own
(:mod:`hydrofdi.live.monitor_hosts`), so that many streams use every core.
The heavy ticks of monitors in the server run in one pool of worker threads,
off the event loop (a tick of a monitor elsewhere is awaited on the loop); a
new stream's monitor is built in that pool too.

A source that fails is logged and its stream stopped, with the reason in its
state; a stopped ingest stream is started afresh by its rig's next connection.

The limits (:mod:`hydrofdi.live.limits`) are kept here: streams at once,
the simulated load, and idle ingest streams, removed by a sweeper task.
Live recordings that a crash left unfinished in ``DATA_DIR/live/`` are
recovered (:func:`hydrofdi.io.recover.recover_folder`) before any stream starts.

In the server's event loop::

    manager = StreamManager(settings)
    await manager.start(settings.streams)   # recovery, the configured streams, the sweeper
    stream = await manager.add_simulation("demo", speed=2.0)
    rig = await manager.ingest("rig1", "thesis-rig", 1000)
    await manager.close()

Integrations that publish every stream (the MQTT bridge, Foxglove live) add a
callback to ``on_new_stream``. The manager imports none of them: the MQTT
bridge asks only for what its :class:`~hydrofdi.live.mqtt_bridge.StreamRegistry`
names, which the manager has without deriving from it.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from hydrofdi.config import MAX_SPEED, Settings, StreamSpec
from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.io.recover import recover_folder
from hydrofdi.live.limits import check_load, check_room
from hydrofdi.live.monitor_hosts import MonitorHosts, RemoteRunner, new_stream_monitor
from hydrofdi.live.recorder import Recorder
from hydrofdi.live.runner import LocalRunner, MonitorRunner
from hydrofdi.live.sources import SOURCES, IngestSource, Source, SourceContext, SourceInfo
from hydrofdi.live.sources.ingest import check_same
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.live.stream import (
    DEFAULT_DETECTOR, Stream, stream_id_base,
)
from hydrofdi.runtime import run_in_thread, thread_pool
from hydrofdi.stream_ids import check_stream_id

log = logging.getLogger("hydrofdi.live")
MONITOR_THREADS = 8  # a stream stuck in a heavy batch holds one; the others go on
MAX_SWEEP_S = 5.0  # idle ingest streams are looked for at least this often


class StreamManager:
    """Live streams by id; see the module docstring."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.streams: dict[str, Stream] = {}
        self.sources: dict[str, Source] = {}
        self._tasks: dict[str, asyncio.Task] = {}
        self._played_hz: dict[str, float] = {}  # speed x sample rate of simulated and replayed streams
        self._starting = 0  # streams past the room check whose monitor is being made
        self._starting_hz = 0.0  # the simulated load of those streams
        self._context = SourceContext(settings.scenario_dir)
        self._executor = thread_pool(MONITOR_THREADS, "hydrofdi-monitor")
        self.hosts = MonitorHosts(settings.monitor_processes, settings.streams_in_server,
                                  settings.rigs_in_server)
        self._sweeper: asyncio.Task | None = None
        self.on_new_stream: list[Callable[[Stream], None]] = []  # integrations: attach their listeners
        # Set by the app when it keeps rigs: for a rig's id, how its monitor starts from the
        # rig's stored baseline (None: not commissioned, the stream calibrates itself).
        self.commissioned: Callable[[str], Callable[[Monitor], None] | None] | None = None

    async def start(self, specs: tuple[StreamSpec, ...]) -> None:
        """Recover left-over recordings, start the configured streams (one that cannot start
        is logged and skipped) and the sweeper of idle ingest streams."""
        await self.recover_recordings()
        self._sweeper = asyncio.create_task(self._sweep_idle(), name="idle ingest sweeper")
        for spec in specs:
            try:
                await self.add_spec(spec)
            except HydroFDIError as error:
                log.error("stream %s:%s not started: %s", spec.kind, spec.target, error)

    async def add_spec(self, spec: StreamSpec) -> Stream:
        """Start the stream ``spec`` describes (``sim:demo@2``, ``replay:run.mcap``, ...)."""
        if spec.kind not in SOURCES:
            raise ParameterError("stream kind", spec.kind, f"one of {', '.join(SOURCES)}")
        return await self.add(SOURCES[spec.kind](spec, self._context), speed=spec.speed)

    async def add_simulation(self, scenario_name: str, speed: float = 1.0) -> Stream:
        """Start a looped simulated stream of the named scenario (raises SpecError if unknown)."""
        if not 0 < speed <= MAX_SPEED:
            raise ParameterError("speed", speed, f"a number > 0 and <= {MAX_SPEED:g} (1 = real time)")
        return await self.add_spec(StreamSpec("sim", scenario_name, speed))

    async def add(self, source: Source, speed: float | None = None) -> Stream:
        """Open ``source``, make its stream and start feeding it. ``speed`` (× real time) is
        given for a source that plays stored samples: it counts against the simulated load.

        Raises LimitReached when the server runs ``max_streams`` already or the load would
        exceed ``max_sim_load``.
        """
        check_room(self._taken(), self.settings.max_streams)
        info = await source.open()
        check_room(self._taken(), self.settings.max_streams)  # others may have started meanwhile
        played_hz = 0.0 if speed is None else speed * info.params.sample_rate_hz
        if played_hz:
            check_load(self.played_hz() + self._starting_hz, played_hz, self.settings.max_sim_load)
        # The slot and the load are taken before the next await: streams starting meanwhile count them.
        self._starting += 1
        self._starting_hz += played_hz
        try:
            stream = await self._new_stream(info, urgent=speed is None)
        finally:
            self._starting -= 1
            self._starting_hz -= played_hz
        self._played_hz[stream.id] = played_hz
        self.sources[stream.id] = source
        task = asyncio.create_task(self._run(source, stream), name=f"stream {stream.id}")

        def end_source() -> None:  # the stream stopped itself: its source's task ends too
            task.cancel()

        stream.on_stop = end_source
        self._tasks[stream.id] = task
        return stream

    async def ingest(self, stream_id: str, preset_name: object = None, sample_rate_hz: object = None) -> Stream:
        """The ingest stream ``stream_id``, created on first use with that preset and rate.

        Raises ParameterError for a bad id, an unknown preset or rate, for a
        stream of another source, or for a preset or rate that differs from
        the stream's. A stopped ingest stream is replaced by a fresh one.
        """
        check_stream_id(stream_id)
        stream = self.streams.get(stream_id)
        if stream is not None and stream.stopped and isinstance(self.sources.get(stream_id), IngestSource):
            await self.remove(stream_id)
            stream = None
        if stream is not None:
            if not isinstance(self.sources.get(stream_id), IngestSource):
                raise ParameterError("stream", stream_id, f"an ingest stream (this one is {stream.source})")
            check_same(stream.params, preset_name, sample_rate_hz)
            return stream
        return await self.add(IngestSource(stream_id, preset_name, sample_rate_hz))

    def check_room_for(self, stream_id: str) -> None:
        """A stream ``stream_id`` exists or one more may start (LimitReached otherwise)."""
        if stream_id not in self.streams:
            check_room(self._taken(), self.settings.max_streams)

    def _taken(self) -> int:
        """Streams that count against ``max_streams``: those listed and those being made."""
        return len(self.streams) + self._starting

    def played_hz(self) -> float:
        """Samples a second that the running simulated and replayed streams play together."""
        return sum(hz for sid, hz in self._played_hz.items()
                   if not self.streams[sid].stopped and not self._tasks[sid].done())

    async def remove(self, stream_id: str) -> None:
        """Stop stream ``stream_id`` (KeyError if unknown)."""
        stream = self.streams.pop(stream_id)
        self.sources.pop(stream_id, None)
        self._played_hz.pop(stream_id, None)
        task = self._tasks.pop(stream_id)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await stream.close()

    async def close(self) -> None:
        """Stop the sweeper, every stream, then the monitor threads."""
        if self._sweeper is not None:
            self._sweeper.cancel()
            await asyncio.gather(self._sweeper, return_exceptions=True)
        for stream_id in list(self.streams):
            await self.remove(stream_id)
        self._executor.shutdown(wait=False, cancel_futures=True)
        await run_in_thread(self.hosts.close)

    async def recover_recordings(self) -> None:
        """Recover the unfinished live recordings of ``DATA_DIR/live/`` (a crash left them), logged."""
        folder = self.settings.data_dir / "live"
        try:
            reports = await run_in_thread(recover_folder, folder)
        except Exception as error:  # noqa: BLE001 - a recovery problem must not stop the server
            log.error("recovering the live recordings in %s failed", folder, exc_info=error)
            return
        for report in reports:
            log.warning("left-over live recording: %s", report.text().replace("\n", "; "))

    async def remove_idle(self) -> list[str]:
        """Remove every ingest stream without a sample for ``ingest_idle_s``; their ids."""
        limit = self.settings.ingest_idle_s
        idle = [sid for sid, stream in self.streams.items()
                if isinstance(self.sources.get(sid), IngestSource) and stream.idle_s() > limit]
        for stream_id in idle:
            stream = self.streams.get(stream_id)
            if stream is None:
                continue
            log.warning("ingest stream %s removed: no samples for %g s (HYDROFDI_INGEST_IDLE_S)",
                        stream_id, limit)
            stream.stop(f"removed: no samples for {limit:g} s (HYDROFDI_INGEST_IDLE_S); "
                        "the rig's next message starts it afresh")
            await self.remove(stream_id)
        return idle

    async def _sweep_idle(self) -> None:
        period = min(MAX_SWEEP_S, self.settings.ingest_idle_s / 4)
        while True:
            await asyncio.sleep(period)
            try:
                await self.remove_idle()
            except Exception as error:  # noqa: BLE001 - the sweeper must outlive a bad stream
                log.error("removing idle ingest streams failed", exc_info=error)

    # ---------------------------------------------------------------- helpers
    async def _new_stream(self, info: SourceInfo, urgent: bool) -> Stream:
        """The stream of ``info``; ``urgent`` for a rig's own samples (not played by a source
        here): in a monitor process its ticks go before those of played streams."""
        start_from_baseline = None
        if urgent and info.exact_id and self.commissioned is not None:  # a rig's own samples
            start_from_baseline = await run_in_thread(self.commissioned, info.id_base, executor=self._executor)

        def make_runner(detector: str, options: dict | None) -> MonitorRunner:
            # A commissioned rig's monitor stays here: its baseline is applied to it in place.
            host = None if start_from_baseline else self.hosts.host_for(
                len(self.streams), self._rigs_in_server() if urgent else None)
            if host is not None:
                return self.hosts.new_monitor(host, info.params, detector, options, info.initial_estimate,
                                              info.healthy, urgent)
            monitor = new_stream_monitor(info.params, detector, options, info.initial_estimate, info.healthy)
            if start_from_baseline is not None:
                try:
                    start_from_baseline(monitor)
                except HydroFDIError as error:  # a baseline that does not fit: the rig's error
                    raise ParameterError("stream", info.id_base, str(error)) from None
            return LocalRunner(monitor, self._executor)

        # Built in a worker thread: a thesis scenario's calibration, or the start of a monitor
        # process, takes a while. The id is chosen afterwards, when no await can come between.
        runner = await run_in_thread(make_runner, DEFAULT_DETECTOR, None, executor=self._executor)
        if info.exact_id:
            stream_id = check_stream_id(info.id_base)
            if stream_id in self.streams:
                await runner.close()
                raise ParameterError("stream", stream_id, "an id no other stream has (it started meanwhile)")
        else:
            base = stream_id_base(info.id_base)
            stream_id, n = base, 1
            while stream_id in self.streams:
                n += 1
                stream_id = f"{base}-{n}"
        recorder = None
        if self.settings.record:
            recorder = Recorder.in_folder(self.settings.data_dir / "live", stream_id, info.params, info.label)
        stream = Stream(stream_id, info.label, make_runner, recorder, executor=self._executor, runner=runner)
        stream.calibration_note = info.calibration_note
        self.streams[stream_id] = stream
        for hook in self.on_new_stream:
            hook(stream)
        return stream

    def _rigs_in_server(self) -> int:
        """Rigs' own streams (not played here) whose monitors run in the server process."""
        return sum(1 for stream_id, hz in self._played_hz.items()
                   if not hz and stream_id in self.streams
                   and not isinstance(self.streams[stream_id].runner, RemoteRunner))

    async def _run(self, source: Source, stream: Stream) -> None:
        try:
            await source.run(stream)
        except asyncio.CancelledError:
            raise
        except Exception as error:  # noqa: BLE001 - a failing source stops its stream, visibly
            log.error("stream %s: its source failed", stream.id, exc_info=error)
            stream.stop(f"the source {stream.source} failed ({type(error).__name__}: {error}); the stream stopped")
