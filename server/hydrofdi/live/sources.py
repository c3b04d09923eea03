"""Live sources paced by the wall clock: a looped simulation and an MCAP replay.

Both hand a :class:`~hydrofdi.live.stream.Stream` the samples that are due
(``speed`` × real time) about 25 times a second. Looping shifts ``t`` by the
loop's length each pass, so ``t`` keeps increasing and the monitor keeps
running across the seam. Ingest streams are pushed by their socket instead
and flushed by :func:`flush_every`.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np

from hydrofdi.io import Recording
from hydrofdi.live.stream import Stream
from hydrofdi.model.scenarios import Scenario
from hydrofdi.model.simulate import simulate

TICK_S = 0.04  # 25 frames a second
MAX_CATCH_UP_S = 1.0  # at most this much stream time per tick when behind
REPLAY_BATCH = 4096


def simulate_scenario(scenario: Scenario) -> dict[str, np.ndarray]:
    """The recorded channels of one run of ``scenario`` (blocking; run it in a thread)."""
    sc = scenario
    return simulate(sc.params, sc.command, sc.faults, sc.duration_s, noise=sc.noise, seed=sc.seed).samples()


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
        t = block["t"] + self.offset_s
        if not len(t):
            return
        if self._origin is None:
            self._origin = (float(t[0]), time.monotonic())
        i = 0
        while i < len(t):
            j = min(int(np.searchsorted(t, self._due(), side="right")), i + self._max_per_tick)
            if j > i:
                batch = {k: v[i:j] for k, v in block.items()}
                batch["t"] = t[i:j]
                self.stream.feed(batch)
                self.stream.flush()
                i = j
            if i < len(t):
                await asyncio.sleep(TICK_S)


async def play_simulation(player: Player, samples: dict[str, np.ndarray]) -> None:
    """Loop one simulated run forever."""
    period = loop_period_s(samples["t"], player.stream.params.sample_rate_hz)
    while True:
        await player.play(samples)
        player.offset_s += period
        player.stream.monitor.restart_observer()  # the plant starts over: not a fault


async def play_recording(player: Player, recording: Recording, loop: bool) -> None:
    """Replay ``recording`` batch by batch (decoded in a thread), looped when ``loop``."""
    rate = player.stream.params.sample_rate_hz
    while True:
        batches = recording.iter_batches(REPLAY_BATCH)
        first = last = None
        while (batch := await asyncio.to_thread(next, batches, None)) is not None:
            if len(batch["t"]):
                first = batch["t"][0] if first is None else first
                last = batch["t"][-1]
                await player.play(batch)
        if not loop or first is None:
            return
        player.offset_s += float(last - first) + 1.0 / rate
        player.stream.monitor.restart_observer()  # the recording starts over: not a fault


async def flush_every(stream: Stream, period_s: float = TICK_S) -> None:
    """Flush a pushed (ingest) stream at the frame rate."""
    while True:
        await asyncio.sleep(period_s)
        stream.flush()
