"""Live thesis scenarios are diagnosed, and a balances detection reports its own numbers.

Through the real stream manager: a thesis scenario with a fault (fig8.8a supply +30 %,
fig8.11 bulk modulus ×0.05), calibrated on its healthy twin, names its fault within 2 s
of stream time after the first alarm, at every pass; the ``fault-detected`` event of
channel ``balances`` carries the GLR g and its χ²₁-quantile threshold (not the stage's
0 and 1) and the strongest hypothesis's change in that hypothesis's own unit.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from hydrofdi.config import Settings
from hydrofdi.live.manager import StreamManager
from hydrofdi.model.params import preset
from hydrofdi.monitor.diagnosis import FALSE_ALARMS_PER_HOUR, HORIZONS_S, threshold_for
from hydrofdi.monitor.hypotheses import hypotheses_for
from hydrofdi.model.balances import equations_for

SPEED = 20.0  # × real time: a 2 s run loops every 0.1 s of wall clock


async def _events_and_state(tmp_path: Path, name: str, stream_s: float) -> tuple[list[dict], dict]:
    manager = StreamManager(Settings(data_dir=tmp_path / "data", streams=(), record=False))
    await manager.start(())
    try:
        stream = await manager.add_simulation(name, SPEED)
        await asyncio.sleep(stream_s / SPEED + 0.5)
        events, state = stream.events(), stream.state()
        await manager.remove(stream.id)
        return events, state
    finally:
        await manager.close()


@pytest.mark.parametrize("name, fault, unit", [("fig8.8a", "supply-pressure", "Pa"),
                                               ("fig8.11", "bulk-modulus", "1/Pa")])
def test_a_live_thesis_fault_is_diagnosed_within_2_s_of_its_first_alarm(tmp_path: Path, name: str,
                                                                       fault: str, unit: str) -> None:
    events, state = asyncio.run(_events_and_state(tmp_path, name, stream_s=6.0))
    detected = [e for e in events if e["type"] == "fault-detected"]
    assert detected, events
    first = detected[0]
    # the diagnosis the first event carries is the one so far, at the alarm itself
    assert first["diagnosis"]["fault"] == fault, first["diagnosis"]["summary"]
    assert all(e["diagnosis"]["fault"] == fault for e in detected)  # every pass
    assert state["diagnosis"]["fault"] == fault and state["diagnosis"]["interval"] is not None

    balances = [e for e in detected if e["channel"] == "balances"]
    assert balances, [e["channel"] for e in detected]
    channels = preset("thesis-sim").channels
    threshold = threshold_for(FALSE_ALARMS_PER_HOUR, len(hypotheses_for(channels, equations_for(channels))),
                              len(HORIZONS_S))
    for e in balances:
        assert e["threshold"] == pytest.approx(threshold) and e["statistic"] > e["threshold"]
        assert e["residual_of"] == fault and e["residual_unit"] == unit
    if fault == "supply-pressure":  # +30 % of the 10 MPa supply
        assert balances[0]["residual"] == pytest.approx(0.3 * preset("thesis-sim").supply_pressure_pa, rel=0.05)


def test_a_balances_detection_reads_the_same_in_analyze_and_the_cli(tmp_path: Path) -> None:
    """A 0.2 MPa p_b bias on the twin plant (``bench/plant_twin.py``) at 12 s of a 200 Hz
    recording: ``analyze`` lists its balances detection with g, its threshold and the
    change in Pa, and the CLI prints that statistic and threshold."""
    import subprocess
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from plant_twin import run_twin

    from hydrofdi.analysis.analyze import analyze_file
    from hydrofdi.io.writer import write_recording

    spec = {"fault": "pressure-sensor", "sensor": "p_b", "parameter": "bias", "value": 2e5, "onset_s": 12.0}
    samples, _ = run_twin("thesis-rig", 18.0, seed=4, fault=spec)
    path = tmp_path / "bias.mcap"
    write_recording(path, samples, {"preset": "thesis-rig", "sample_rate_hz": "200"})
    result = analyze_file(str(path)).result
    found = [d for d in result["detections"] if d["channel"] == "balances"]
    assert found, result["detections"]
    first = found[0]
    assert first["statistic"] > first["threshold"] > 1.0
    assert first["residual_of"] == "pressure-sensor/p_b/bias" and first["residual_unit"] == "Pa"
    assert first["residual"] == pytest.approx(2e5, rel=0.3)
    printed = subprocess.run([sys.executable, "-m", "hydrofdi.cli", "analyze", str(path)], capture_output=True,
                             text=True, check=True).stdout
    assert f"residual balances: statistic {first['statistic']:.4g} >= threshold {first['threshold']:.4g}" in printed
