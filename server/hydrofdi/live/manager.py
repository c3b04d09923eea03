"""The set of live streams: start them from sources, look them up, stop them.

Every stream runs one asyncio task, its source's ``run``
(:mod:`hydrofdi.live.sources`); which source a ``HYDROFDI_STREAMS`` spec
means is the table :data:`~hydrofdi.live.sources.SOURCES`. The monitors of
all streams run in one pool of worker threads, off the event loop.

A source that fails is logged and its stream stopped, with the reason in its
state; a stopped ingest stream is started afresh by its rig's next connection.
"""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor

from hydrofdi.config import Settings, StreamSpec
from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.live.recorder import Recorder
from hydrofdi.live.sources import SOURCES, IngestSource, Source, SourceContext, SourceInfo
from hydrofdi.live.sources.ingest import check_same
from hydrofdi.live.stream import Stream, check_stream_id, stream_id_base
from hydrofdi.monitor.monitor import Monitor

log = logging.getLogger("hydrofdi.live")
MONITOR_THREADS = 8  # a stream stuck in a heavy batch holds one; the others go on


class StreamManager:
    """Live streams by id; see the module docstring."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.streams: dict[str, Stream] = {}
        self.sources: dict[str, Source] = {}
        self._tasks: dict[str, asyncio.Task] = {}
        self._context = SourceContext()
        self._executor = ThreadPoolExecutor(MONITOR_THREADS, thread_name_prefix="hydrofdi-monitor")

    async def start(self, specs: tuple[StreamSpec, ...]) -> None:
        """Start the configured streams; one that cannot start is logged and skipped."""
        for spec in specs:
            try:
                await self.add_spec(spec)
            except HydroFDIError as error:
                log.error("stream %s:%s not started: %s", spec.kind, spec.target, error)

    async def add_spec(self, spec: StreamSpec) -> Stream:
        """Start the stream ``spec`` describes (``sim:demo@2``, ``replay:run.mcap``, ...)."""
        if spec.kind not in SOURCES:
            raise ParameterError("stream kind", spec.kind, f"one of {', '.join(SOURCES)}")
        return await self.add(SOURCES[spec.kind](spec, self._context))

    async def add_simulation(self, scenario_name: str, speed: float = 1.0) -> Stream:
        """Start a looped simulated stream of the named scenario (raises SpecError if unknown)."""
        if not speed > 0:
            raise ParameterError("speed", speed, "a number > 0 (1 = real time)")
        return await self.add_spec(StreamSpec("sim", scenario_name, speed))

    async def add(self, source: Source) -> Stream:
        """Open ``source``, make its stream and start feeding it."""
        info = await source.open()
        stream = self._new_stream(info)
        self.sources[stream.id] = source
        task = asyncio.create_task(self._run(source, stream), name=f"stream {stream.id}")
        stream.on_stop = task.cancel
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

    async def remove(self, stream_id: str) -> None:
        """Stop stream ``stream_id`` (KeyError if unknown)."""
        stream = self.streams.pop(stream_id)
        self.sources.pop(stream_id, None)
        task = self._tasks.pop(stream_id)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await stream.close()

    async def close(self) -> None:
        """Stop every stream, then the monitor threads."""
        for stream_id in list(self.streams):
            await self.remove(stream_id)
        self._executor.shutdown(wait=False, cancel_futures=True)

    # ---------------------------------------------------------------- helpers
    def _new_stream(self, info: SourceInfo) -> Stream:
        if info.exact_id:
            stream_id = check_stream_id(info.id_base)
        else:
            base = stream_id_base(info.id_base)
            stream_id, n = base, 1
            while stream_id in self.streams:
                n += 1
                stream_id = f"{base}-{n}"

        def make_monitor(detector: str, options: dict | None) -> Monitor:
            return Monitor(info.params, detector, options, initial_estimate=info.initial_estimate)

        recorder = None
        if self.settings.record:
            recorder = Recorder.in_folder(self.settings.data_dir / "live", stream_id, info.params, info.label)
        stream = Stream(stream_id, info.label, make_monitor, recorder, executor=self._executor)
        self.streams[stream_id] = stream
        return stream

    async def _run(self, source: Source, stream: Stream) -> None:
        try:
            await source.run(stream)
        except asyncio.CancelledError:
            raise
        except Exception as error:  # noqa: BLE001 - a failing source stops its stream, visibly
            log.error("stream %s: its source failed", stream.id, exc_info=error)
            stream.stop(f"the source {stream.source} failed ({type(error).__name__}: {error}); the stream stopped")
