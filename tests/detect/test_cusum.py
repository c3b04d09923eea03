"""Page's CUSUM and the variance CUSUM: golden streams, Siegmund's ARL, Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrofdi.detect import (
    Cusum, VarianceCusum, siegmund_arl, solve_threshold, solve_variance_threshold,
    two_sided_arl, variance_cusum_arl,
)
from hydrofdi.detect.base import Detector


def stream(seed: int, parts: list[tuple[int, float, float]]) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([m + s * rng.standard_normal(n) for n, m, s in parts])


def run_lengths(d: Detector, n_runs: int, rng: np.random.Generator, mean: float = 0.0,
                std: float = 1.0, chunk: int = 1_000_000) -> np.ndarray:
    """Lengths (samples, alarm included) between the alarms of a restarted detector.

    The detector's own numba kernel (``run``) processes the stream chunk by
    chunk; restarts make consecutive run lengths independent.
    """
    ends, last, offset, found = [], -1, 0, 0
    while found < n_runs:
        idx = np.flatnonzero(d.run(mean + std * rng.standard_normal(chunk)).alarm) + offset
        ends.append(idx)
        found += idx.size
        offset += chunk
    e = np.concatenate(ends)[:n_runs]
    return np.diff(np.concatenate([[last], e]))


# --- golden --------------------------------------------------------------------

def cusum_reference(x: np.ndarray, mu0: float, sigma: float, k: float, h: float) -> list[int]:
    hi = lo = 0.0
    alarms = []
    for i, y in enumerate(x):
        z = (y - mu0) / sigma
        hi, lo = max(0.0, hi + z - k), max(0.0, lo - z - k)
        if max(hi, lo) >= h:
            alarms.append(i)
            hi = lo = 0.0
    return alarms


CUSUM_GOLDEN = [406, 418, 426, 436, 443, 448, 461, 471, 477, 482, 497, 506, 513, 516, 534,
                540, 549, 552, 555, 560, 564, 572, 579, 583, 588, 592, 599]


def test_cusum_golden() -> None:
    x = stream(14, [(400, 0.0, 1.0), (100, 1.0, 1.0), (100, -1.0, 1.0)])
    d = Cusum(k=0.5, h=4.0)
    tr = d.run(x)
    assert np.flatnonzero(tr.alarm).tolist() == CUSUM_GOLDEN
    assert cusum_reference(x, 0.0, 1.0, 0.5, 4.0) == CUSUM_GOLDEN
    assert np.all(np.isnan(tr.lower)) and np.all(tr.upper == 4.0)
    # Which side fired: up during the +1 shift, down during the -1 shift.
    up = tr.extra["g_pos"] >= tr.extra["g_neg"]
    sides = up[tr.alarm]
    assert sides[np.array(CUSUM_GOLDEN) < 500].all() and not sides[np.array(CUSUM_GOLDEN) >= 503].any()
    assert d.last_side == -1
    # Scaling: mu0/sigma in residual units give the same alarms.
    assert np.flatnonzero(Cusum(mu0=2.0, sigma=0.01, k=0.5, h=4.0).run(2.0 + 0.01 * x).alarm
                          ).tolist() == CUSUM_GOLDEN


def variance_reference(x: np.ndarray, ratio: float, h: float) -> list[int]:
    """Log-likelihood ratio of N(0, ratio) vs N(0, 1) from the log densities."""
    g, alarms = 0.0, []
    for i, y in enumerate(x):
        llr = (-0.5 * math.log(2 * math.pi * ratio) - y * y / (2 * ratio)) - (
            -0.5 * math.log(2 * math.pi) - y * y / 2)
        g = max(0.0, g + llr)
        if g >= h:
            alarms.append(i)
            g = 0.0
    return alarms


VARIANCE_GOLDEN = [3009, 3020, 3027, 3033, 3050, 3061, 3071, 3078, 3092, 3109, 3120, 3129,
                   3133, 3175, 3185, 3192, 3234, 3241, 3275, 3283, 3294, 3314, 3322, 3329,
                   3342, 3357, 3362, 3369, 3370, 3383, 3390]


def test_variance_cusum_golden() -> None:
    x = stream(15, [(3000, 0.0, 1.0), (400, 0.0, 2.0)])
    tr = VarianceCusum(variance_ratio=4.0, h=8.0).run(x)
    assert np.flatnonzero(tr.alarm).tolist() == VARIANCE_GOLDEN
    assert variance_reference(x, 4.0, 8.0) == VARIANCE_GOLDEN


def test_one_sided_cusum_ignores_the_other_direction() -> None:
    x = stream(14, [(400, 0.0, 1.0), (100, -1.0, 1.0)])
    assert not Cusum(k=0.5, h=4.0, sides="up").run(x).alarm.any()
    assert Cusum(k=0.5, h=4.0, sides="down").run(x).alarm.sum() > 5


# --- Siegmund's approximation --------------------------------------------------

def test_siegmund_values_from_the_field_notes() -> None:
    assert siegmund_arl(0.0, 0.5, 4.0) == pytest.approx(338.1, abs=0.1)
    assert siegmund_arl(0.5, 0.5, 4.0) == pytest.approx((4 + 1.166) ** 2)  # drift 0: b*^2
    assert siegmund_arl(0.5 + 1e-7, 0.5, 4.0) == pytest.approx((4 + 1.166) ** 2, rel=1e-6)
    assert siegmund_arl(0.5 + 1e-3, 0.5, 4.0) == pytest.approx(
        (math.exp(-2e-3 * 5.166) + 2e-3 * 5.166 - 1) / (2e-6), rel=1e-9)
    assert two_sided_arl(0.0, 0.5, 4.0) == pytest.approx(338.09 / 2, abs=0.01)
    assert siegmund_arl(-20.0, 0.5, 50.0) == math.inf


@pytest.mark.parametrize("arl0", [200.0, 3.6e6, 1e9])
def test_solve_threshold_round_trip(arl0: float) -> None:
    h = solve_threshold(0.5, arl0)
    assert two_sided_arl(0.0, 0.5, h) == pytest.approx(arl0, rel=1e-8)
    h1 = solve_threshold(0.5, arl0, two_sided=False)
    assert siegmund_arl(0.0, 0.5, h1) == pytest.approx(arl0, rel=1e-8)
    assert h1 < h


def test_false_alarm_design() -> None:
    d = Cusum(shift=1.0, false_alarms_per_hour=0.1, sample_rate_hz=1000.0)
    assert d.k == 0.5
    assert d.params()["arl0_samples"] == pytest.approx(3600 * 1000 / 0.1, rel=1e-8)
    assert d.params()["expected_false_alarms_per_hour"] == pytest.approx(0.1, rel=1e-8)


# --- Monte Carlo against Siegmund ------------------------------------------------

@pytest.mark.parametrize(("sides", "shift", "n_runs"), [
    ("up", 0.0, 80_000),     # one-sided ARL0, 338 samples
    ("both", 0.0, 40_000),   # two-sided ARL0, 169 samples
    ("up", 1.0, 40_000),     # ARL1 for a 1 sigma shift, 8.3 samples
    ("up", 0.5, 40_000),     # ARL1 for a 0.5 sigma shift (drift 0), 26.7 samples
    ("both", 1.0, 40_000),
])
def test_cusum_arl_monte_carlo(sides: str, shift: float, n_runs: int) -> None:
    rng = np.random.default_rng(100 + int(10 * shift) + (sides == "both"))
    d = Cusum(k=0.5, h=4.0, sides=sides)
    rl = run_lengths(d, n_runs, rng, mean=shift, chunk=1_000_000 if shift == 0 else 200_000)
    assert rl.std() / math.sqrt(n_runs) <= 0.01 * rl.mean()  # MC standard error <= 1 %
    assert rl.mean() == pytest.approx(d.arl(shift), rel=0.03)


# --- variance CUSUM: Brook & Evans Markov chain -----------------------------------

def test_markov_chain_converges() -> None:
    for h in (3.0, 8.0, 15.0):
        coarse = variance_cusum_arl(4.0, h, states=800)
        fine = variance_cusum_arl(4.0, h, states=2400)
        assert coarse == pytest.approx(fine, rel=3e-3)


def test_variance_threshold_round_trip() -> None:
    h = solve_variance_threshold(4.0, 5000.0)
    assert variance_cusum_arl(4.0, h) == pytest.approx(5000.0, rel=1e-6)
    d = VarianceCusum(false_alarms_per_hour=3600.0, sample_rate_hz=1000.0)
    assert d.h == pytest.approx(solve_variance_threshold(4.0, 1000.0))


@pytest.mark.parametrize(("ratio", "h", "actual", "n_runs"), [
    (4.0, 5.0, 1.0, 12_000),   # ARL0 ~ 1980
    (2.0, 6.0, 1.0, 12_000),
    (4.0, 8.0, 4.0, 20_000),   # ARL1 at the design ratio, ~ 12
])
def test_variance_cusum_arl_monte_carlo(ratio: float, h: float, actual: float,
                                        n_runs: int) -> None:
    rng = np.random.default_rng(int(ratio * 10 + h))
    d = VarianceCusum(variance_ratio=ratio, h=h)
    rl = run_lengths(d, n_runs, rng, std=math.sqrt(actual),
                     chunk=1_000_000 if actual == 1.0 else 100_000)
    assert rl.std() / math.sqrt(n_runs) <= 0.012 * rl.mean()
    assert rl.mean() == pytest.approx(variance_cusum_arl(ratio, h, actual_ratio=actual), rel=0.05)
