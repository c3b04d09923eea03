"""The event loop's lateness (``api/loop_lag.py``): its buckets, and a real loop held up."""

from __future__ import annotations

import asyncio
import time

from hydrofdi.api.loop_lag import BUCKETS_S, PERIOD_S, LoopLag


def test_each_lateness_is_counted_in_the_first_bucket_that_holds_it() -> None:
    lag = LoopLag()
    for lag_s in (0.0, -0.001, 0.001, 0.0011, 0.05, 4.9, 7.0):  # a wake-up a hair early counts as on time
        lag.add(lag_s)
    cumulative = dict(lag.cumulative())
    assert list(cumulative) == [*map(repr, BUCKETS_S), "+Inf"]
    assert cumulative["0.001"] == 3  # 0, early, and exactly 1 ms (Prometheus's le is "at most")
    assert cumulative["0.002"] == 4 and cumulative["0.02"] == 4
    assert cumulative["0.05"] == 5 and cumulative["2.0"] == 5
    assert cumulative["5.0"] == 6 and cumulative["+Inf"] == 7
    assert abs(lag.sum_s - (0.001 + 0.0011 + 0.05 + 4.9 + 7.0)) < 1e-12 and lag.max_s == 7.0


def test_a_callback_that_holds_the_loop_shows_as_one_late_wake_up() -> None:
    hold_s = 0.08

    async def run() -> LoopLag:
        lag = LoopLag()
        lag.start()
        await asyncio.sleep(5 * PERIOD_S)
        time.sleep(hold_s)  # what a slow callback does to everything else on the loop
        await asyncio.sleep(5 * PERIOD_S)
        await lag.stop()
        return lag

    lag = asyncio.run(run())
    cumulative = dict(lag.cumulative())
    late = cumulative["+Inf"] - cumulative["0.05"]
    assert late >= 1 and lag.max_s >= hold_s - PERIOD_S
    assert cumulative["+Inf"] >= 5  # it kept waking up before and after
