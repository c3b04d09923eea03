"""The trend and forecast of a health parameter (``rigs/trend.py``), against theory.

At the true crossing time τ the Fieller pivot (â − L + b̂τ) / √(Var â + τ² Var b̂) of a
weighted least-squares line is a standard normal Z over the scale the fit uses,
max(1, S) with S² ~ χ²_ν/ν independent of Z (ν = n − 2). So the crossing interval
covers τ with probability E[2Φ(t_ν·max(1, S)) − 1], and a flat history is called a
trend with the complement: computed here by quadrature and compared with 400 seeded
synthetic histories (linear + Gaussian noise of stated, varying σ).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from scipy import integrate, stats

from hydrofdi.rigs.health import HealthPoint
from hydrofdi.rigs.trend import fit_trend, health_report

DRAWS, N = 400, 30
LEVEL, SLOPE, LIMIT = 0.0, 0.02, 0.5  # crossing at day 25
TRUE_CROSSING = (LIMIT - LEVEL) / SLOPE


def _theory_coverage(n: int) -> float:
    dof = n - 2
    q = stats.t.ppf(0.975, dof)

    def covered(s2: float) -> float:
        return (2 * stats.norm.cdf(q * math.sqrt(max(1.0, s2))) - 1) * stats.chi2.pdf(s2 * dof, dof) * dof

    return float(integrate.quad(covered, 0, 10, limit=200)[0])


def _history(seed: int, slope: float = SLOPE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 15, N))
    sigma = rng.uniform(0.5, 1.5, N) * 0.01
    return t, LEVEL + slope * t + sigma * rng.standard_normal(N), sigma


def _tolerance(p: float) -> float:
    return 3 * math.sqrt(p * (1 - p) / DRAWS)


def test_the_crossing_interval_covers_the_truth_as_theory_says():
    theory = _theory_coverage(N)
    hits = 0
    for seed in range(DRAWS):
        crossing = fit_trend(*_history(seed)).crossing(LIMIT)
        hits += crossing is not None and crossing[1] <= TRUE_CROSSING <= crossing[2]
    assert 0.95 <= theory < 0.98  # t quantile and a scale never below 1: a little conservative
    assert abs(hits / DRAWS - theory) <= _tolerance(theory), (hits / DRAWS, theory)


def test_a_flat_history_is_no_trend_as_often_as_theory_says():
    false_trend = 1 - _theory_coverage(N)
    found = sum(fit_trend(*_history(seed, slope=0.0)).significant for seed in range(DRAWS))
    assert abs(found / DRAWS - false_trend) <= _tolerance(false_trend), (found / DRAWS, false_trend)


def test_a_single_bad_minute_hardly_moves_the_forecast():
    t, y, sigma = _history(7)
    clean = fit_trend(t, y, sigma).crossing(LIMIT)
    y_bad = y.copy()
    y_bad[N // 2] += 50 * sigma[N // 2]  # one minute 50 σ off
    robust = fit_trend(t, y_bad, sigma).crossing(LIMIT)
    assert clean is not None and robust is not None
    assert abs(robust[0] - clean[0]) < 0.1 * (clean[2] - clean[1])
    w = 1 / sigma ** 2  # plain weighted least squares, for scale: it moves far more
    dt = t - np.sum(w * t) / np.sum(w)
    plain = np.sum(w * dt * y_bad) / np.sum(w * dt * dt)
    assert abs(plain / SLOPE - 1) > 2 * abs(fit_trend(t, y_bad, sigma).per_day / SLOPE - 1)


def _points(values: list[float], start: datetime, half: float = 0.01) -> list[tuple[datetime, HealthPoint]]:
    return [(start + timedelta(days=i), HealthPoint("C_i", "m^3/(s*Pa)", v, v - half, v + half))
            for i, v in enumerate(values)]


def test_the_report_is_the_rest_object_with_iso_times():
    start = datetime(2027, 1, 1, tzinfo=UTC)
    rng = np.random.default_rng(3)
    history = _points([0.02 * i + 0.002 * rng.standard_normal() for i in range(15)], start)
    report = health_report(history, LIMIT, start + timedelta(days=14), None)
    assert set(report) == {"unit", "limit", "points", "trend", "forecast"}
    assert report["forecast"]["limit"] == LIMIT
    assert report["points"][0] == {"t": "2027-01-01T00:00:00Z", "estimate": history[0][1].estimate,
                                   "interval": [history[0][1].low, history[0][1].high]}
    assert report["trend"]["state"] == "rising"
    low, high = report["trend"]["interval"]
    assert low < 0.02 < high
    at = datetime.fromisoformat(report["forecast"]["reaches_limit_at"])
    earliest, latest = (datetime.fromisoformat(x) for x in report["forecast"]["interval"])
    assert earliest < start + timedelta(days=25) < latest and earliest <= at <= latest
    assert "reaches 0.5" in report["forecast"]["summary"]


def test_a_flat_trend_says_no_trend_and_gives_no_date():
    start = datetime(2027, 1, 1, tzinfo=UTC)
    rng = np.random.default_rng(4)
    flat = _points([0.1 + 0.002 * rng.standard_normal() for _ in range(15)], start)
    report = health_report(flat, LIMIT, start + timedelta(days=14), None)
    assert report["trend"]["state"] == "no trend" and report["trend"]["summary"].startswith("no trend")
    assert report["forecast"] is None


def test_the_span_keeps_the_last_days_only():
    start = datetime(2027, 1, 1, tzinfo=UTC)
    report = health_report(_points([0.0] * 10 + [0.02 * i for i in range(10)], start), LIMIT,
                           start + timedelta(days=19), span_days=9)
    assert len(report["points"]) == 10 and report["points"][0]["t"] == "2027-01-11T00:00:00Z"
    assert report["trend"]["per_day"] == pytest.approx(0.02, rel=1e-6)


def test_a_trend_heading_away_from_its_limit_gives_no_date():
    start = datetime(2027, 1, 1, tzinfo=UTC)
    rng = np.random.default_rng(5)
    # Rising from 0.1 a day, and the limit, -0.5, far below: the line met it before the points.
    away = _points([0.1 + 0.02 * i + 0.002 * rng.standard_normal() for i in range(15)], start)
    report = health_report(away, -0.5, start + timedelta(days=14), None)
    assert report["trend"]["state"] == "rising" and report["forecast"] is None


def test_a_gain_falling_is_forecast_against_its_mirrored_limit():
    start = datetime(2027, 1, 1, tzinfo=UTC)
    rng = np.random.default_rng(6)
    falling = [(at, HealthPoint("p_a.gain", "1", q.estimate, q.low, q.high))
               for at, q in _points([1.0 - 0.002 * i + 1e-4 * rng.standard_normal() for i in range(15)], start,
                                    half=2e-4)]
    report = health_report(falling, 1.05, start + timedelta(days=14), None)
    assert report["forecast"]["limit"] == pytest.approx(0.95)
    at = datetime.fromisoformat(report["forecast"]["reaches_limit_at"])
    assert abs((at - start) / timedelta(days=1) - 25.0) < 1.0  # 0.05 at 0.002 a day
