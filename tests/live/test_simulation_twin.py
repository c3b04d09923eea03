"""A thesis scenario played live is judged as the thesis did: calibrated on its healthy twin."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from hydrofdi.config import Settings
from hydrofdi.live.manager import StreamManager

SPEED = 20.0  # × real time: a 2 s run loops every 0.1 s of wall clock


async def _state_after(manager: StreamManager, name: str, loops: int) -> dict:
    stream = await manager.add_simulation(name, SPEED)
    period_s = 4.0 if name.startswith(("fig8.16", "fig8.17", "fig8.18")) else 2.0
    await asyncio.sleep(loops * period_s / SPEED + 0.5)
    state = stream.state()
    await manager.remove(stream.id)
    return state


@pytest.mark.parametrize("name, expected", [("fig8.8a", "fault"), ("fig8.11", "fault"), ("fig8.17a", "fault"),
                                            ("fig8.7", "normal"), ("fig8.2", "normal")])
def test_a_thesis_scenario_is_calibrated_on_its_healthy_twin(tmp_path: Path, name: str, expected: str) -> None:
    async def run() -> dict:
        manager = StreamManager(Settings(data_dir=tmp_path / "data", streams=(), record=False))
        await manager.start(())
        try:
            return await _state_after(manager, name, loops=3)
        finally:
            await manager.close()

    state = asyncio.run(run())
    assert state["state"] == expected, state
    note = state["calibration_note"]
    assert f"healthy twin of {name}" in note and "as long as one loop" in note  # the banner says so


def test_the_demo_keeps_learning_from_its_own_start(tmp_path: Path) -> None:
    async def run() -> dict:
        manager = StreamManager(Settings(data_dir=tmp_path / "data", streams=(), record=False))
        await manager.start(())
        try:
            stream = await manager.add_simulation("demo", 1.0)
            await asyncio.sleep(0.3)
            return stream.state()
        finally:
            await manager.close()

    state = asyncio.run(run())
    assert state["state"] == "calibrating" and state["calibration_note"] == ""
