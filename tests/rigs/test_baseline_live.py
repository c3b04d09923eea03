"""A live stream of a commissioned rig starts from its baseline: a real in-process
:class:`~hydrofdi.live.stream.Stream` whose monitor the factory starts from the rig's stored
baseline, fed a twin-plant recording leaking from its first sample in 0.25 s batches,
reports the leak within seconds and gives its health points on demand."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from eval_detection import within_tolerance  # noqa: E402
from hydrofdi.live.runner import LocalRunner  # noqa: E402
from hydrofdi.live.stream import Stream  # noqa: E402
from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.monitor.monitor import Monitor  # noqa: E402
from hydrofdi.rigs.baseline import learn_baseline, start_monitor  # noqa: E402
from hydrofdi.rigs.health import health_points  # noqa: E402
from plant_twin import run_twin  # noqa: E402

LPM = 1 / 6e4 / 1e6
PARAMS = preset("thesis-rig")  # 200 Hz, no velocity sensor


def test_a_live_stream_of_a_commissioned_rig_finds_a_leak_from_its_first_sample():
    healthy, _ = run_twin("thesis-rig", 30.0, seed=51)
    baseline = json.loads(json.dumps(learn_baseline(healthy, PARAMS)))

    def commissioned(detector, options):
        monitor = Monitor(PARAMS, detector, options)
        start_monitor(monitor, baseline)
        return LocalRunner(monitor)

    stream = Stream("rig-3", "ingest", commissioned, None)
    leaking, _ = run_twin("thesis-rig", 20.0, seed=52, fault={"fault": "cross-port-leak", "value": 1.0 * LPM,
                                                              "onset_s": 0.0})
    n, step = len(leaking["t"]), int(0.25 * PARAMS.sample_rate_hz)
    states = []

    async def run() -> None:
        for lo in range(0, n, step):
            await stream.accept({k: v[lo:lo + step].tolist() for k, v in leaking.items()})
            await stream.tick()
            states.append((float(leaking["t"][min(lo + step, n) - 1]), stream.state()))
        await stream.close()

    asyncio.run(run())
    faulty = [(t, s) for t, s in states if s["state"] == "fault"]
    assert faulty, "the leak present from the first sample is found"
    t_found, state = faulty[0]
    assert t_found < 10.0, t_found  # the rig's leak goal: 0.5 L/min within 10 s
    assert state["diagnosis"]["fault"] == "cross-port-leak"
    points = {p.parameter: p for p in health_points(stream.runner.monitor)}
    leak = points["C_i"]
    assert within_tolerance("cross-port-leak", "C_i", leak.estimate, 1.0 * LPM), leak
    assert leak.low < leak.estimate < leak.high and np.isfinite(points["p_s"].estimate)
