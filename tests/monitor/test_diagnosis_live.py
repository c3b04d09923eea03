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
