"""A health parameter's trend over a span and the forecast of when it reaches its limit.

The history of one parameter is its health points (``health.py``): at times t_i an
estimate y_i with a 95 % interval, σ_i its half-width / 1.96. :func:`fit_trend` fits
the straight line y = a + b (t − t̄) by weighted least squares (weights 1/σ_i²) made
robust with Huber's loss (iteratively reweighted; a point further than ``HUBER_K``
scaled σ from the line counts less, so a single bad minute does not tilt it). The
stated intervals set the weights; the scatter about the line sets their scale
s = max(1, robust RMS of the standardised residuals), so points that scatter more
than their intervals say widen the result instead of being believed.

The slope is a trend when its interval b ± t·SE(b) excludes zero (t the Student
quantile with n − 2 degrees of freedom); otherwise the trend is "no trend" and there
is no forecast. The forecast is the time τ at which the line reaches the limit L,
with Fieller's interval: the τ at which the line's own 95 % band contains L,

    (â − L + b̂τ)² ≤ t² (Var â + τ² Var b̂)      (τ from t̄; Cov(â, b̂) = 0 there)

which is bounded exactly when the trend is significant. ``tests/rigs/test_trend.py``
checks its coverage by Monte Carlo.

Example
-------
    report = health_report(history["C_i"], limit=8.33e-12, now=datetime.now(UTC), span_days=30)
    report["forecast"]   # {"reaches_limit_at": "2027-03-02T...Z", "interval": [earliest, latest]} or None
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta, UTC
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from hydrofdi.rigs.health import HealthPoint

Z95 = 1.959964
HUBER_K = 2.0  # scaled σ beyond which a point's weight falls as 1/|r|
ITERATIONS = 20
MIN_POINTS = 3
DAY_S = 86400.0


@dataclass(frozen=True)
class Trend:
    """A fitted line y = level + per_day · (t − t_mid_days) with the 95 % half-widths of the
    level and the slope (its units per day), the quantile used and whether it is a trend."""

    level: float
    per_day: float
    level_var: float
    per_day_var: float
    t_mid_days: float
    quantile: float
    points: int
    t_first_days: float = -math.inf  # the first point's time

    @property
    def per_day_interval(self) -> tuple[float, float]:
        half = self.quantile * math.sqrt(self.per_day_var)
        return self.per_day - half, self.per_day + half

    @property
    def significant(self) -> bool:
        low, high = self.per_day_interval
        return low > 0 or high < 0

    def crossing(self, limit: float) -> tuple[float, float, float] | None:
        """(τ, earliest, latest) in days at which the line reaches ``limit`` (Fieller, module
        docstring); None when the trend is not significant."""
        q2 = self.quantile ** 2
        c = self.level - limit
        a2 = self.per_day ** 2 - q2 * self.per_day_var
        if not self.significant or a2 <= 0:
            return None
        b1 = 2 * self.per_day * c
        c0 = c * c - q2 * self.level_var
        root = math.sqrt(max(b1 * b1 - 4 * a2 * c0, 0.0))
        lo, hi = sorted(((-b1 - root) / (2 * a2), (-b1 + root) / (2 * a2)))
        tau = -c / self.per_day
        return tuple(self.t_mid_days + x for x in (tau, lo, hi))  # type: ignore[return-value]


def fit_trend(t_days: np.ndarray, y: np.ndarray, sigma: np.ndarray) -> Trend | None:
    """The robust weighted line through (t_days, y ± sigma) (module docstring); None with
    fewer than ``MIN_POINTS`` points or all at one time."""
    t, y, sigma = (np.asarray(v, float) for v in (t_days, y, sigma))
    ok = np.isfinite(t) & np.isfinite(y) & np.isfinite(sigma) & (sigma > 0)
    t, y, sigma = t[ok], y[ok], sigma[ok]
    if len(t) < MIN_POINTS or np.ptp(t) <= 0:
        return None
    w0 = 1.0 / sigma ** 2
    huber = np.ones(len(t))
    for _ in range(ITERATIONS):
        t_mid, level, slope = _line(t, y, w0 * huber)
        z = (y - level - slope * (t - t_mid)) / sigma
        scale = max(1.0, 1.4826 * float(np.median(np.abs(z))))  # robust spread, in σ
        new = np.minimum(1.0, HUBER_K * scale / np.maximum(np.abs(z), 1e-300))
        done = np.allclose(new, huber, rtol=1e-9, atol=1e-12)
        huber = new
        if done:
            break
    w = w0 * huber
    t_mid, level, slope = _line(t, y, w)
    dt = t - t_mid
    dof = len(t) - 2
    # The intervals' scale from the scatter about the line, never below what they state.
    scale2 = max(1.0, float(np.sum(w * (y - level - slope * dt) ** 2)) / max(dof, 1))
    quantile = float(student_t.ppf(0.975, dof)) if dof > 0 else math.inf
    return Trend(level, slope, scale2 / float(np.sum(w)), scale2 / float(np.sum(w * dt * dt)),
                 t_mid, quantile, len(t), float(t.min()))


def _line(t: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """Weighted least squares: (t̄, level at t̄, slope)."""
    t_mid = float(np.sum(w * t) / np.sum(w))
    dt = t - t_mid
    return t_mid, float(np.sum(w * y) / np.sum(w)), float(np.sum(w * dt * y) / np.sum(w * dt * dt))


def health_report(points: list[tuple[datetime, HealthPoint]], limit: float | None, now: datetime,
                  span_days: float | None = None) -> dict[str, Any]:
    """One parameter's REST object: ``{unit, limit, points: [{t, estimate, interval}], trend:
    {per_day, interval, state, summary}, forecast: {reaches_limit_at, interval: [earliest,
    latest], limit, summary} | None}`` (the forecast's ``limit`` the side it reaches: a gain's or
    a bias's mirrored), times ISO 8601 UTC. ``span_days`` keeps the points of the
    last so many days before ``now`` (None: all); a ``limit`` of None gives no forecast."""
    since = now - timedelta(days=span_days) if span_days is not None else None
    kept = sorted(((at, q) for at, q in points if since is None or at >= since), key=lambda p: p[0])
    unit = kept[0][1].unit if kept else (points[0][1].unit if points else "")
    parameter = kept[0][1].parameter if kept else ""
    t_days = np.array([at.timestamp() / DAY_S for at, _ in kept])
    fit = fit_trend(t_days, np.array([q.estimate for _, q in kept]),
                    np.array([(q.high - q.low) / (2 * Z95) for _, q in kept]))
    return {"unit": unit, "limit": limit,
            "points": [{"t": iso(at), "estimate": q.estimate, "interval": [q.low, q.high]} for at, q in kept],
            "trend": _trend_dict(fit, unit), "forecast": _forecast(fit, parameter, limit, unit, now)}


def _trend_dict(fit: Trend | None, unit: str) -> dict[str, Any]:
    if fit is None:
        return {"per_day": None, "interval": None, "state": "no trend",
                "summary": f"no trend: fewer than {MIN_POINTS} points at different times"}
    low, high = fit.per_day_interval
    state = "rising" if low > 0 else "falling" if high < 0 else "no trend"
    text = (f"{state}, {fit.per_day:.3g} {unit} a day (95 %: {low:.3g} to {high:.3g})" if state != "no trend"
            else f"no trend: {fit.per_day:.3g} {unit} a day is within its uncertainty ({low:.3g} to {high:.3g})")
    return {"per_day": fit.per_day, "interval": [low, high], "state": state, "summary": text}


def _forecast(fit: Trend | None, parameter: str, limit: float | None, unit: str,
              now: datetime) -> dict[str, Any] | None:
    """When the line reaches ``limit`` (a gain's or a bias's limit mirrored to the side the
    trend heads for; a time before ``now`` if it is past it already); None without a trend,
    or when the line crosses the limit before the first point (it heads away from it)."""
    if fit is None or limit is None or not fit.significant:
        return None
    limit = _towards(parameter, limit, fit.per_day)
    crossing = fit.crossing(limit)
    if crossing is None or crossing[0] < fit.t_first_days:  # at the limit before the points, heading away
        return None
    at, earliest, latest = (_from_days(x) for x in crossing)
    verb = "reaches" if at >= now else "reached"
    shown = "%Y-%m-%d %H:%M UTC" if latest - earliest < timedelta(days=3) else "%Y-%m-%d"
    return {"reaches_limit_at": iso(at), "interval": [iso(earliest), iso(latest)], "limit": limit,
            "summary": f"at this rate {parameter or 'it'} {verb} {limit:.3g} {unit} around {at:{shown}} "
                       f"(between {earliest:{shown}} and {latest:{shown}})"}


def _towards(parameter: str, limit: float, per_day: float) -> float:
    """A gain's limit is symmetric about 1 and a bias's about 0: the side the trend heads for."""
    if parameter.endswith(".gain") and (limit - 1) * per_day < 0:
        return 2 - limit
    if parameter.endswith(".bias") and limit * per_day < 0:
        return -limit
    return limit


def _from_days(days: float) -> datetime:
    return datetime.fromtimestamp(days * DAY_S, tz=UTC)


def iso(at: datetime) -> str:
    """ISO 8601 UTC with a Z: ``2027-03-02T00:00:00Z``."""
    return at.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
