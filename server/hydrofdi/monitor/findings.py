"""A fault episode's evidence (:class:`Episode`) and its diagnosis: class, size with a 95 % interval, candidates.

    {"fault": "cross-port-leak", "sensor": null, "parameter": "C_i",
     "estimate": 2.4e-12, "unit": "m^3/(s*Pa)", "interval": [1.9e-12, 2.9e-12],
     "summary": "cross-port leak, about 0.15 L/min at 1 MPa",
     "candidates": [{"fault": "cross-port-leak", "sensor": null, "parameter": "C_i", "score": 0.93}, ...]}

``estimate`` is always the faulty value itself in SI (a gain as measured/true).
Leaks are relative to the calibration, which is taken as leak-free; β,
f_d and p_s are the calibrated healthy value moved by the estimated change.
Classes whose evidence is within ``TIE_G`` of the best are named in the
summary as not told apart; where no balance can be closed (no pressures
recorded) ``fault`` is null and the summary says why.

Every hypothesis is judged with a change of the external load accounted for
(it is no fault; :func:`hydrofdi.monitor.hypotheses.accounted`), and once the
best is accounted for too, what is still significant is a second fault:
``others``, objects with the same keys (``fault``, ``sensor``, ``parameter``,
``estimate``, ``unit``, ``interval``, ``summary``), strongest first, empty when
there is none; the ``summary`` names them all (:func:`others`).
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from hydrofdi.model.params import Params
from hydrofdi.monitor.balance_alarms import BIAS_UNITS
from hydrofdi.monitor.diagnosis import WINDOW_S, Diagnoser, Healthy, glr, relevant_change
from hydrofdi.monitor.hypotheses import LOAD, Hypothesis, accounted, load_index
from hydrofdi.monitor.intervals import Z95, robust_variance

SAME_SIGNATURE = 0.999  # |cos| of two signatures over the episode above which they are one
TIE_G = 6.0  # g within this of the best: likelihood ratio below e³ ≈ 20, not told apart
# Rows an episode keeps for its interval, the newest FINE_WINDOWS single (more than the 12 s an
# alarm outlasts a fault by, which evidence_end_s may drop): 400 rows cost about 2 ms a diagnosis.
KEPT_WINDOWS, FINE_WINDOWS = 400, 150
MAX_CANDIDATES = 6
MAX_OTHERS = 2  # second faults named beside the first, at most
# A second fault must be told apart from the first: at least OTHER_APART of its signature's
# Σ J̃ᵀJ̃ left once the first is accounted for (|cos| ≤ 0.45), and a g beyond the alarm
# threshold and beyond OTHER_SHARE of the first's (what the first's own model error leaves:
# on single faults of the twin plant, up to 0.06 of g, mostly below 0.001; a 0.15 L/min
# leak beside a 0.2 MPa p_b bias had 0.002 to 0.18).
OTHER_APART, OTHER_SHARE = 0.8, 1e-3
UNITS = {"p_s": "Pa", "C_i": "m^3/(s*Pa)", "C_o": "m^3/(s*Pa)", "beta": "Pa", "f_d": "N*s/m", "gain": "1"}
PLANT_CLASSES = ("supply-pressure", "cross-port-leak", "external-leak", "bulk-modulus", "friction")


class Episode:
    """Sums Σ J̃ᵀr̃ and Σ J̃ᵀJ̃ over a fault episode, and its strongest single window."""

    def __init__(self, hypotheses: int, impulse: np.ndarray) -> None:
        self.a = np.zeros(hypotheses)
        self.gram = np.zeros((hypotheses, hypotheses))
        self.windows = 0
        self.t_first_s: float | None = None
        self.t_last_s: float | None = None
        self.impulse = impulse
        self.peak_a = np.zeros(hypotheses)  # per hypothesis, its strongest single window
        self.peak_g = np.zeros(hypotheses)
        # The window where an impulse hypothesis is strongest, whole: what is left of the
        # episode without it tells an offset (one window) from a gain (every window).
        self.jump_a = np.zeros(hypotheses)
        self.jump_gram = np.zeros((hypotheses, hypotheses))
        self.each_t: list[float] = []  # every window's end (s), a and diag J̃ᵀJ̃, for the interval
        self.each_a: list[np.ndarray] = []
        self.each_d: list[np.ndarray] = []

    def add(self, a: np.ndarray, gram: np.ndarray, t_end_s: float) -> None:
        self.a += a
        self.gram += gram
        self.windows += 1
        self.each_t.append(t_end_s)
        self.each_a.append(np.asarray(a, float).copy())
        self.each_d.append(np.diag(gram).copy())
        if len(self.each_t) > KEPT_WINDOWS:
            self._coarsen()
        self.t_first_s = t_end_s - WINDOW_S if self.t_first_s is None else self.t_first_s
        self.t_last_s = t_end_s
        d = np.diag(gram)
        stronger = glr(a, d) > glr(self.peak_a, self.peak_g)
        if (stronger & self.impulse).any():
            self.jump_a, self.jump_gram = a.copy(), gram.copy()
        self.peak_a = np.where(stronger, a, self.peak_a)
        self.peak_g = np.where(stronger, d, self.peak_g)

    def _coarsen(self) -> None:
        """Sum the older windows in pairs, keeping the newest ``FINE_WINDOWS`` as they are: a
        fault that lasts hours keeps about ``KEPT_WINDOWS`` rows (the sums of a block are those
        of its windows; the interval's kernel then runs over blocks, the older ones longer)."""
        old = len(self.each_t) - FINE_WINDOWS
        pairs = old // 2
        for name in ("each_a", "each_d"):
            rows = getattr(self, name)
            merged = [rows[2 * k] + rows[2 * k + 1] for k in range(pairs)]
            setattr(self, name, merged + rows[2 * pairs:])
        self.each_t = [self.each_t[2 * k + 1] for k in range(pairs)] + self.each_t[2 * pairs:]

    def remove(self, a: np.ndarray, gram: np.ndarray) -> None:
        """Take a window's sums out again (its peak, if it was one, stays); the windows taken
        out are the newest ones."""
        self.a -= a
        self.gram -= gram
        self.windows -= 1
        if self.each_a:
            self.each_t.pop()
            self.each_a.pop()
            self.each_d.pop()

    def evidence_end_s(self, last_alarm_s: float) -> float:
        """Where the fault's evidence ends, at or before ``last_alarm_s``: the end of the window
        at which the strongest hypothesis's g over the episode's windows from its start peaks
        (the mirror of how the start is found), where the windows after it lower that g by
        ``TIE_G`` or more and no impulse hypothesis is stronger. The longer horizons go on
        alarming for a while after a fault ends; the windows of that while are healthy and
        would pull the estimate towards no fault."""
        inside = [k for k, t in enumerate(self.each_t) if t <= last_alarm_s + 1e-9]
        if len(inside) < 2:
            return last_alarm_s
        a = np.cumsum(np.array(self.each_a)[inside], axis=0)
        d = np.cumsum(np.array(self.each_d)[inside], axis=0)
        g = glr(a, d)
        g[:, self.impulse] = 0.0
        best = int(np.argmax(g[-1]))
        peak = int(np.argmax(g[:, best]))
        if (glr(self.peak_a, self.peak_g)[self.impulse] >= g[-1, best]).any() or g[peak, best] - g[-1, best] < TIE_G:
            return last_alarm_s  # an offset's episode, or a tail that does not weaken the evidence
        return float(self.each_t[inside[peak]])

    def without_jump(self) -> tuple[np.ndarray, np.ndarray]:
        """Σ J̃ᵀr̃ and diag Σ J̃ᵀJ̃ over the episode less its strongest impulse window."""
        return self.a - self.jump_a, np.diag(self.gram - self.jump_gram)


def diagnose(diagnoser: Diagnoser, episode: Episode | None) -> dict[str, Any]:
    """The diagnosis of ``episode`` (None: no episode) by the balances of ``diagnoser``."""
    if not diagnoser.enabled:
        return _undiagnosed(diagnoser.channels, "only " + ", ".join(diagnoser.channels) + " are recorded: "
                            "telling faults apart needs the chamber pressures p_a and p_b")
    if diagnoser.healthy is None or episode is None or not episode.windows:
        return _undiagnosed(diagnoser.channels, "not diagnosed yet: the balances are learned on the "
                            "calibration window and the episode needs one 0.1 s window")
    return _ranked(diagnoser, _load_accounted(diagnoser, episode))


def _load_accounted(diagnoser: Diagnoser, episode: Episode) -> Episode:
    """The episode's sums with a change of the external load taken out, where that change
    explains more than any fault does (a load is no fault: the faults are judged on what it
    leaves); otherwise the episode as it is (``others`` accounts for a load after the first)."""
    k = load_index(diagnoser.hypotheses)
    if k is None:
        return episode
    g = glr(episode.a, np.diag(episode.gram))
    if int(np.argmax(np.where(episode.impulse, 0.0, g))) != k:
        return episode
    out = copy.copy(episode)
    out.a, out.gram = accounted(episode.a, episode.gram, k)
    out.jump_a, out.jump_gram = accounted(episode.jump_a, episode.jump_gram, k)
    out.peak_a, out.peak_g = episode.peak_a.copy(), episode.peak_g.copy()
    out.peak_a[k] = out.peak_g[k] = 0.0
    return out


def _evidence(diagnoser: Diagnoser, episode: Episode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """δ̂, g and the standard error of every hypothesis over the episode."""
    impulse = np.array([h.impulse for h in diagnoser.hypotheses])
    a = np.where(impulse, episode.peak_a, episode.a)
    d = np.where(impulse, episode.peak_g, np.diag(episode.gram))
    kappa = _healthy(diagnoser).kappa
    se = np.where(impulse, np.sqrt(_ratio(kappa, d, np.inf)), _standard_error(diagnoser, episode))
    return _ratio(a, d), glr(a, d) / kappa, se


# The part of a size that the signatures' linear model misses, as a fraction of δ̂: a
# signature is the balances' first-order response at the measured signals, and noise on
# the regressors (Δp, V Δp) attenuates it (errors in variables). On the twin plant
# (bench/plant_twin.py, seed 1 of every class and size) the estimates of correctly classed
# faults were off by up to 4 % of the change (β ÷10, p_b bias 0.5 MPa on the 200 Hz rig:
# 6.5 %); seeds 2 and 3 of the study and tests/monitor/test_interval_coverage.py are the check.
MODEL_ERROR = 0.05
# The θ₀ entry each plant hypothesis moves (its estimate is that entry plus δ̂).
THETA_ENTRY = {"C_i": "C_i", "C_o": "C_o", "beta": "b", "f_d": "f_d", "p_s": "p_s0"}


def _standard_error(diagnoser: Diagnoser, episode: Episode) -> np.ndarray:
    """Per hypothesis, the standard error of δ̂ that the 95 % interval ±1.96 se takes:
    :func:`~hydrofdi.monitor.intervals.robust_variance` over the episode's windows plus the
    variance of the θ₀ entry it moves, scaled by its quantile over 1.96, and the model's
    error ``MODEL_ERROR``."""
    healthy = _healthy(diagnoser)
    if not episode.each_a:
        return np.full(len(diagnoser.hypotheses), np.inf)
    var, quantile = robust_variance(np.array(episode.each_a), np.array(episode.each_d), healthy.kappa)
    has_p_s = "p_s" in diagnoser.channels
    calibration = np.array([healthy.variance(THETA_ENTRY[h.parameter])
                            if h.parameter in THETA_ENTRY and h.sensor is None and (h.parameter != "p_s" or has_p_s)
                            else 0.0 for h in diagnoser.hypotheses])
    delta = _ratio(episode.a, np.diag(episode.gram))
    scale = quantile / Z95
    se: np.ndarray = np.sqrt((var + calibration) * scale ** 2 + (MODEL_ERROR * delta) ** 2)
    return se


def _ratio(a: np.ndarray | float, d: np.ndarray, empty: float = 0.0) -> np.ndarray:
    """a/d, ``empty`` where d holds no information."""
    out = np.full(np.shape(d), empty)
    np.divide(a, d, out=out, where=d > 0)
    return out


def _ranked(diagnoser: Diagnoser, episode: Episode) -> dict[str, Any]:
    delta, g, se = _evidence(diagnoser, episode)
    impulse = episode.impulse
    if impulse.any() and int(np.argmax(g)) in np.flatnonzero(impulse):
        rest_a, rest_d = episode.without_jump()
        kappa = _healthy(diagnoser).kappa
        rest_g = np.where(impulse, 0.0, glr(rest_a, rest_d) / kappa)
        if rest_g.max() > diagnoser.threshold:  # evidence beyond the jump: not a plain offset,
            # judge the others without the jump window (a gain fault that jumps in, say)
            delta = np.where(impulse, delta, _ratio(rest_a, rest_d))
            se = np.where(impulse, se, np.maximum(se, np.sqrt(_ratio(kappa, rest_d, np.inf))))
            g = np.where(impulse, np.minimum(g, 0.5 * rest_g.max()), rest_g)
    load = load_index(diagnoser.hypotheses)
    if load is not None:
        g[load] = -np.inf  # accounted for, and no fault
    order = np.argsort(-g)
    weights = np.exp((g - g.max()) / 2)
    scores = weights / weights.sum()
    first = _prefer_bias(diagnoser, episode, order, g)
    best = diagnoser.hypotheses[first]
    value, low, high, text = _size(best, float(delta[first]), float(se[first]), diagnoser)
    if first != order[0]:
        gain = _gain(float(delta[order[0]]))
        text += (f" (or a gain of ×{gain:.3g}: the reading hardly varies, so the two look alike)"
                 if gain is not None else "")
    ties = []
    for k in order[1:]:
        other = diagnoser.hypotheses[k]
        if g[order[0]] - g[k] < TIE_G and (other.fault, other.sensor) != (best.fault, best.sensor):
            name = other.fault + (f" ({other.sensor} {other.parameter})" if other.sensor else "")
            if name not in ties:
                ties.append(name)
    if ties:
        text += "; the recorded channels do not tell it from " + ", ".join(ties)
    candidates = [{"fault": diagnoser.hypotheses[k].fault, "sensor": diagnoser.hypotheses[k].sensor,
                   "parameter": diagnoser.hypotheses[k].parameter, "score": round(float(scores[k]), 4)}
                  for k in order[:MAX_CANDIDATES] if k != load]
    unit = _unit(best)
    second = others(diagnoser, episode, int(first))
    if second:
        text += "; and " + "; and ".join(o["summary"] for o in second)
    return {"fault": best.fault, "sensor": best.sensor, "parameter": best.parameter,
            "estimate": value, "unit": unit, "interval": [low, high], "summary": text,
            "evidence": round(float(g[first]), 2), "window_s": [episode.t_first_s, episode.t_last_s],
            "candidates": candidates, "others": second}


def _unit(hyp: Hypothesis) -> str:
    return BIAS_UNITS[hyp.sensor] if hyp.parameter == "bias" and hyp.sensor else UNITS[hyp.parameter]


def others(diagnoser: Diagnoser, episode: Episode, first: int) -> list[dict[str, Any]]:
    """The second faults of an episode whose hypothesis ``first`` is the diagnosis: in turn,
    with the ones named so far accounted for (:func:`~hydrofdi.monitor.hypotheses.accounted`),
    the strongest hypothesis of another fault that is told apart from them (``OTHER_APART``),
    whose g passes the balances' alarm threshold and ``OTHER_SHARE`` of the first's, and whose
    change is relevant (:func:`~hydrofdi.monitor.diagnosis.relevant_change`). A load change
    that passes is accounted for and not named. None beside a position-sensor fault: an
    offset is judged on one window, the others on all; a gain's linear signature leaves what
    is not told from a leak (the position enters every balance: Δx, the chamber volumes and,
    without a velocity sensor, the fitted velocity; on the twin plant 17 of 18 single
    position-gain faults left a "second fault"). Each has the diagnosis's keys; its size is
    its own with the ones before it held."""
    hyps = diagnoser.hypotheses
    if hyps[first].sensor == "x":
        return []
    kappa = _healthy(diagnoser).kappa
    named = {(hyps[first].fault, hyps[first].sensor)}
    margin = np.array([relevant_change(h, diagnoser.params) for h in hyps])
    least = max(diagnoser.threshold, OTHER_SHARE * float(glr(episode.a, np.diag(episode.gram))[first]) / kappa)
    a, gram = accounted(episode.a, episode.gram, first)
    out: list[dict[str, Any]] = []
    while len(out) < MAX_OTHERS:
        d = np.diag(gram)
        delta, g = _ratio(a, d), glr(a, d) / kappa
        apart = d >= OTHER_APART * np.diag(episode.gram)
        open_ = ~episode.impulse & apart & (np.abs(delta) > margin) & np.array(
            [(h.fault, h.sensor) not in named for h in hyps])
        g = np.where(open_, g, 0.0)
        k = int(np.argmax(g))
        if g[k] <= least:
            break
        hyp = hyps[k]
        if hyp.fault != LOAD:  # a load is accounted for, not named
            value, low, high, text = _size(hyp, float(delta[k]), float(np.sqrt(kappa / d[k])), diagnoser)
            out.append({"fault": hyp.fault, "sensor": hyp.sensor, "parameter": hyp.parameter, "estimate": value,
                        "unit": _unit(hyp), "interval": [low, high], "summary": text,
                        "evidence": round(float(g[k]), 2)})
        named.add((hyp.fault, hyp.sensor))
        a, gram = accounted(a, gram, k)
    return out


def _prefer_bias(diagnoser: Diagnoser, episode: Episode, order: np.ndarray, g: np.ndarray) -> int:
    """The hypothesis to report: the best, except that a sensor gain whose bias sibling has
    the same signature (|cos| > ``SAME_SIGNATURE``: a reading that hardly varies, like p_s)
    is reported as that bias, the simpler reading; the summary names the gain as well. The
    two then differ in g only by how far the linearisation reaches, not by evidence. On the
    twin plant a p_s bias gave |cos| ≥ 0.99999 and g apart by 3e-6 of g; a p_a gain (p_a
    varies) |cos| 0.98 with g apart by 4 %."""
    best = diagnoser.hypotheses[order[0]]
    if best.parameter != "gain":
        return int(order[0])
    sibling = next((k for k, h in enumerate(diagnoser.hypotheses)
                    if h.sensor == best.sensor and h.parameter == "bias" and not h.impulse), None)
    if sibling is None:
        return int(order[0])
    gram = episode.gram
    denominator = np.sqrt(gram[order[0], order[0]] * gram[sibling, sibling])
    cosine = abs(gram[order[0], sibling]) / denominator if denominator > 0 else 0.0
    return sibling if cosine > SAME_SIGNATURE else int(order[0])


def _size(hyp: Hypothesis, delta: float, se: float,
          diagnoser: Diagnoser) -> tuple[float | None, float | None, float | None, str]:
    """(estimate, interval low, high, summary) in the parameter's own terms."""
    p: Params = diagnoser.params
    healthy = _healthy(diagnoser)
    lo, hi = delta - Z95 * se, delta + Z95 * se
    if hyp.fault == "supply-pressure":
        base = healthy.value("p_s0", p.supply_pressure_pa) if "p_s" in diagnoser.channels else p.supply_pressure_pa
        est = base + delta
        return est, base + lo, base + hi, (f"supply pressure {est / 1e6:.3g} MPa, "
                                           f"{100 * (est / base - 1):+.1f} % of the healthy {base / 1e6:.3g} MPa")
    if hyp.parameter in ("C_i", "C_o"):
        name = "cross-port leak" if hyp.parameter == "C_i" else "external leak"
        return delta, lo, hi, f"{name}, about {delta * 1e6 * 6e4:.2g} L/min at 1 MPa"
    if hyp.parameter == "beta":
        b0 = healthy.value("b", 1 / p.bulk_modulus_pa)
        b0 = b0 if b0 > 0 else 1 / p.bulk_modulus_pa
        modulus = _inverse(b0 + delta)
        text = (f"bulk modulus {modulus / 1e9:.3g} GPa, {modulus * b0:.2g} of the healthy {1 / b0 / 1e9:.3g} GPa"
                + (" (air in the oil)" if modulus * b0 < 1 else "") if modulus is not None
                else "bulk modulus: no positive value fits")
        return modulus, _inverse(b0 + hi), _inverse(b0 + lo), text
    if hyp.parameter == "f_d":
        f0 = healthy.value("f_d", p.viscous_friction_n_s_m)
        est = f0 + delta
        return est, f0 + lo, f0 + hi, f"viscous friction {est:.4g} N·s/m, ×{est / f0:.3g} of the healthy {f0:.4g}"
    reading = {"v": "velocity sensor", "x": "position sensor"}.get(hyp.sensor or "", f"pressure sensor {hyp.sensor}")
    if hyp.parameter == "gain":  # δ is relative to the measured reading: gain = 1 / (1 − δ)
        gain = _gain(delta)
        return gain, _gain(lo), _gain(hi), (f"{reading} reads ×{gain:.3g} of the true value (gain)"
                                           if gain is not None else f"{reading}: no positive gain fits")
    scale, unit = {"v": (1e3, "mm/s"), "x": (1e3, "mm")}.get(hyp.sensor or "", (1e-6, "MPa"))
    return delta, lo, hi, f"{reading} reads {delta * scale:+.3g} {unit} off (bias)"


def _healthy(diagnoser: Diagnoser) -> Healthy:
    """What the balances learned (a diagnosis is ranked only once they have)."""
    assert diagnoser.healthy is not None
    return diagnoser.healthy


def _gain(delta: float) -> float | None:
    return 1.0 / (1.0 - delta) if delta < 1 else None


def _inverse(b: float) -> float | None:
    return 1.0 / b if b > 0 and math.isfinite(b) else None


def _undiagnosed(channels: tuple[str, ...], why: str) -> dict[str, Any]:
    classes = list(PLANT_CLASSES) + [c for s, c in (("v", "velocity-sensor"), ("x", "position-sensor"))
                                     if s in channels]
    share = round(1 / len(classes), 4)
    return {"fault": None, "sensor": None, "parameter": None, "estimate": None, "unit": None,
            "interval": None, "summary": f"{why}; it could be any of {', '.join(classes)}",
            "evidence": None, "window_s": None, "others": [],
            "candidates": [{"fault": c, "sensor": None, "parameter": None, "score": share} for c in classes]}
