"""A thesis scenario played live is judged as the thesis did: calibrated on its healthy twin."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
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


@pytest.mark.parametrize("name, expected", [("fig8.8a", "fault"), ("fig8.8b", "fault"), ("fig8.11", "fault"),
                                            ("fig8.17a", "fault"),
                                            ("fig8.7", "normal"), ("fig8.2", "normal"), ("fig8.16", "normal")])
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
    assert f"healthy twin of {name}" in note and "one loop" in note  # the banner says so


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


def test_a_thesis_run_restarts_from_rest_each_pass_and_its_fault_is_seen_every_pass(tmp_path: Path) -> None:
    """fig8.8b (supply +30 % for 0.15-0.18 s, observer started at the plant's state): every
    pass starts from rest, so the observer restarts at the plant's state with no pause. The
    thesis sum stays inside its lines before the onset (it jumped past the upper line at
    each seam when the observer restarted from the seam's first sample) and crosses the
    upper line after it, in every pass."""
    frames = []

    async def run() -> None:
        manager = StreamManager(Settings(data_dir=tmp_path / "data", streams=(), record=False))
        await manager.start(())
        try:
            stream = await manager.add_simulation("fig8.8b", SPEED)
            stream.listeners.append(lambda _stream, frame, _samples: frame is not None and frames.append(frame))
            await asyncio.sleep(4 * 2.0 / SPEED + 0.5)
            await manager.remove(stream.id)
        finally:
            await manager.close()

    asyncio.run(run())
    columns = [f.to_json() for f in frames]

    def column(key: str) -> np.ndarray:
        return np.concatenate([np.array(c[key], dtype=float) for c in columns])  # null: NaN

    t, total = column("t"), column("residual_sum")
    upper = np.maximum(column("line_lower"), column("line_upper"))
    period = 2.0 + 1e-3  # the run's span plus one sample
    for k in range(1, 4):
        start = k * period
        before = (t >= start) & (t < start + 0.145)
        after = (t >= start + 0.15) & (t < start + 0.3)
        assert before.sum() > 100 and after.sum() > 100, k
        assert np.all(total[before] <= upper[before]), (k, total[before].max())
        assert np.any(total[after] > upper[after]), k
