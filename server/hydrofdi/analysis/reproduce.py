"""Reproduce thesis Ch. 8: every scenario, Fig. 8.x-style charts and a table.

The thesis leaves its test open in several places (docs/thesis-notes.md, items 6-7):
the residual's unit and sign, when the fault starts, the command, the
observer's start and, on the rig, how the velocity is estimated. A
:class:`Reading` names one answer to each; it is applied the same way to
every figure (no per-figure knob). ``bench/reproduce_search.py`` tries every
combination and docs/decisions/011-thesis-reading.md shows what each
gives; :data:`DEFAULT_READING` is the best one found.

For each scenario of ``recordings/scenarios`` the plant is simulated as the
reading says, the observer (eq. 7.1) started, and two detectors run on the
same residuals: ``thesis-sprt`` (eqs. 7.25/7.26 and its rule, verbatim, fed
the read residual; see ``monitor/thesis_chart.py``) and the default monitor
(priors from the preset, as the runs are too short to calibrate on).

Iterations are the thesis's m: 1 at the first sample the test sees. Charts
are written as HTML next to one shared ``plotly.min.js`` (from the installed
plotly package), so they open offline (:mod:`hydrofdi.analysis.reproduce_chart`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydrofdi.detect import DetectorTrace, ThesisSPRT
from hydrofdi.errors import ParameterError
from hydrofdi.model.commands import parse_command
from hydrofdi.model.reference import reference_command_text, reference_samples
from hydrofdi.model.scenarios import SHIPPED_SCENARIO_DIR, Scenario, list_scenarios
from hydrofdi.model.simulate import SimulationResult, simulate
from hydrofdi.monitor.detectors import thesis_options
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.monitor.residuals import ResidualBatch, ResidualGenerator
from hydrofdi.monitor.thesis_chart import (RESIDUAL_SIGNS, RESIDUAL_UNITS, THESIS_LEAD_S, THESIS_RESIDUAL,
                                           ResidualReading)
from hydrofdi.observe.observer import plant_initial_estimate, thesis_initial_estimate
from hydrofdi.observe.velocity import LeastSquaresVelocity

# The choices of a reading other than the residual's (RESIDUAL_UNITS, RESIDUAL_SIGNS).
ONSETS = {"scenario": "the scenario file's onset (0.15 s simulation, 1 s rig), after iteration 0",
          "start": "the fault is there from iteration 0 (the thesis never gives an onset)"}
LEADS_S = {0.0: "the test starts with the run, the plant at rest",
           0.5: "the plant runs 0.5 s (start-up over) before the test's iteration 1"}
COMMANDS = {"scenario": "the scenario's command (square 0.3 V, 2 s, simulation; step 0.1 V, rig)",
            "reference": "the reference square wave of model/reference.py (0.3 V / 0.1 V, 2.16 s)"}
STARTS = {"plant": "the observer starts at the plant's state ('similar initial conditions', Fig. 8.8a)",
          "thesis": "the observer starts at §8.1.1's v = 0.3 m/s, p = 2e5 Pa, x_sp = 1 mm"}
DURATIONS = {"scenario": "the scenario file's length (2 s simulation, 4 s rig)",
             "double": "twice the scenario's length (the thesis gives none; its 700 iterations are 3.5 s)"}
RIG_VELOCITIES = {"causal-20": "rig: slope of a line through the last 20 positions (lags 9.5 samples)",
                  "centred-20": "rig: the same 20-point line centred on the sample (an offline fit)",
                  "sensor": "rig: a velocity sensor with the preset's noise, no regression"}
THESIS_FIGURES = ("8.8a", "8.9", "8.11", "8.17a", "8.18")  # the detection counts the thesis quotes


@dataclass(frozen=True)
class Reading:
    """One interpretation of the thesis's test, applied identically to every figure."""

    unit: str = THESIS_RESIDUAL.unit
    sign: str = THESIS_RESIDUAL.sign
    onset: str = "scenario"
    lead_s: float = THESIS_LEAD_S  # the live and recorded charts' lead-in too
    command: str = "scenario"
    observer_start: str = "plant"
    rig_velocity: str = "centred-20"
    duration: str = "double"

    def __post_init__(self) -> None:
        for name, table in (("unit", RESIDUAL_UNITS), ("sign", RESIDUAL_SIGNS), ("onset", ONSETS),
                            ("lead_s", LEADS_S), ("command", COMMANDS), ("observer_start", STARTS),
                            ("rig_velocity", RIG_VELOCITIES), ("duration", DURATIONS)):
            if getattr(self, name) not in table:
                raise ParameterError(name, getattr(self, name), f"one of {', '.join(map(str, table))}")

    @property
    def residual(self) -> ResidualReading:
        return ResidualReading(self.unit, self.sign)

    def to_dict(self) -> dict:
        """Every choice, named, with what it means."""
        meaning = {"unit": f"velocity residual in {self.unit}", "sign": RESIDUAL_SIGNS[self.sign],
                   "onset": ONSETS[self.onset], "lead_s": LEADS_S[self.lead_s],
                   "command": COMMANDS[self.command], "observer_start": STARTS[self.observer_start],
                   "rig_velocity": RIG_VELOCITIES[self.rig_velocity], "duration": DURATIONS[self.duration]}
        return {**dataclasses.asdict(self), "meaning": meaning,
                "test": "thesis-sprt: eqs. 7.25/7.26 with §8.2/§8.4's α, β, σ, θ0, θ1; fault when the "
                        "sum reaches the upper line; run once, never restarted"}


#: The reading ``hydrofdi reproduce`` uses (the best of the search; docs/decisions/011-thesis-reading.md).
DEFAULT_READING = Reading()


@dataclass
class Run:
    """One scenario under one reading: samples, residuals and both detectors' first alarms."""

    scenario: Scenario
    reading: Reading
    samples: dict[str, np.ndarray]  # from the test's iteration 1 on
    truth: SimulationResult
    residuals: ResidualBatch
    thesis: DetectorTrace  # of the thesis test
    iteration: int | None  # m of the first alarm, 1-based
    monitor_iteration: int | None
    monitor_channel: str | None
    lead: int  # samples before iteration 1


def _rig(sc: Scenario) -> bool:
    return "v" not in sc.params.channels


def simulated(sc: Scenario, reading: Reading) -> SimulationResult:
    """The plant run of ``sc`` as ``reading`` sets it up (lead, onset, command, velocity sensor)."""
    lead = reading.lead_s
    shift = [lead if reading.onset == "scenario" else lead - f.onset_s for f in sc.faults]
    faults = [dataclasses.replace(f, onset_s=f.onset_s + d, end_s=None if f.end_s is None else f.end_s + d)
              for f, d in zip(sc.faults, shift)]
    command = sc.command if reading.command == "scenario" else parse_command(reference_command_text(sc.params))
    params = sc.params
    if _rig(sc) and reading.rig_velocity == "sensor":
        params = params.replace(channels=(*params.channels, "v"))
    duration_s = sc.duration_s * (2.0 if reading.duration == "double" else 1.0)
    return simulate(params, command, faults, duration_s + lead, noise=sc.noise, seed=sc.seed)


def _velocity_samples(sc: Scenario, samples: dict, reading: Reading) -> dict:
    """The samples the observer sees; a centred rig fit becomes a ``v`` channel."""
    if not _rig(sc) or reading.rig_velocity != "centred-20":
        return samples
    n = sc.params.velocity_fit_samples
    causal = LeastSquaresVelocity(n).run(samples["t"], samples["x"])
    lag = (n - 1) / 2.0
    index = np.minimum(np.arange(len(causal)) + lag, len(causal) - 1)
    return {**samples, "v": np.interp(index, np.arange(len(causal)), causal)}


def residuals_of(sc: Scenario, samples: dict, reading: Reading) -> ResidualBatch:
    """Observer residuals of ``samples`` with the reading's observer start."""
    params = sc.params
    start = plant_initial_estimate(params) if reading.observer_start == "plant" else thesis_initial_estimate(params)
    seen = _velocity_samples(sc, samples, reading)
    return ResidualGenerator(params, tuple(k for k in seen if k != "t"), start).run(seen)


def _first(alarm: np.ndarray) -> int | None:
    hits = np.flatnonzero(alarm)
    return int(hits[0]) + 1 if len(hits) else None


def thesis_iteration(sc: Scenario, r_m_s: np.ndarray, reading: Reading, lead: int) -> tuple[DetectorTrace, int | None]:
    """The thesis test over the run from iteration 1, and the m of its first alarm."""
    trace = ThesisSPRT(**thesis_options(sc.params)).run(reading.residual.apply(r_m_s[lead:]))
    return trace, _first(trace.alarm)


def monitor_iteration(sc: Scenario, samples: dict, lead: int) -> tuple[int | None, str | None]:
    """The default monitor's first detection (as an iteration, 1 at the test's start) and channel."""
    start = plant_initial_estimate(sc.params) if sc.observer_start == "plant" else None
    monitor = Monitor(sc.params, initial_estimate=start)
    channels = tuple(k for k in samples if k != "t")
    monitor.calibrate_from(reference_samples(sc.params, channels, monitor.calibration.span_s),
                           prior=True)
    frame = monitor.process(samples)
    detected = [e for e in frame.events if e["type"] == "fault-detected"]
    if not detected:
        return None, None
    return detected[0]["sample"] - lead + 1, detected[0]["channel"]


def run_scenario(sc: Scenario, reading: Reading = DEFAULT_READING, with_monitor: bool = True) -> Run:
    """Simulate ``sc`` as ``reading`` says and run the thesis test (and the monitor) on it."""
    truth = simulated(sc, reading)
    samples = truth.samples()
    lead = int(round(reading.lead_s * sc.params.sample_rate_hz))
    res = residuals_of(sc, samples, reading)
    trace, first = thesis_iteration(sc, res.residuals["v"], reading, lead)
    mon, channel = monitor_iteration(sc, samples, lead) if with_monitor else (None, None)
    return Run(sc, reading, samples, truth, res, trace, first, mon, channel, lead)


def onset_iteration(run: Run) -> int | None:
    """The m at which the fault starts (None without a fault)."""
    if not run.scenario.faults:
        return None
    onset = min(f.onset_s for f in run.truth.faults) - run.reading.lead_s
    return int(np.ceil(onset * run.scenario.params.sample_rate_hz - 1e-9)) + 1


# Why a fault of each kind shows when it does, in our plant (physics, not tuning).
_KIND_WHY = {
    "supply-pressure": "a supply change moves the steady velocity at once; the observer's K1 = {k1:g} "
                       "absorbs most of it, leaving {steady:.3g} {unit} of residual",
    "bulk-modulus": "β acts only through pressure transients: with the piston moving steadily the "
                    "fault shows at the next command change, not at its onset",
    "position-gain": "a gain on x scales the regression velocity; the residual is the observer's lag "
                     "behind that jump",
    "velocity-gain": "a gain on v scales the measured velocity; the observer follows it within ~1/K1",
    "cross-port-leak": "the leak moves the steady velocity at once",
    "external-leak": "the leak moves the steady velocity at once",
    "friction": "friction moves the steady velocity at once",
}


def why(run: Run) -> str:
    """What differs for this row, from this row's own numbers."""
    sc, reading, m = run.scenario, run.reading, run.iteration
    e = reading.residual.apply(run.residuals.residuals["v"][run.lead:])
    slope = ThesisSPRT(**thesis_options(sc.params)).slope
    if not sc.faults:
        if m is None:
            return (f"no fault: the sum ({reading.unit}) stays under the upper line (mean input "
                    f"{np.mean(e):.3g} against the line's slope {slope:.4g} a sample), as in the thesis")
        return (f"no fault, yet the sum crosses the upper line at iteration {m}: the start-up residual "
                f"({np.max(e[:50]):.3g} {reading.unit} in the first 50 samples) outruns the line")
    onset = onset_iteration(run)
    kind = sc.faults[0].kind
    rate = sc.params.sample_rate_hz
    tail = e[onset - 1:onset - 1 + int(0.5 * rate)] if onset and onset <= len(e) else e
    parts = [f"fault from iteration {onset}"]
    k1 = sc.params.observer_gains[0]
    parts.append(_KIND_WHY.get(kind, kind).format(k1=k1, steady=float(np.median(tail)) if len(tail) else 0.0,
                                                  unit=reading.unit))
    thesis = sc.thesis_detection_iteration
    if m is None:
        parts.append(f"the input stays under the lines' slope {slope:.4g} {reading.unit} a sample "
                     f"(median {np.median(tail):.3g}), so the sum never reaches the upper line in "
                     f"{len(e)} iterations")
    elif thesis:
        ratio = m / thesis
        parts.append(f"ours {m} = {ratio:.2g} × the thesis's {thesis}"
                     + (" (within 2×)" if 0.5 <= ratio <= 2 else " (outside 2×)"))
        if onset and 0 <= m - onset < 0.2 * thesis:
            parts.append(f"the sum crosses {m - onset} iterations after the onset: the count is the onset's")
    else:
        parts.append(f"crossed {m - (onset or 1)} iterations after the onset; the thesis quotes no iteration")
    if onset and m is not None and m < onset:
        parts.append(f"the crossing comes {onset - m} iterations before the onset: the centred 20-point "
                     "velocity fit reaches {n} samples ahead, into the fault".format(
                         n=sc.params.velocity_fit_samples // 2))
    return "; ".join(parts)


def row(run: Run) -> dict:
    """The ``--json`` row of one run (figure key as the thesis numbers it)."""
    sc = run.scenario
    return {"figure": sc.figure, "scenario": sc.name, "thesis_iteration": sc.thesis_detection_iteration,
            "iteration": run.iteration, "monitor_iteration": run.monitor_iteration,
            "monitor_channel": run.monitor_channel, "onset_iteration": onset_iteration(run), "why": why(run)}


def cell(r: dict, key: str) -> str:
    """One table cell; where there is no number, words say why (no fault, none quoted, never detected)."""
    value = r[key]
    if value is not None:
        return str(value)
    if key == "thesis_iteration":
        return "thesis quotes none"
    if key in ("iteration", "monitor_iteration"):
        return "never detected" if r["onset_iteration"] is not None else "no fault, none"
    return "none" if key == "monitor_channel" else ""


def table(rows: list[dict]) -> str:
    """The rows as the Markdown table ``reproduce`` prints and writes to ``table.md``."""
    header = ("fig", "scenario", "thesis", "ours: thesis-sprt", "ours: monitor", "via", "why they differ")
    keys = ("figure", "scenario", "thesis_iteration", "iteration", "monitor_iteration", "monitor_channel", "why")
    lines = [" | ".join(header), " | ".join("---" for _ in header)]
    for r in rows:
        lines.append(" | ".join(cell(r, k) for k in keys))
    return "\n".join(lines)


def reproduce(out_dir: str, only: list[str] | None = None, as_json: bool = False,
              reading: Reading = DEFAULT_READING, scenario_dir: Path = SHIPPED_SCENARIO_DIR) -> int:
    """Run every scenario of ``scenario_dir`` (or ``only`` those), write charts, ``table.md``
    and ``table.json`` to ``out_dir`` and print the table (``as_json``: the JSON document)."""
    from hydrofdi.analysis.reproduce_chart import chart

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = [s for s in list_scenarios(scenario_dir) if s.name != "demo" and (not only or s.name in only)]
    rows = []
    for sc in scenarios:
        run = run_scenario(sc, reading)
        chart(run, out / f"{sc.name}.html")
        rows.append(row(run))
    text = table(rows)
    (out / "table.md").write_text(text + "\n")
    document = {"reading": reading.to_dict(), "rows": rows}
    (out / "table.json").write_text(json.dumps(document, indent=2) + "\n")
    if as_json:
        print(json.dumps(document, indent=2))
    else:
        print(text)
        print(f"\ncharts, table.md and table.json written to {out}/ (open {out}/fig8.8a.html)")
    return 0
