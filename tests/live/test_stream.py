"""A live stream in-process: validated once, processed per tick, recorded, sent to viewers."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import orjson
import pytest

from hydrofdi.live.runner import LocalRunner
from hydrofdi.live.stream import Stream
from hydrofdi.model.params import preset
from hydrofdi.monitor.frame import FRAME_KEYS
from hydrofdi.monitor.monitor import Monitor

PARAMS = preset("thesis-rig")


class CountingMonitor(Monitor):
    """A real monitor that counts how often each stage runs."""

    calls: dict[str, int]

    def __init__(self, *args, **kwargs) -> None:
        self.calls = {"accept": 0, "process": 0, "process_accepted": 0}
        super().__init__(*args, **kwargs)

    def accept(self, batch):
        self.calls["accept"] += 1
        return super().accept(batch)

    def process(self, batch):
        self.calls["process"] += 1
        return super().process(batch)

    def process_accepted(self, kept, counts=None):
        self.calls["process_accepted"] += 1
        return super().process_accepted(kept, counts)


class ListRecorder:
    path = "memory"

    def __init__(self) -> None:
        self.batches: list[dict[str, np.ndarray]] = []
        self.closed = False

    def write(self, samples, frame=None, clock_base_ns=None):
        self.batches.append({k: v.copy() for k, v in samples.items()})

    def close(self):
        self.closed = True


class ListViewer:
    def __init__(self) -> None:
        self.messages: list[dict] = []
        self.ended = False

    def offer(self, text: str, droppable: bool = True) -> None:
        self.messages.append(orjson.loads(text))

    def end(self) -> None:
        self.ended = True


def _stream(recorder=None) -> Stream:
    return Stream("rig", "ingest", lambda det, opts: LocalRunner(CountingMonitor(PARAMS, det, opts)), recorder)


def _batch(t0: float, n: int, dt: float = 0.005) -> dict:
    t = t0 + dt * np.arange(n)
    return {"t": t.tolist(), "u": [0.1] * n, "x": (0.3 + 1e-4 * np.arange(n)).tolist()}


def test_validated_once_processed_per_tick_and_recorded() -> None:
    recorder, viewer = ListRecorder(), ListViewer()
    stream = _stream(recorder)
    stream.viewers.add(viewer)

    async def run() -> list:
        outcomes = [await stream.accept(_batch(0.0, 10))]
        bad = _batch(0.05, 5)
        bad["t"][1] = 0.01  # not increasing: dropped
        outcomes.append(await stream.accept(bad))
        await stream.tick()
        await stream.tick()  # nothing new: nothing sent
        await stream.close()
        return outcomes

    first, second = asyncio.run(run())
    assert (first.accepted, second.accepted) == (10, 4)
    assert second.dropped["non_increasing_t"] == 1
    monitor = stream.runner.monitor
    assert monitor.calls == {"accept": 2, "process": 0, "process_accepted": 1}, "each batch validated once"
    recorded = np.concatenate([b["t"] for b in recorder.batches])
    frames = [m for m in viewer.messages if m["type"] == "frame"]
    assert len(frames) == 1 and frames[0]["t"] == pytest.approx(recorded.tolist())
    assert len(recorded) == 14 and np.all(np.diff(recorded) > 0), "the kept samples are recorded"
    assert set(FRAME_KEYS) <= set(frames[0]) and frames[0]["dropped"]["non_increasing_t"] == 1
    assert frames[0]["state"] == stream.state() and recorder.closed and viewer.ended


def test_history_and_hello() -> None:
    stream = _stream()

    async def run() -> None:
        await stream.accept(_batch(0.0, 20))
        await stream.tick()

    asyncio.run(run())
    hello, history = orjson.loads(stream.hello()), orjson.loads(stream.history_message())
    assert hello["type"] == "hello" and hello["stream"]["id"] == "rig"
    assert hello["stream"]["preset"] == "thesis-rig" and hello["state"]["samples"] == 20
    assert history["type"] == "history" and len(history["t"]) == 20
    empty = orjson.loads(_stream().history_message())
    assert all(empty[k] == [] for k in FRAME_KEYS), "an empty history has every frame key"


def test_detector_switch_and_observer_restart() -> None:
    stream = _stream()

    async def run() -> dict:
        await stream.accept(_batch(0.0, 20))
        await stream.tick()
        await stream.restart_observer()
        return await stream.set_detector("cusum", {"shift": 0.5})

    state = asyncio.run(run())
    assert state["detector"] == "cusum" and stream.runner.options["shift"] == 0.5


def test_a_detector_switch_answers_with_the_state_of_the_switch() -> None:
    """A tick that came while the switch finished in its worker thread, before the coroutine
    could return, showed in the answer: the server's PUT once answered with a threshold, not
    ``None``. The tick waits for the switch's turn, then judges with the new detector."""
    stream = Stream("rig", "ingest", lambda det, opts: LocalRunner(Monitor(PARAMS, det, opts, calibration_s=0.5,
                                                                           startup_s=0.1)), None)

    async def run() -> tuple[dict, dict]:
        for start in range(0, 240, 20):  # 1.2 s: calibrated, and judging
            await stream.accept(_batch(0.005 * start, 20))
            await stream.tick()
        await stream.accept(_batch(1.2, 20))
        switch = asyncio.ensure_future(stream.set_detector("cusum", {"shift": 0.5}))
        await asyncio.sleep(0)  # the switch is handed to a worker thread
        time.sleep(0.5)  # and finishes there, while the loop cannot resume it yet
        await stream.tick()  # after the switch's turn: the new detector judges
        return await switch, stream.state()

    answer, after = asyncio.run(run())
    assert answer["detector"] == "cusum" and answer["statistic"] is None and answer["threshold"] is None
    assert after["threshold"] is not None, "the tick did judge with the new detector"


def test_frame_body_is_the_json_of_frame_to_json():
    """The viewers' frame body (written from the numpy columns) is, byte for byte, the JSON of
    ``Frame.to_json``: NaN as null while calibrating, a missing pressure as null, events kept."""
    from hydrofdi.live.frames import encode
    from hydrofdi.live.sources.simulation import simulate_scenario
    from hydrofdi.model.scenarios import load_scenario

    scenario = load_scenario("demo")
    run = simulate_scenario(scenario)
    monitor = Monitor(scenario.params)
    without_pressures = Monitor(scenario.params)
    bodies, nulls, events = 0, 0, 0
    for start in range(0, len(run["t"]), 997):  # calibrating, then detecting; odd sizes
        part = {k: v[start:start + 997] for k, v in run.items()}
        for m, batch in ((monitor, part), (without_pressures, {k: part[k] for k in ("t", "u", "x")})):
            frame = m.process(batch)
            message = frame.to_json()
            assert encode(frame) == orjson.dumps(message)
            bodies += 1
            nulls += message["threshold"].count(None)  # NaN while calibrating
            events += len(message["events"])
    assert bodies > 20 and nulls > 0 and events > 0  # the NaN and the event paths were taken
    assert message["p_a_measured"] is None
