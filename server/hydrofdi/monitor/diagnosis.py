"""Diagnosis: which fault it is and how large (thesis §2 and §4.3: isolation, identification).

Added evidence beside the thesis's observer, not a replacement. The
measured signals are cut into windows of ``WINDOW_S``; each window closes the
plant's balances in integral form (:mod:`hydrofdi.model.balances`: force,
both chamber continuities, kinematics, supply level). Calibration learns θ₀
of every balance by least squares on the same healthy window the detectors
learn from (so a valve, a friction or an oil that is not quite the model's is
learned, not flagged), and the covariance Σ of the residuals that are left.

After calibration every window gives whitened residuals r̃ = L⁻¹r (Σ = LLᵀ)
and whitened signatures J̃ (:mod:`hydrofdi.monitor.hypotheses`). For a
hypothesis f over a run of windows, the least-squares size and the
generalised likelihood ratio are

    δ̂_f = Σ J̃_fᵀ r̃ / Σ J̃_fᵀ J̃_f,      g_f = (Σ J̃_fᵀ r̃)² / (Σ J̃_fᵀ J̃_f) / κ,

κ the long-run variance factor of the residuals (they are correlated from
window to window). Detection: g_f of a relevant change (|δ| beyond
:func:`relevant_change`) over the last 0.1, 1, 5 and 10 s against a threshold
from the false-alarm budget (:func:`threshold_for`), on the balances of
``ALARM_EQUATIONS`` (all but the force balance, which an unknown load moves).
Diagnosis of an episode: the hypotheses ranked by g_f, scores exp(g_f/2)
normalised, a 95 % interval that counts the model's error as well as the noise
(:mod:`hydrofdi.monitor.intervals`; the noise alone gives δ̂ ± 1.96 √(κ / Σ J̃ᵀJ̃)). See
:mod:`hydrofdi.monitor.episodes` for the episodes and :mod:`hydrofdi.monitor.findings`
for the diagnosis object.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hydrofdi.detect.tails import chi2_isf_1dof
from hydrofdi.model.balances import (
    THETA_NAMES,
    equations_for,
)
from hydrofdi.model.params import Params
from hydrofdi.monitor.balance_alarms import BalanceAlarm, BalanceRun, change_unit
from hydrofdi.monitor.horizons import EvidenceRing
from hydrofdi.monitor.intervals import theta_covariance
from hydrofdi.monitor.noise_level import NoiseLevel
from hydrofdi.monitor.hypotheses import (
    Hypothesis,
    Signatures,
    hypotheses_for,
    residuals,
)
from hydrofdi.monitor.valve_fit import (
    CalibrationRecord,
    Rows,
    Valve,
    chamber_misfit,
    learn_valve,
    spool_positions_with,
    start_position,
)

WINDOW_S = 0.1
RECENT_S, RECENT_G, RECENT_AGREE = 1.0, 4.0, 9.0  # see monitor/horizons.py
HORIZONS_S = (0.1, RECENT_S, 5.0, 10.0)
FALSE_ALARMS_PER_HOUR = 0.1
# Threshold on g_f: the χ²₁ quantile that keeps the false alarms of all tests of an hour
# (windows × horizons × hypotheses, Bonferroni) within the budget, times a margin for
# θ₀ and Σ learned on only ~100 windows: over an hour of healthy twin-plant runs
# (bench/plant_twin.py) the largest g was 1.45 times the plain quantile.
THRESHOLD_MARGIN = 2.0
HISTORY_S = 60.0  # how far back an episode's start is searched
MIN_CAL_WINDOWS = 20
TOO_FEW_WINDOWS = ("the calibration window held too few 0.1 s windows clear of the end stops to learn "
                   "the balances: faults are detected but not diagnosed")
# Typical size of each θ entry: the scale of the ridge that keeps a direction the
# calibration data does not excite at its nominal value.
THETA_SCALES = {"f_d": 1e3, "F_0": 1e2, "F_c": 1e2, "k_x": 1e2, "k_a+": 0.03, "k_a-": 0.03, "k_b+": 0.03,
                "k_b-": 0.03, "C_i": 1e-11, "C_o": 1e-11, "b": 2e-10, "c_g": 0.01, "c_b": 1e-3,
                "p_s0": 1e7}
RIDGE = 1e-4
# The balances that raise alarms. The force balance only diagnoses: an external load that
# changes after calibration (a road simulator's, a flight surface's) moves it exactly as a
# chamber-pressure bias would, and a twin-plant load swaying by 100 N at 0.05 Hz false-
# alarmed through it within 5 s; the continuities see pressure biases without a load's help.
ALARM_EQUATIONS = ("A", "B", "K", "S")
SPOOL_SETTLE = 5.0  # time constants of eq. 6.9 skipped after a restart
NOISE_FLOOR = 1e-6  # least spread of a balance's residual, as a fraction of its size
# Least relevant changes (relevant_change): fractions of p_s, b = 1/β and f_d; leaks in
# m³/(s·Pa) (3e-13: 0.02 L/min at 1 MPa); gains; biases in the reading's unit.
RELEVANT: dict[str, Any] = {"p_s": 0.01, "beta": 0.1, "f_d": 0.1, "C_i": 3e-13, "C_o": 3e-13, "gain": 0.01,
            "F_0": 100.0,  # N of external load (an operating change, monitor/operating.py)
            "bias": {"v": 2e-3, "x": 0.5e-3, "p_a": 2e4, "p_b": 2e4, "p_s": 2e4}}
# A window that comes this close to an end of the stroke (fraction of it) is not judged:
# at an end stop the wall's force enters the force balance.
END_STOP_FRACTION = 0.005


@dataclass(frozen=True)
class Healthy:
    """What calibration learned: θ₀ per balance, the whitening L⁻¹ and κ."""

    theta: dict[str, np.ndarray]
    whitening: np.ndarray
    kappa: float
    windows: int
    alarm_whitening: np.ndarray  # the same for the balances that raise alarms (ALARM_EQUATIONS)
    alarm_kappa: float
    theta_cov: dict[str, np.ndarray] = field(default_factory=dict)  # per balance, θ₀'s sandwich covariance
    valve: Valve = Valve()  # the spool τ and dead band the balances use (valve_fit.py)

    def value(self, name: str, default: float) -> float:
        """θ₀'s entry ``name`` averaged over the balances that hold it."""
        found = [float(t[THETA_NAMES[e].index(name)]) for e, t in self.theta.items() if name in THETA_NAMES[e]]
        return float(np.mean(found)) if found else default

    def variance(self, name: str) -> float:
        """The variance of :meth:`value` ``name`` (the mean of the balances' own, which bounds
        the variance of their average); 0 where no balance holds it."""
        found = [float(np.diag(c)[THETA_NAMES[e].index(name)])
                 for e, c in self.theta_cov.items() if name in THETA_NAMES[e]]
        return float(np.mean(found)) if found else 0.0


def nominal_theta(params: Params, equations: tuple[str, ...]) -> dict[str, np.ndarray]:
    """θ of the nominal model (no load, no Coulomb friction, no leaks)."""
    values = {"f_d": params.viscous_friction_n_s_m, "F_0": 0.0, "F_c": 0.0, "k_x": 0.0,
              "k_a+": params.discharge_coefficient, "k_a-": params.discharge_coefficient,
              "k_b+": params.discharge_coefficient, "k_b-": params.discharge_coefficient,
              "C_i": params.cross_port_leak_m3_s_pa, "C_o": params.external_leak_m3_s_pa,
              "b": 1.0 / params.bulk_modulus_pa, "c_g": 0.0, "c_b": 0.0, "p_s0": params.supply_pressure_pa}
    return {e: np.array([values[k] for k in THETA_NAMES[e]]) for e in equations}


def fit_healthy(rows: dict[str, tuple[np.ndarray, np.ndarray]], params: Params,
                equations: tuple[str, ...]) -> Healthy:
    """θ₀ by ridge-regularised least squares towards the nominal θ, then Σ and κ, and θ₀'s
    own sandwich covariance (:func:`~hydrofdi.monitor.intervals.theta_covariance`)."""
    theta, theta_cov = {}, {}
    for e, start in nominal_theta(params, equations).items():
        y, phi = rows[e]
        scale = np.array([THETA_SCALES[k] for k in THETA_NAMES[e]])
        z = phi * scale
        gram = z.T @ z
        ridge = RIDGE * np.trace(gram) / len(scale) + 1e-300
        inverse = np.linalg.inv(gram + ridge * np.eye(len(scale)))
        step = inverse @ (z.T @ (y - phi @ start))
        theta[e] = start + step * scale
        theta_cov[e] = theta_covariance(z, y - phi @ theta[e], inverse) * np.outer(scale, scale)
    r = residuals(rows, theta, equations)
    r = r - r.mean(axis=0)
    cov = np.cov(r.T).reshape(len(equations), len(equations))
    # A noise-free recording leaves no spread: floor each balance at NOISE_FLOOR of its size.
    typical = {e: np.array([THETA_SCALES[k] for k in THETA_NAMES[e]]) for e in equations}
    size = np.array([np.sqrt(max(np.mean(rows[e][0] ** 2), np.mean((rows[e][1] * typical[e]) ** 2, axis=0).max()))
                     for e in equations])
    cov = cov + np.diag(np.maximum((NOISE_FLOOR * size) ** 2, 1e-300) + 1e-6 * np.diag(cov))
    whitening = np.linalg.inv(np.linalg.cholesky(cov))
    alarm = [k for k, e in enumerate(equations) if e in ALARM_EQUATIONS]
    alarm_whitening = np.zeros_like(whitening)
    if alarm:
        alarm_whitening[np.ix_(alarm, alarm)] = np.linalg.inv(np.linalg.cholesky(cov[np.ix_(alarm, alarm)]))
    return Healthy(theta, whitening, _kappa(r @ whitening.T), len(r), alarm_whitening,
                   _kappa((r @ alarm_whitening.T)[:, alarm]) if alarm else 1.0, theta_cov)


def _kappa(z: np.ndarray) -> float:
    """Long-run variance factor (1+ρ)/(1−ρ) of whitened residuals, ρ their largest lag-1
    correlation, clipped to [0, 0.9]."""
    lag1 = [np.corrcoef(z[:-1, j], z[1:, j])[0, 1] for j in range(z.shape[1])] if len(z) > 3 else [0.0]
    rho = float(np.clip(np.nanmax(lag1), 0.0, 0.9))
    return (1 + rho) / (1 - rho)


def relevant_change(hyp: Hypothesis, params: Params) -> float:
    """The least change of a hypothesis's parameter that counts as a fault, in its own units.

    Detection tests |δ| > this margin, not δ ≠ 0: the balances are so precise that a model
    error of a few per cent is "significant" without mattering (on the model's own square-
    wave runs, the learned bulk modulus was 2 % off at a g of 150). Each margin is well
    below the smallest fault the diagnosis is to tell (see ``RELEVANT``).

    >>> relevant_change(Hypothesis("cross-port-leak", None, "C_i"), Params())
    3e-13
    """
    if hyp.parameter == "p_s":
        return float(RELEVANT["p_s"] * params.supply_pressure_pa)
    if hyp.parameter == "beta":  # δ is on b = 1/β
        return float(RELEVANT["beta"] / params.bulk_modulus_pa)
    if hyp.parameter == "f_d":
        return float(RELEVANT["f_d"] * params.viscous_friction_n_s_m)
    if hyp.parameter == "bias":
        return float(RELEVANT["bias"][hyp.sensor])
    return float(RELEVANT[hyp.parameter])


def threshold_for(false_alarms_per_hour: float, hypotheses: int, horizons: int) -> float:
    """The alarm threshold on g (see ``THRESHOLD_MARGIN``).

    >>> round(threshold_for(0.1, 18, 4), 1)
    60.4
    """
    tests_per_hour = 3600.0 / WINDOW_S * max(1, hypotheses) * horizons
    return THRESHOLD_MARGIN * chi2_isf_1dof(min(0.5, false_alarms_per_hour / tests_per_hour))


def glr(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """a²/d, 0 where d holds no information (a signature that is zero throughout).

    >>> glr(np.array([2.0, 1.0]), np.array([4.0, 0.0])).tolist()
    [1.0, 0.0]
    """
    out = np.zeros(np.shape(a))
    np.divide(np.square(a), d, out=out, where=d > 0)
    return out


class Windows:
    """Cuts a stream's samples into windows of ``n`` samples (a window's last sample is the
    next one's first) and carries the spool estimate x_sp (eq. 6.9) across them."""

    def __init__(self, params: Params, channels: tuple[str, ...], n: int) -> None:
        self.params = params
        self.n = n
        self.names = ["t", *[c for c in ("x", "v", "p_a", "p_b", "p_s") if c in channels], "u"]
        self.valve = Valve()  # the learned one once calibration has fitted it
        self.last_u = np.zeros(0)  # the command of the last cut, from where its spool started
        self.last_x_sp0 = 0.0
        self.last_restarted = True
        self.restart()

    def restart(self, spool_m: float | None = None) -> None:
        """Drop the partial window; the next one starts its spool at ``spool_m`` where the
        plant's is known (a run from rest), else at k_sp·u."""
        self._buffer: dict[str, np.ndarray] | None = None
        self._x_sp = 0.0
        self._spool_m = spool_m

    def cut(self, kept: dict[str, np.ndarray],
            v: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray] | None:
        """The complete windows of the buffered samples and these (signals, x_sp and the
        velocity used, per sample), or None while none is complete; keeps the rest."""
        fresh = {k: np.asarray(kept[k], float) for k in self.names}
        fresh["_v"] = np.asarray(v, float)
        restarted = self._buffer is None
        if self._buffer is None:
            self._x_sp = (start_position(float(fresh["u"][0]), self.params, self.valve)
                          if self._spool_m is None else self._spool_m)
            buf = fresh
        else:
            buffered = self._buffer
            buf = {k: np.concatenate((buffered[k], fresh[k])) for k in fresh}
        w = (len(buf["t"]) - 1) // self.n
        if w < 1:
            self._buffer = buf
            return None
        used = w * self.n + 1
        s = {k: buf[k][:used] for k in buf}
        self.last_u, self.last_x_sp0, self.last_restarted = s["u"], self._x_sp, restarted
        x_sp = self.respool()
        self._buffer = {k: buf[k][used - 1:] for k in buf}
        v_all = s.pop("_v")
        s.pop("u")
        return s, x_sp, v_all

    def respool(self) -> np.ndarray:
        """The last cut's spool positions with the current ``valve`` (again, once it is learned)."""
        x_sp = spool_positions_with(self.last_u, self.params, self.valve, self.last_x_sp0)
        self._x_sp = float(x_sp[-1])
        return x_sp


class Diagnoser:
    """The balances of one stream: their calibration, and the evidence and alarms of every
    window (module docstring). The episodes the evidence goes to are ``episodes.py``'s."""

    def __init__(self, params: Params, channels: tuple[str, ...],
                 false_alarms_per_hour: float = FALSE_ALARMS_PER_HOUR) -> None:
        self.params = params
        self.channels = channels
        self.equations = equations_for(channels)
        self.hypotheses: list[Hypothesis] = hypotheses_for(channels, self.equations)
        self._signatures = Signatures(self.hypotheses, channels, self.equations, params)
        self.n = max(5, int(round(WINDOW_S * params.sample_rate_hz)))
        self._windows = Windows(params, channels, self.n)
        self.healthy: Healthy | None = None
        self.alarms_enabled = True
        self.too_few_windows = False  # the calibration window closed with too few to fit
        self._record = CalibrationRecord(params, self.n, self.equations)
        self._evidence = EvidenceRing(HORIZONS_S, WINDOW_S, len(self.hypotheses))
        self._not_impulse = np.array([0.0 if hyp.impulse else 1.0 for hyp in self.hypotheses])
        self.threshold = threshold_for(false_alarms_per_hour, len(self.hypotheses), len(self._evidence.counts))
        self._margin = np.array([relevant_change(h, params) for h in self.hypotheses])
        self._skip = 0
        self.noise = NoiseLevel()  # a rise of the sensor noise: κ follows it (noise_level.py)
        self.restart()

    @property
    def enabled(self) -> bool:
        """Whether any balance can be closed on the recorded channels."""
        return bool(self.equations)

    @property
    def impulse(self) -> np.ndarray:
        """Per hypothesis, whether it shows in one window only (a position offset)."""
        impulse: np.ndarray = self._not_impulse == 0
        return impulse

    def restart(self, spool_m: float | None = None) -> None:
        """The stream jumped: drop the partial window and the evidence of the newest
        windows, and skip the windows in which the spool estimate (started at k_sp·u)
        settles; what was learned stays. ``spool_m``: the plant starts over from a state
        whose spool position is known (a thesis run from rest), which the estimate starts
        from (from k_sp·u, the third window of a noise-free run from rest misfit by a g of
        10⁵; from the plant's own spool, by 2)."""
        self._windows.restart(spool_m)
        self._evidence.clear()
        self.noise.restart()
        self._skip = int(np.ceil(SPOOL_SETTLE * self._windows.valve.time_constant_s(self.params) / WINDOW_S))

    def adopt(self, other: Diagnoser, alarms: bool) -> None:
        """Take the balances ``other`` learned, if it can fit them (a healthy recording's; or a
        prior's, ``alarms`` False: then they diagnose but raise no alarm, their θ₀ being the
        model's, not this rig's)."""
        if other.calibrate() and other.healthy is not None:
            self.healthy = other.healthy
            self._windows.valve = other.healthy.valve
            self.alarms_enabled = alarms

    def run(self, kept: dict[str, np.ndarray], v: np.ndarray,
            calibrating: tuple[float, float] | None) -> BalanceRun:
        """Feed accepted samples (``v`` the velocity used, measured or fitted). While
        ``calibrating`` = (begin_s, end_s) windows inside it are kept for the fit.
        Returns the windows judged (none before the balances are learned)."""
        nothing = BalanceRun.nothing(len(self.hypotheses))
        if not self.enabled or not len(kept["t"]):
            return nothing
        cut = self._windows.cut(kept, v)
        if cut is None:
            return nothing
        s, x_sp, v_all = cut
        t_end = s["t"][self.n::self.n]
        free = self._away_from_end_stops(s)
        skipped = min(self._skip, len(free))
        free[:skipped] = False
        self._skip -= skipped
        if self.healthy is None:
            self._keep_for_calibration(s, v_all, t_end, calibrating, free)
            if calibrating is None or t_end[-1] < calibrating[1] or not self.calibrate():
                return nothing
            x_sp = self._windows.respool()  # with the valve just learned
            free = free & (t_end - WINDOW_S >= calibrating[1])  # judged from the window's end on
        return self._judge(s, x_sp, v_all, t_end, free)

    def _away_from_end_stops(self, s: dict[str, np.ndarray]) -> np.ndarray:
        """Per window: whether the piston stayed clear of both ends of the stroke."""
        w = (len(s["t"]) - 1) // self.n
        if "x" not in s:
            return np.ones(w, bool)
        margin = END_STOP_FRACTION * self.params.stroke_m
        x = s["x"][: w * self.n + 1]
        ends = np.append(x[: w * self.n].reshape(w, self.n), x[self.n::self.n][:, None], axis=1)
        free: np.ndarray = (ends.min(axis=1) > margin) & (ends.max(axis=1) < self.params.stroke_m - margin)
        return free

    def calibrate(self) -> bool:
        """Fit on the windows kept so far (once); False if there were too few."""
        if self.healthy is not None or not self.enabled:
            return self.healthy is not None
        if self._record.windows < MIN_CAL_WINDOWS:
            self.too_few_windows = True
            return False
        valve = learn_valve(self._record, self._chamber_misfit)
        self.healthy = replace(fit_healthy(self._record.rows(valve), self.params, self.equations), valve=valve)
        self._windows.valve = valve
        self._record = CalibrationRecord(self.params, self.n, self.equations)
        return True

    def _chamber_misfit(self, rows: Rows) -> float:
        """var(r_A) + var(r_B) of a θ₀ fit on ``rows`` (what learn_valve minimises)."""
        low = np.linalg.inv(fit_healthy(rows, self.params, self.equations).whitening)
        return chamber_misfit(low @ low.T, self.equations)

    @property
    def notes(self) -> list[str]:
        """Warnings of the balances' calibration: too few windows; a valve not the model's."""
        notes = [TOO_FEW_WINDOWS] if self.too_few_windows else []
        valve = self.healthy.valve.note(self.params) if self.healthy is not None else None
        return notes if valve is None else [*notes, valve]

    def valve_summary(self) -> dict[str, float | None] | None:
        """The valve the balances use (``Valve.summary``), None before calibration."""
        return self.healthy.valve.summary(self.params) if self.healthy is not None else None

    def _keep_for_calibration(self, s: dict[str, np.ndarray], v_all: np.ndarray, t_end: np.ndarray,
                              calibrating: tuple[float, float] | None, free: np.ndarray) -> None:
        if calibrating is None:
            return
        begin, end = calibrating
        t_start = t_end - WINDOW_S
        inside = (t_start >= begin) & (t_end < end) & free
        w = self._windows
        self._record.keep(s, w.last_u, v_all, inside, w.last_restarted)

    def _judge(self, s: dict[str, np.ndarray], x_sp: np.ndarray, v_all: np.ndarray, t_end: np.ndarray,
               free: np.ndarray) -> BalanceRun:
        h = self.healthy
        assert h is not None
        raw_r, raw_j = self._signatures.run(s, x_sp, v_all, self.n, h.theta)
        raw_r[~free] = 0.0  # windows at an end stop carry no evidence
        raw_j[~free] = 0.0
        r, j = raw_r @ h.whitening.T, raw_j @ h.whitening.T  # (W, E), (W, H, E)
        a = np.einsum("whe,we->wh", j, r)
        gram = np.einsum("whe,wge->whg", j, j)
        r, j = raw_r @ h.alarm_whitening.T, raw_j @ h.alarm_whitening.T
        alarm_a, alarm_d = np.einsum("whe,we->wh", j, r), np.einsum("whe,whe->wh", j, j)
        kappa = float(h.alarm_kappa) * self.noise.factor(r[free])
        g_each, best, size = self._evidence.push_each(alarm_a, alarm_d, self._margin, self._not_impulse,
                                                      kappa, RECENT_G, RECENT_AGREE)
        passed = (g_each > self.threshold) & self.alarms_enabled
        alarms = [BalanceAlarm(float(t_end[w]), float(g_each[w]), self.threshold, self.hypotheses[best[w]].key,
                               float(size[w]), change_unit(self.hypotheses[best[w]]))
                  for w in np.flatnonzero(passed).tolist()]
        return BalanceRun(t_end, a, gram, alarms)
