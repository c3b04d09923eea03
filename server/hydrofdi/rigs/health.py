"""A rig's health points: the balances' estimates of its parameters, with intervals, once a minute.

While a monitor runs, the balances judge every 0.1 s window whether or not anything
alarms (``monitor/diagnosis.py``); :class:`~hydrofdi.monitor.balance_totals.BalanceTotals`
sums their evidence. Over the span since the last health point, each hypothesis f
(one parameter moved, every other at its healthy value) gives the least-squares change
δ̂_f = Σa / Σd and its standard error √(κ / Σd) (thesis §4.3, identification), in
the diagnosis's terms (``monitor/findings.py``):

* ``C_i``, ``C_o``: the leak beyond the healthy state learned at commissioning, m³/(s·Pa)
  (8.33e-12 is 0.5 L/min at 1 MPa);
* ``beta`` (Pa), ``f_d`` (N·s/m), ``p_s`` (Pa): the healthy value moved by δ̂;
* ``<sensor>.gain`` (measured/true), ``<sensor>.bias`` (the reading's unit).

Each point carries a 95 % interval. :data:`DEFAULT_LIMITS` (and :func:`default_limits`
for another preset) are the levels a trend is forecast to reach (``trend.py``).

Example
-------
    monitor = Monitor(preset("thesis-sim")); start_monitor(monitor, baseline)
    ... monitor.process(batch) ...
    points = health_points(monitor)          # once a minute: the estimates since the last call
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrofdi.model.params import Params, preset
from hydrofdi.monitor.balance_totals import BalanceSpan
from hydrofdi.monitor.diagnosis import Diagnoser
from hydrofdi.monitor.balance_alarms import BIAS_UNITS
from hydrofdi.monitor.findings import UNITS
from hydrofdi.monitor.hypotheses import Hypothesis
from hydrofdi.monitor.monitor import Monitor

Z95 = 1.959964
MIN_WINDOWS = 50  # 5 s of judged 0.1 s windows: fewer make no point
LEAK_LIMIT = 0.5 / 6e4 / 1e6  # 0.5 L/min at 1 MPa, m³/(s·Pa)
SENSORS = ("x", "v", "p_a", "p_b", "p_s")
BIAS_LIMITS = {"v": 0.02, "x": 2e-3, "p_a": 0.5e6, "p_b": 0.5e6, "p_s": 0.5e6}  # the reading's unit
GAIN_LIMIT = 1.05  # 5 % off; a trend downwards is judged against 0.95 (trend.py)


@dataclass(frozen=True)
class HealthPoint:
    """One parameter's estimate over a span, with its 95 % interval [low, high], in ``unit``."""

    parameter: str
    unit: str
    estimate: float
    low: float
    high: float


def default_limits(params: Params) -> dict[str, float]:
    """Per parameter, the level at which it counts as worn out: either leak 0.5 L/min at
    1 MPa, β half the preset's (air in the oil), f_d twice, p_s 10 % low, a gain 5 % off,
    a bias of 20 mm/s, 2 mm or 0.5 MPa."""
    limits = {"C_i": LEAK_LIMIT, "C_o": LEAK_LIMIT, "beta": 0.5 * params.bulk_modulus_pa,
              "f_d": 2.0 * params.viscous_friction_n_s_m, "p_s": 0.9 * params.supply_pressure_pa}
    for sensor in SENSORS:
        limits[f"{sensor}.gain"] = GAIN_LIMIT
        limits[f"{sensor}.bias"] = BIAS_LIMITS[sensor]
    return limits


DEFAULT_LIMITS: dict[str, float] = default_limits(preset("thesis-sim"))


def health_points(monitor: Monitor) -> list[HealthPoint]:
    """The balances' estimates over the time since the previous call (call it once a minute),
    each with its interval; empty before the balances are learned or over too short a span."""
    return take_health(monitor)[1]


def take_health(monitor: Monitor) -> tuple[BalanceSpan | None, list[HealthPoint]]:
    """:func:`health_points`, with the span it covers (its ``t_s``, the stream's seconds)."""
    span = monitor.balance_totals.take()
    diagnoser = monitor.diagnoser
    if span is None or diagnoser is None or diagnoser.healthy is None or span.windows < MIN_WINDOWS:
        return span, []
    return span, points_of(diagnoser, span)


def points_of(diagnoser: Diagnoser, span: BalanceSpan) -> list[HealthPoint]:
    """The estimate of each hypothesis's parameter over ``span`` (module docstring)."""
    healthy = diagnoser.healthy
    assert healthy is not None
    points: dict[str, HealthPoint] = {}
    for k, hyp in enumerate(diagnoser.hypotheses):
        name = _name(hyp)
        if hyp.impulse or name in points or not span.d[k] > 0:
            continue
        delta = float(span.a[k] / span.d[k])
        se = math.sqrt(healthy.kappa / float(span.d[k]))
        point = _in_terms(hyp, name, delta, Z95 * se, diagnoser)
        if point is not None:
            points[name] = point
    return list(points.values())


def _name(hyp: Hypothesis) -> str:
    return f"{hyp.sensor}.{hyp.parameter}" if hyp.parameter in ("gain", "bias") else hyp.parameter


def _in_terms(hyp: Hypothesis, name: str, delta: float, half: float, diagnoser: Diagnoser) -> HealthPoint | None:
    """δ̂ ± ``half`` as the parameter itself (as ``findings.py`` sizes a fault)."""
    p, healthy = diagnoser.params, diagnoser.healthy
    assert healthy is not None
    lo, hi = delta - half, delta + half
    if hyp.parameter == "p_s":
        base = healthy.value("p_s0", p.supply_pressure_pa) if "p_s" in diagnoser.channels else p.supply_pressure_pa
        return HealthPoint(name, UNITS["p_s"], base + delta, base + lo, base + hi)
    if hyp.parameter in ("C_i", "C_o"):
        return HealthPoint(name, UNITS[hyp.parameter], delta, lo, hi)
    if hyp.parameter == "beta":
        b0 = healthy.value("b", 1 / p.bulk_modulus_pa)
        b0 = b0 if b0 > 0 else 1 / p.bulk_modulus_pa
        if not b0 + lo > 0:
            return None
        return HealthPoint(name, UNITS["beta"], 1 / (b0 + delta), 1 / (b0 + hi), 1 / (b0 + lo))
    if hyp.parameter == "f_d":
        f0 = healthy.value("f_d", p.viscous_friction_n_s_m)
        return HealthPoint(name, UNITS["f_d"], f0 + delta, f0 + lo, f0 + hi)
    if hyp.parameter == "gain":  # δ is relative to the reading: gain = 1 / (1 − δ)
        if not hi < 1:
            return None
        return HealthPoint(name, UNITS["gain"], 1 / (1 - delta), 1 / (1 - lo), 1 / (1 - hi))
    unit = BIAS_UNITS.get(hyp.sensor or "", "")
    return HealthPoint(name, unit, delta, lo, hi)


def as_dicts(points: list[HealthPoint]) -> list[dict[str, Any]]:
    """Points as plain dicts (a summary's ``health``)."""
    return [{"parameter": q.parameter, "unit": q.unit, "estimate": q.estimate,
             "interval": [q.low, q.high]} for q in points if np.isfinite(q.estimate)]
