"""A stream outlives its monitor, never piles up samples, and keeps the event loop free."""

from __future__ import annotations

import asyncio
import logging
import threading
import time

import numpy as np
import pytest

from hydrofdi.errors import ParameterError
from hydrofdi.live import runner as runner_module
from hydrofdi.live.runner import LocalRunner
from hydrofdi.live.stream import MAX_FAILURES_IN_A_ROW, Stream, stream_id_base
from hydrofdi.stream_ids import check_stream_id
from hydrofdi.model.params import preset
from hydrofdi.monitor.monitor import Monitor
from live_support import ListViewer, batch

PARAMS = preset("thesis-rig")


class FailingMonitor(Monitor):
    """Raises while processing any sample with t in ``bad`` (a half-open interval)."""

    def __init__(self, bad: tuple[float, float], *args, **kwargs) -> None:
        self.bad = bad
        super().__init__(*args, **kwargs)

    def process_accepted(self, kept, counts=None):
        t = kept["t"]
        if np.any((t >= self.bad[0]) & (t < self.bad[1])):
            raise OverflowError("math range error")
        return super().process_accepted(kept, counts)


class SlowMonitor(Monitor):
    """Takes ``delay_s`` per batch, without the GIL (like the nogil observer kernel)."""

    delay_s = 1.0

    def process_accepted(self, kept, counts=None):
        time.sleep(self.delay_s)
        return super().process_accepted(kept, counts)


def test_monitor_failure_restarts_the_stream_visibly(caplog: pytest.LogCaptureFixture) -> None:
    built: list[tuple[str, dict | None]] = []

    def make(detector: str, options: dict | None) -> LocalRunner:
        built.append((detector, options))
        return LocalRunner(FailingMonitor((1.0, 2.0), PARAMS, detector, options))

    stream, viewer = Stream("rig", "ingest", make), ListViewer()
    stream.viewers.add(viewer)

    async def run() -> None:
        await stream.set_detector("cusum", {"shift": 0.5})
        await stream.accept(batch(0.0, 20))
        await stream.tick()
        await stream.accept(batch(1.0, 20))  # the monitor raises on these
        await stream.tick()
        await stream.accept(batch(3.0, 20))
        await stream.tick()

    with caplog.at_level(logging.ERROR, "hydrofdi.live"):
        asyncio.run(run())
    assert any("monitor failed" in r.getMessage() and r.exc_info for r in caplog.records), "logged with traceback"
    state = stream.state()
    assert "OverflowError: math range error" in state["error"] and "restarted" in state["error"]
    assert "t = 1 to 1.095 s" in state["error"]
    assert state["state"] == "calibrating" and state["samples"] == 20, "a fresh monitor, fed on"
    assert built[-1][0] == "cusum" and built[-1][1]["shift"] == 0.5, "the same detector"
    assert stream.info()["error"] == state["error"] and not stream.stopped
    types = [m["type"] for m in viewer.messages]
    assert types == ["frame", "error", "frame"], types
    assert viewer.messages[1]["detail"] == state["error"]
    assert viewer.messages[2]["t"][0] == pytest.approx(3.0) and viewer.messages[2]["state"]["error"]
    assert not stream._accepted, "the failed batch is discarded, not kept"


def test_repeated_failures_stop_the_stream() -> None:
    stream = Stream("rig", "ingest", lambda d, o: LocalRunner(FailingMonitor((0.0, 1e9), PARAMS, d, o)))
    stopped: list[bool] = []
    stream.on_stop = lambda: stopped.append(True)

    async def run() -> list:
        for k in range(MAX_FAILURES_IN_A_ROW):
            await stream.accept(batch(float(k), 10))
            await stream.tick()
        return [await stream.accept(batch(10.0, 10))]

    (refused,) = asyncio.run(run())
    assert stream.stopped and stopped == [True]
    assert stream.state()["state"] == "stopped" and "the stream stopped" in stream.state()["error"]
    assert refused.accepted == 0 and "has stopped" in refused.error


def test_accepted_samples_are_bounded() -> None:
    stream = Stream("rig", "ingest", lambda d, o: LocalRunner(Monitor(PARAMS, d, o)), max_pending_s=0.0)
    n = 0

    async def run() -> list:
        nonlocal n
        outcomes = []
        for k in range(8):  # 2000 samples each; the bound is 10 000 samples
            outcomes.append(await stream.accept(batch(k * 10.0, 2000)))
        n = stream._pending
        await stream.tick()
        outcomes.append(await stream.accept(batch(100.0, 10)))
        return outcomes

    outcomes = asyncio.run(run())
    assert [o.accepted for o in outcomes] == [2000] * 5 + [0, 0, 0] + [10]
    assert "is behind" in outcomes[5].error and n == 10_000


def test_processing_leaves_the_event_loop_free() -> None:
    stream = Stream("rig", "ingest", lambda d, o: LocalRunner(SlowMonitor(PARAMS, d, o)))

    async def run() -> tuple[float, float, float, int]:
        await stream.accept({"t": [0.0, 100000.0], "u": [0.3, 0.3], "x": [0.05, 0.05]})  # a jump in t
        tick = asyncio.create_task(stream.tick())
        await asyncio.sleep(0.1)  # the tick is in its worker thread now
        start = time.monotonic()
        lags = []
        for _ in range(5):
            before = time.monotonic()
            await asyncio.sleep(0.01)
            lags.append(time.monotonic() - before - 0.01)
        state = stream.state()  # busy: the last state, at once
        state_s = time.monotonic() - start
        accepted = await stream.accept(batch(100001.0, 10))  # beside the tick, at once
        await tick
        assert state["samples"] == 0, "the last state taken, while the monitor is busy"
        return max(lags), state_s, time.monotonic() - start, accepted.accepted

    max_lag, state_s, total_s, accepted = asyncio.run(run())
    assert max_lag < 0.1 and state_s < 0.2, (max_lag, state_s)
    assert 0.5 < total_s < 2.0 and accepted == 10
    assert stream.state()["samples"] == 12


def test_usual_ticks_stay_on_the_loop_and_heavy_ones_do_not(monkeypatch: pytest.MonkeyPatch) -> None:
    """Which ticks go to a worker thread: many samples, a jump in t, or a slow last tick."""
    monkeypatch.setattr(runner_module, "INLINE_MAX_COST_S", 0.05)  # a loaded test machine is slow
    Monitor(PARAMS).process(batch(0.0, 10))  # compiled kernels loaded before timing
    threads: list[str] = []

    class Watching(Monitor):
        delay_s = 0.0

        def process_accepted(self, kept, counts=None):
            threads.append(threading.current_thread().name)
            time.sleep(self.delay_s)
            return super().process_accepted(kept, counts)

    stream = Stream("rig", "ingest", lambda d, o: LocalRunner(Watching(PARAMS, d, o)))

    async def run() -> None:
        for t0, n in ((0.0, 10), (0.05, 10), (0.1, 3000), (17.0, 10)):  # 3000 samples; a 1.9 s jump
            await stream.accept(batch(t0, n))
            await stream.tick()
        stream.runner.monitor.delay_s = 0.1
        for t0 in (18.0, 18.05, 18.1):  # the first quick, then each after a slow one
            await stream.accept(batch(t0, 10))
            await stream.tick()

    asyncio.run(run())
    loop = threading.main_thread().name
    assert [name == loop for name in threads] == [True, True, False, False, True, False, False], threads


def test_stream_ids() -> None:
    for good in ("rig1", "a.b-c_D", "x" * 64):
        assert check_stream_id(good) == good
    for bad in ("", "a\x00b", "a%00b", "x" * 65, "a/b", "..\\x", "é", 7, None):
        with pytest.raises(ParameterError, match="1 to 64 characters"):
            check_stream_id(bad)
    assert stream_id_base("my run (2)") == "my_run__2_" and len(stream_id_base("y" * 300)) == 56
    assert stream_id_base("") == "stream"
