"""How late the server's event loop runs what is due: ``hydrofdi_event_loop_lag_seconds``.

Every stream's tick, every viewer's frame and every ingest ack runs on one
event loop, so a loop that runs late delays them all: a rig's ingest→viewer
latency is its tick period plus the loop's lag. :class:`LoopLag` is a task
that asks to wake every :data:`PERIOD_S` and counts how much later than asked
it woke, in the buckets of :data:`BUCKETS_S` (a Prometheus histogram, read by
``/metrics`` and by ``bench/bench_streams.py``). It costs about 10 µs a wake-up,
100 a second.
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib

PERIOD_S = 0.01
BUCKETS_S = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)  # upper bounds


class LoopLag:
    """Counts of the loop's lateness per bucket (``counts[i]``: at most ``BUCKETS_S[i]``, the
    last one beyond them all), their sum and the worst, since :meth:`start`."""

    def __init__(self) -> None:
        self.counts = [0] * (len(BUCKETS_S) + 1)
        self.sum_s = 0.0
        self.max_s = 0.0
        self._task: asyncio.Task | None = None

    def start(self) -> None:
        """Start counting on the running loop."""
        self._task = asyncio.get_running_loop().create_task(self._watch(), name="hydrofdi-loop-lag")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    def add(self, lag_s: float) -> None:
        """Count one wake-up ``lag_s`` late."""
        lag_s = max(0.0, lag_s)
        self.counts[bisect.bisect_left(BUCKETS_S, lag_s)] += 1
        self.sum_s += lag_s
        self.max_s = max(self.max_s, lag_s)

    def cumulative(self) -> list[tuple[str, int]]:
        """Prometheus buckets: (upper bound as text, wake-ups at most that late), ``+Inf`` last."""
        total, out = 0, []
        for bound, count in zip((*map(repr, BUCKETS_S), "+Inf"), self.counts):
            total += count
            out.append((bound, total))
        return out

    async def _watch(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            due = loop.time() + PERIOD_S
            await asyncio.sleep(PERIOD_S)
            self.add(loop.time() - due)


__all__ = ["BUCKETS_S", "PERIOD_S", "LoopLag"]
