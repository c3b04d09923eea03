"""A simulated rig: one run of a scenario, computed once, looped for ever in real time.

The run is simulated in a thread the first time a scenario is asked for and
shared by every stream of that scenario (``SourceContext.shared["sim"]``).

The first pass is the scenario as written, the plant starting at rest. Every
later pass is the same scenario simulated from the state in which the first
one ended (computed once, during the first pass): the plant goes on from
where it was instead of starting over at rest, so a loop's seam no longer
shows the pressures collapsing to their rest values (about 0.2 MPa against
5-7 MPa running, for the demo) and building up again. Only the position
jumps at a seam (by the run's net travel), and the observer restarts there.

A thesis scenario (one with a ``figure``, fig8.x) is judged as the thesis
judged its runs: every pass is the same run from rest (the thesis's runs all
start so), and the stream is calibrated on the scenario's *healthy twin*, the
same command, start, noise and seed without its faults, run for as long as a stream's own
calibration window (``calibration_twin``), instead of on its own first
seconds, which for a 2 s scenario looping its fault from 0.15 s would learn
the fault as healthy. A twin only one loop long would hold too few 0.1 s
windows for the balances of the diagnosis, whose faults would then stay
undiagnosed. The banner says what the stream calibrated on
(``SourceInfo.calibration_note``). Any other scenario whose
loop is not longer than that window says so too: its calibration sees the
whole loop (``pacing.loop_note``).
"""

from __future__ import annotations

import asyncio
import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hydrofdi.live.sources.base import SourceContext, SourceInfo
from hydrofdi.live.sources.pacing import CALIBRATION_SPAN_S, Player, loop_note, loop_period_s
from hydrofdi.model.scenarios import Scenario, load_scenario
from hydrofdi.model.simulate import simulate
from hydrofdi.observe.observer import plant_initial_estimate
from hydrofdi.runtime import run_in_thread

if TYPE_CHECKING:
    from hydrofdi.config import StreamSpec
    from hydrofdi.live.stream import Stream


def simulate_scenario(scenario: Scenario, initial_state: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The recorded channels of one run of ``scenario`` (blocking; run it in a thread);
    ``initial_state`` is where the plant starts (at rest when ``None``)."""
    return _simulate(scenario, initial_state).samples


@dataclass(frozen=True)
class _Run:
    samples: dict[str, np.ndarray]
    end_state: np.ndarray  # the plant's true state [v, p_a, p_b, x_sp, x] at the last sample


def _simulate(scenario: Scenario, initial_state: np.ndarray | None = None) -> _Run:
    sc = scenario
    run = simulate(sc.params, sc.command, sc.faults, sc.duration_s, noise=sc.noise, seed=sc.seed,
                   initial_state=initial_state)
    return _Run(run.samples(), run.true_state[-1].copy())


def healthy_twin(scenario: Scenario, duration_s: float | None = None) -> Scenario:
    """The scenario without its faults: same command, start, noise and seed, run for
    ``duration_s`` (None: as long as the scenario)."""
    return dataclasses.replace(scenario, faults=(), duration_s=duration_s or scenario.duration_s)


def calibration_twin(scenario: Scenario, calibration_span_s: float) -> Scenario:
    """The healthy twin a thesis stream calibrates on: at least ``calibration_span_s`` long,
    so that the balances of the diagnosis hold the windows they learn from (a 2 s loop holds
    too few, and its faults would stay undiagnosed)."""
    return healthy_twin(scenario, max(scenario.duration_s, calibration_span_s))


def twin_note(scenario: Scenario, calibration_span_s: float) -> str:
    """The banner's line about a stream calibrated on ``scenario``'s healthy twin."""
    what = "it has no fault" if not scenario.faults else "the same run without its fault"
    twin_s = calibration_twin(scenario, calibration_span_s).duration_s
    return (f"calibrated on the healthy twin of {scenario.name} ({what}): its command run from rest for "
            f"{twin_s:g} s, as a stream learns otherwise, where one loop of this source is "
            f"{scenario.duration_s:g} s")


class SimulationSource:
    """Scenario ``scenario_name`` looped at ``speed`` × real time (``sim:NAME[@SPEED]``)."""

    def __init__(self, scenario_name: str, speed: float, context: SourceContext) -> None:
        self.scenario_name = scenario_name
        self.speed = speed
        self.scenario_dir = context.scenario_dir
        self._first: dict[str, _Run] = context.shared.setdefault("sim", {})
        self._later: dict[str, _Run] = context.shared.setdefault("sim-later", {})
        self._twins: dict[str, _Run] = context.shared.setdefault("sim-twin", {})
        self._scenario: Scenario | None = None

    @classmethod
    def from_spec(cls, spec: StreamSpec, context: SourceContext) -> SimulationSource:
        return cls(spec.target, spec.speed, context)

    async def open(self) -> SourceInfo:
        scenario = load_scenario(self.scenario_name, self.scenario_dir)  # SpecError names the scenarios there are
        if scenario.name not in self._first:
            self._first[scenario.name] = await run_in_thread(_simulate, scenario)
        self._scenario = scenario
        start = plant_initial_estimate(scenario.params) if scenario.observer_start == "plant" else None
        if not scenario.figure:
            note = loop_note(f"scenario {scenario.name}", loop_period_s(self._first[scenario.name].samples["t"],
                                                                         scenario.params.sample_rate_hz))
            return SourceInfo(scenario.name, f"simulator:{scenario.name}", scenario.params, start,
                              calibration_note=note)
        if scenario.name not in self._twins:
            twin = calibration_twin(scenario, CALIBRATION_SPAN_S)
            self._twins[scenario.name] = self._first[scenario.name] if twin == scenario \
                else await run_in_thread(_simulate, twin)
        note = twin_note(scenario, CALIBRATION_SPAN_S)
        return SourceInfo(scenario.name, f"simulator:{scenario.name}", scenario.params, start,
                          healthy=self._twins[scenario.name].samples, calibration_note=note)

    async def run(self, stream: Stream) -> None:
        assert self._scenario is not None, "open() first"
        player = Player(stream, self.speed)
        first = self._first[self._scenario.name].samples
        period = loop_period_s(first["t"], stream.params.sample_rate_hz)
        if self._scenario.figure:  # a thesis run: every pass from rest, as the thesis's runs
            await player.play(first)
            while True:
                await player.loop_done(period, from_rest=True)
                await player.play(first)
        later = asyncio.ensure_future(self._later_pass())
        try:
            await player.play(first)
            while True:
                await player.loop_done(period)
                await player.play(await later)
        finally:
            later.cancel()

    async def _later_pass(self) -> dict[str, np.ndarray]:
        """The samples every pass after the first plays (simulated once per scenario)."""
        assert self._scenario is not None
        name = self._scenario.name
        if name not in self._later:
            start = self._first[name].end_state
            self._later[name] = await run_in_thread(_simulate, self._scenario, start)
        return self._later[name].samples
