"""monitor/intervals.py against closed forms: the Bartlett sum of an AR(1) series, the
sandwich of a least-squares fit with white errors, and the coverage of a size whose
windows are correlated."""

from __future__ import annotations

import numpy as np

from hydrofdi.monitor.intervals import (
    Z95,
    bandwidth_for,
    fixed_b_quantile_95,
    hac_sum,
    robust_variance,
    theta_covariance,
)


def ar1(rng: np.random.Generator, runs: int, windows: int, rho: float) -> np.ndarray:
    """(runs, windows) stationary AR(1) series of unit innovations."""
    out = np.empty((runs, windows))
    out[:, 0] = rng.normal(size=runs) / np.sqrt(1 - rho**2)
    for w in range(1, windows):
        out[:, w] = rho * out[:, w - 1] + rng.normal(size=runs)
    return out


def test_the_bartlett_sum_of_ar1_windows_has_its_closed_form_mean():
    """E Σ_{|l|≤L} (1 − |l|/(L+1)) Σ_w ψ_w ψ_{w−l} = Σ_l k_l (W − |l|) γ_l with
    γ_l = ρ^|l| / (1 − ρ²) for an AR(1) of unit innovations."""
    rng = np.random.default_rng(7)
    rho, windows, bandwidth = 0.6, 120, 8
    series = ar1(rng, 4000, windows, rho)
    got = hac_sum(series.T, bandwidth)  # one sum per run
    lags = np.arange(-bandwidth, bandwidth + 1)
    expected = np.sum((1 - np.abs(lags) / (bandwidth + 1)) * (windows - np.abs(lags))
                      * rho ** np.abs(lags) / (1 - rho**2))
    assert abs(got.mean() / expected - 1) < 0.02  # 4000 runs: standard error about 0.6 %
    # and, as the bandwidth grows, it tends to the long-run variance W/(1 − ρ)² of the sum
    long_run = windows / (1 - rho) ** 2
    assert abs(hac_sum(series.T, 40).mean() / long_run - 1) < 0.25
    assert hac_sum(series.T, 0).mean() < 0.3 * long_run  # the white-noise count misses most of it


def test_the_sandwich_of_a_fit_with_white_errors_is_sigma2_times_the_inverse_gram():
    rng = np.random.default_rng(3)
    z = rng.normal(size=(20000, 3)) * np.array([1.0, 2.0, 0.5])
    sigma = 0.7
    residual = sigma * rng.normal(size=len(z))
    inverse = np.linalg.inv(z.T @ z)
    got = theta_covariance(z, residual, inverse)
    np.testing.assert_allclose(np.diag(got), sigma**2 * np.diag(inverse), rtol=0.15)


def test_a_size_from_correlated_windows_is_covered_at_the_95_percent_level():
    """a_w = d_w (δ + e_w) + √d_w n_w: white noise n (κ = 1) and a misfit e that follows a
    slow operating point (AR(1), ρ = 0.8 from window to window, 5 % of δ's scale). Over
    1000 episodes of 150 windows the robust interval holds δ in 90-99 % of them; the
    noise-only one (±1.96 √(κ/Σd)) in about half."""
    rng = np.random.default_rng(11)
    runs, windows, delta = 1000, 150, 0.3
    misfit = 0.05 * ar1(rng, runs, windows, 0.8)
    d = 100 * rng.uniform(0.5, 2.0, (runs, windows))
    a = d * (delta + misfit) + np.sqrt(d) * rng.normal(size=(runs, windows))
    robust = naive = 0
    for k in range(runs):
        var, quantile = robust_variance(a[k][:, None], d[k][:, None], kappa=1.0)
        estimate = a[k].sum() / d[k].sum()
        robust += abs(estimate - delta) <= quantile[0] * np.sqrt(var[0])
        naive += abs(estimate - delta) <= Z95 / np.sqrt(d[k].sum())
    assert 0.90 <= robust / runs <= 0.99
    assert naive / runs < 0.6


def test_without_misfit_the_interval_is_the_noise_one():
    """White windows: the sandwich is about the noise count, and the noise count (κ/Σd) is
    the floor, so the interval is no wider than the noise-only one by more than its
    quantile."""
    rng = np.random.default_rng(5)
    d = rng.uniform(0.5, 2.0, (200, 2))
    a = 0.1 * d + np.sqrt(d) * rng.normal(size=(200, 2))
    var, quantile = robust_variance(a, d, kappa=1.0)
    noise = 1.0 / d.sum(axis=0)
    assert (var >= noise * (1 - 1e-12)).all() and (var < 1.5 * noise).all()
    assert (quantile <= fixed_b_quantile_95(200, bandwidth_for(200)) + 1e-12).all()


def test_the_bandwidth_grows_with_the_episode_and_stays_inside_it():
    assert [bandwidth_for(w) for w in (1, 2, 8, 150, 6000)] == [0, 1, 6, 16, 55]


def test_a_long_episode_keeps_its_sums_in_fewer_rows_and_its_newest_windows_whole():
    from hydrofdi.monitor.findings import FINE_WINDOWS, KEPT_WINDOWS, Episode

    rng = np.random.default_rng(2)
    episode = Episode(2, np.zeros(2, bool))
    a = rng.normal(size=(5000, 2))
    d = rng.uniform(0.5, 2.0, (5000, 2))
    for k in range(5000):
        episode.add(a[k], np.diag(d[k]), 0.1 * (k + 1))
    assert len(episode.each_t) <= KEPT_WINDOWS and episode.windows == 5000
    np.testing.assert_allclose(np.sum(episode.each_a, axis=0), a.sum(axis=0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.sum(episode.each_d, axis=0), d.sum(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(np.array(episode.each_a[-FINE_WINDOWS:]), a[-FINE_WINDOWS:])
    assert episode.each_t[-1] == episode.t_last_s and sorted(episode.each_t) == episode.each_t
