"""The simulated-load limit holds when many streams start at once."""

from __future__ import annotations

import asyncio
from pathlib import Path

from server_process import write_short_scenario

from hydrofdi.config import Settings
from hydrofdi.live.limits import LimitReached
from hydrofdi.live.manager import StreamManager


def test_concurrent_simulations_cannot_pass_the_load_limit(tmp_path: Path) -> None:
    """Ten simulations of 8000 samples a second started at once against a limit of 20 000:
    exactly two start (the load is checked before the monitor is made, an await, and must
    count the streams being made meanwhile), the other eight hear the limit."""
    write_short_scenario(tmp_path)
    settings = Settings(data_dir=tmp_path / "data", scenario_dir=tmp_path, streams=(), record=False,
                        monitor_processes=0, max_sim_load=20_000)

    async def run() -> tuple[list[object], float]:
        manager = StreamManager(settings)
        try:
            outcomes = await asyncio.gather(*(manager.add_simulation("short", 8.0) for _ in range(10)),
                                            return_exceptions=True)
            return list(outcomes), manager.played_hz()
        finally:
            await manager.close()

    outcomes, played_hz = asyncio.run(run())
    refused = [o for o in outcomes if isinstance(o, LimitReached)]
    assert len(refused) == 8 and all("HYDROFDI_MAX_SIM_LOAD" in str(o) for o in refused), outcomes
    assert len(outcomes) - len(refused) == 2 and played_hz == 16_000
