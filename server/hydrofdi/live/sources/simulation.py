"""A simulated rig: one run of a scenario, computed once, looped for ever in real time.

The run is simulated in a thread the first time a scenario is asked for and
shared by every stream of that scenario (``SourceContext.shared["sim"]``).
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

import numpy as np

from hydrofdi.live.sources.base import SourceContext, SourceInfo
from hydrofdi.live.sources.pacing import Player, loop_period_s
from hydrofdi.model.scenarios import Scenario, load_scenario
from hydrofdi.model.simulate import simulate
from hydrofdi.observe.observer import plant_initial_estimate

if TYPE_CHECKING:
    from hydrofdi.config import StreamSpec
    from hydrofdi.live.stream import Stream


def simulate_scenario(scenario: Scenario) -> dict[str, np.ndarray]:
    """The recorded channels of one run of ``scenario`` (blocking; run it in a thread)."""
    sc = scenario
    return simulate(sc.params, sc.command, sc.faults, sc.duration_s, noise=sc.noise, seed=sc.seed).samples()


class SimulationSource:
    """Scenario ``scenario_name`` looped at ``speed`` × real time (``sim:NAME[@SPEED]``)."""

    def __init__(self, scenario_name: str, speed: float, context: SourceContext) -> None:
        self.scenario_name = scenario_name
        self.speed = speed
        self._runs: dict[str, dict[str, np.ndarray]] = context.shared.setdefault("sim", {})
        self._samples: dict[str, np.ndarray] | None = None

    @classmethod
    def from_spec(cls, spec: StreamSpec, context: SourceContext) -> SimulationSource:
        return cls(spec.target, spec.speed, context)

    async def open(self) -> SourceInfo:
        scenario = load_scenario(self.scenario_name)  # SpecError names the scenarios there are
        if scenario.name not in self._runs:
            self._runs[scenario.name] = await asyncio.to_thread(simulate_scenario, scenario)
        self._samples = self._runs[scenario.name]
        start = plant_initial_estimate(scenario.params) if scenario.observer_start == "plant" else None
        return SourceInfo(scenario.name, f"simulator:{scenario.name}", scenario.params, start)

    async def run(self, stream: Stream) -> None:
        assert self._samples is not None, "open() first"
        player = Player(stream, self.speed)
        period = loop_period_s(self._samples["t"], stream.params.sample_rate_hz)
        while True:
            await player.play(self._samples)
            await player.loop_done(period)
