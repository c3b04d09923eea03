"""The set of live streams: start them from specs, look them up, stop them.

Every stream runs one asyncio task (its source, or for ingest its flusher).
Simulations are computed once per scenario in a thread and shared by every
stream of that scenario.
"""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

import numpy as np

from hydrofdi.io.recording_metadata import params_for
from hydrofdi.config import Settings, StreamSpec
from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.io import open_recording
from hydrofdi.live import sources
from hydrofdi.live.stream import Recorder, Stream
from hydrofdi.model.params import Params, preset
from hydrofdi.model.scenarios import load_scenario
from hydrofdi.observe.observer import plant_initial_estimate
from hydrofdi.monitor.monitor import Monitor

log = logging.getLogger("hydrofdi.live")


class StreamManager:
    """Live streams by id; see the module docstring."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.streams: dict[str, Stream] = {}
        self._tasks: dict[str, asyncio.Task] = {}
        self._simulations: dict[str, dict[str, np.ndarray]] = {}

    async def start(self, specs: tuple[StreamSpec, ...]) -> None:
        """Start the configured streams; one that cannot start is logged and skipped."""
        for spec in specs:
            try:
                if spec.kind == "sim":
                    await self.add_simulation(spec.target, spec.speed)
                else:
                    await self.add_replay(spec.target, spec.speed, spec.loop)
            except HydroFDIError as error:
                log.error("stream %s:%s not started: %s", spec.kind, spec.target, error)

    async def add_simulation(self, scenario_name: str, speed: float = 1.0) -> Stream:
        """Start a looped simulated stream of the named scenario (raises SpecError if unknown)."""
        if not speed > 0:
            raise ParameterError("speed", speed, "a number > 0 (1 = real time)")
        scenario = load_scenario(scenario_name)
        if scenario.name not in self._simulations:
            self._simulations[scenario.name] = await asyncio.to_thread(sources.simulate_scenario, scenario)
        start = plant_initial_estimate(scenario.params) if scenario.observer_start == "plant" else None
        stream = self._new_stream(scenario.name, f"simulator:{scenario.name}",
                                  Monitor(scenario.params, initial_estimate=start))
        player = sources.Player(stream, speed)
        self._run(stream, sources.play_simulation(player, self._simulations[scenario.name]))
        return stream

    async def add_replay(self, path: str, speed: float = 1.0, loop: bool = True) -> Stream:
        """Start a replay of an MCAP recording (raises RecordingError if it cannot be read)."""
        recording = await asyncio.to_thread(open_recording, path)
        warnings: list[str] = []
        params = params_for(recording.metadata, None, warnings)
        for warning in recording.warnings + warnings:
            log.warning("replay %s: %s", path, warning)
        start = plant_initial_estimate(params) if recording.metadata.get("observer_start") == "plant" else None
        stream = self._new_stream(Path(path).stem, f"replay:{Path(path).name}",
                                  Monitor(params, initial_estimate=start))
        self._run(stream, sources.play_recording(sources.Player(stream, speed), recording, loop))
        return stream

    def ingest(self, stream_id: str, preset_name: str | None = None,
               sample_rate_hz: float | None = None) -> Stream:
        """The ingest stream ``stream_id``, created on first use with that preset and rate.

        Raises ParameterError for an unknown preset or rate, for a stream of
        another source, or for a preset or rate that differs from the stream's.
        """
        stream = self.streams.get(stream_id)
        if stream is not None:
            if stream.source != "ingest":
                raise ParameterError("stream", stream_id, f"an ingest stream (this one is {stream.source})")
            _check_same(stream.params, preset_name, sample_rate_hz)
            return stream
        params = preset(preset_name or "thesis-sim")
        if sample_rate_hz is not None:
            params = params.replace(sample_rate_hz=_rate(sample_rate_hz))
        stream = self._new_stream(stream_id, "ingest", Monitor(params), unique=False)
        self._run(stream, sources.flush_every(stream))
        return stream

    async def remove(self, stream_id: str) -> None:
        """Stop stream ``stream_id`` (KeyError if unknown)."""
        stream = self.streams.pop(stream_id)
        task = self._tasks.pop(stream_id)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        stream.close()

    async def close(self) -> None:
        """Stop every stream."""
        for stream_id in list(self.streams):
            await self.remove(stream_id)

    # ---------------------------------------------------------------- helpers
    def _new_stream(self, base: str, source: str, monitor: Monitor, unique: bool = True) -> Stream:
        stream_id, n = base, 1
        while unique and stream_id in self.streams:
            n += 1
            stream_id = f"{base}-{n}"
        recorder = None
        if self.settings.record:
            folder = self.settings.data_dir / "live"
            folder.mkdir(parents=True, exist_ok=True)
            stamp = time.strftime("%Y%m%dT%H%M%S")
            recorder = Recorder(str(folder / f"{stream_id}-{stamp}.mcap"), monitor.params, source)
        stream = Stream(stream_id, source, monitor, recorder)
        self.streams[stream_id] = stream
        return stream

    def _run(self, stream: Stream, work) -> None:
        task = asyncio.create_task(work, name=f"stream {stream.id}")
        task.add_done_callback(lambda t: _report(stream.id, t))
        self._tasks[stream.id] = task


def _report(stream_id: str, task: asyncio.Task) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("stream %s stopped: %s", stream_id, task.exception(), exc_info=task.exception())


def _rate(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1e5:
        raise ParameterError("sample_rate_hz", value, "a number of Hz, 0 < rate <= 100000")
    return float(value)


def _check_same(params: Params, preset_name: str | None, sample_rate_hz: float | None) -> None:
    if preset_name is not None and preset_name != params.name:
        raise ParameterError("preset", preset_name, f"{params.name}, the preset this stream was started with")
    if sample_rate_hz is not None and _rate(sample_rate_hz) != params.sample_rate_hz:
        raise ParameterError("sample_rate_hz", sample_rate_hz,
                             f"{params.sample_rate_hz:g}, the rate this stream was started with")
