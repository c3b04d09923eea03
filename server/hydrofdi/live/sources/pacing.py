"""Pacing by the wall clock, shared by every source that plays stored samples.

A :class:`Player` hands a stream the samples that are due (``speed`` × real
time) once a frame tick (:data:`TICK_S`). Looping shifts ``t`` by the loop's
length each pass (:attr:`Player.offset_s`), so ``t`` keeps increasing and the
monitor keeps running across the seam. A loop no longer than what a stream
calibrates on has a line for the banner (:func:`loop_note`).
"""

from __future__ import annotations

import asyncio
import inspect
import time
from typing import TYPE_CHECKING

import numpy as np

from hydrofdi.monitor.monitor import Monitor

if TYPE_CHECKING:
    from hydrofdi.live.stream import Stream

TICK_S = 0.04  # 25 frames a second
MAX_TICK_S = 0.25
STREAMS_AT_BASE_TICK = 10
MAX_CATCH_UP_S = 1.0  # at most this much stream time per tick when behind

_DEFAULTS = inspect.signature(Monitor).parameters
# A stream's start-up skip and its calibration window after it, s: what it learns "healthy" from.
CALIBRATION_SPAN_S = _DEFAULTS["startup_s"].default + _DEFAULTS["calibration_s"].default

_playing = 0  # players feeding a stream now, in this process


def tick_s(playing: int) -> float:
    """The wait between feeds when ``playing`` streams play stored samples: ``TICK_S`` for up
    to ``STREAMS_AT_BASE_TICK`` of them, longer in proportion beyond, at most ``MAX_TICK_S``.

    A monitor call costs about 0.9 ms of CPU whatever its size, plus about 4 µs a sample
    (in-process, steady state: 24 ms per stream-second fed 40 samples a call, 9 ms fed 250,
    4.6 ms fed 1000), so 100 streams fed 25 times a second would need 2.4 s of CPU a second;
    fed 4 times a second, 0.9 s. Rigs pushing their own samples (ingest, MQTT) are not
    paced here and keep their latency.

    >>> tick_s(1), tick_s(30), tick_s(100)
    (0.04, 0.12, 0.25)
    """
    return round(min(MAX_TICK_S, TICK_S * max(1.0, playing / STREAMS_AT_BASE_TICK)), 6)


def loop_note(what: str, loop_s: float) -> str:
    """The banner's line for a stream that calibrates on its own start when ``what`` (a
    recording, a scenario) loops every ``loop_s``, no longer than :data:`CALIBRATION_SPAN_S`
    ("" for a longer loop): the calibration then sees the whole loop."""
    if loop_s > CALIBRATION_SPAN_S:
        return ""
    return (f"{what} loops every {loop_s:g} s, not longer than the {CALIBRATION_SPAN_S:g} s this stream "
            "calibrates on: the calibration saw the whole loop, so whatever it holds (a fault too) "
            "counts as healthy")


def loop_period_s(t: np.ndarray, sample_rate_hz: float) -> float:
    """How far ``t`` is shifted per loop: the run's span plus one sample period."""
    return float(t[-1] - t[0]) + 1.0 / sample_rate_hz


class Player:
    """Feeds blocks of samples to a stream when the wall clock says they are due."""

    def __init__(self, stream: Stream, speed: float = 1.0) -> None:
        self.stream = stream
        self.speed = speed
        self.offset_s = 0.0  # added to t: grows by one loop period per pass
        self._origin: tuple[float, float] | None = None  # (first t, wall clock then)
        self._max_per_tick = max(1, int(MAX_CATCH_UP_S * stream.params.sample_rate_hz))

    def _due(self) -> float:
        assert self._origin is not None
        t0, wall0 = self._origin
        return t0 + (time.monotonic() - wall0) * self.speed

    async def play(self, block: dict[str, np.ndarray]) -> None:
        """Feed ``block`` (parallel arrays, ``t`` increasing) in real time; returns when all is fed."""
        global _playing
        t = block["t"] + self.offset_s
        if not len(t):
            return
        if self._origin is None:
            self._origin = (float(t[0]), time.monotonic())
        i = 0
        _playing += 1
        try:
            while i < len(t):
                j = min(int(np.searchsorted(t, self._due(), side="right")), i + self._max_per_tick)
                if j > i:
                    batch = {k: v[i:j] for k, v in block.items()}
                    batch["t"] = t[i:j]
                    await self.stream.accept(batch)
                    await self.stream.tick()
                    i = j
                if i < len(t):
                    await asyncio.sleep(tick_s(_playing))
        finally:
            _playing -= 1

    async def loop_done(self, period_s: float, from_rest: bool = False) -> None:
        """One pass is over: shift ``t`` by ``period_s`` and restart the observer
        (the plant or recording starts over, which is not a fault; ``from_rest``: from
        the state it started from, see ``Stream.restart_observer``)."""
        self.offset_s += period_s
        await self.stream.restart_observer(from_rest)
