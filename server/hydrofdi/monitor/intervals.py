"""How sure a balances estimate is: the variance behind the diagnosis's 95 % interval.

A hypothesis's size over an episode of windows w is the least-squares

    δ̂ = Σ a_w / Σ d_w,      a_w = J̃_wᵀ r̃_w,  d_w = J̃_wᵀ J̃_w        (whitened, thesis §4.3)

If the model held exactly, the scores ψ_w = a_w − d_w δ̂ would be noise alone and
Var δ̂ = κ / Σ d (κ the residuals' long-run variance factor). On a real plant they
are not: what calibration could not explain moves with the operating point, so the
windows disagree with one δ by more than the noise, and they do so for seconds at a
time. The variance counted here is the larger of

* the noise's, κ / Σ d, and
* the sandwich (robust) one with a Bartlett kernel over ``bandwidth`` neighbouring
  windows (Newey & West 1987), Σ_l k_l Σ_w ψ_w ψ_{w−l} / (Σ d)²: the misfit of the
  episode's own windows and its window-to-window correlation,

plus the uncertainty of the calibration itself (θ₀ learned on ~100 windows, its
own sandwich covariance, :func:`theta_covariance`) where the estimate is a θ
entry moved by δ̂. The bandwidth grows with the episode (:func:`bandwidth_for`);
the quantile is the fixed-b one of the kernel estimate rather than the normal's,
so a short or strongly correlated episode is not over-trusted
(:func:`fixed_b_quantile_95`).

Example
-------
>>> scores = np.array([1.0, -1.0, 1.0, -1.0])
>>> float(hac_sum(scores, 0)), float(hac_sum(scores, 1))
(4.0, 1.0)
"""

from __future__ import annotations

import math

import numpy as np


Z95 = 1.959964
# Bandwidth: the misfit of a window follows the operating point, which a rig's command
# moves over seconds, so neighbours agree over ~1-3 s of 0.1 s windows; the rule
# ⌈BANDWIDTH_SCALE · W^(1/3)⌉ (Andrews 1991's rate) reaches 16 windows at W = 150.
BANDWIDTH_SCALE = 3.0


def bandwidth_for(windows: int) -> int:
    """Bartlett bandwidth (in windows) for a series of ``windows``, at most windows − 1.

    >>> bandwidth_for(1), bandwidth_for(8), bandwidth_for(150)
    (0, 6, 16)
    """
    if windows <= 1:
        return 0
    return int(min(windows - 1, math.ceil(BANDWIDTH_SCALE * windows ** (1 / 3))))


def hac_sum(scores: np.ndarray, bandwidth: int) -> np.ndarray:
    """Σ_{|l| ≤ L} (1 − |l|/(L+1)) Σ_w ψ_w ψ_{w−l} over axis 0 of ``scores`` (W,) or (W, ...):
    the long-run variance of Σ_w ψ_w (Bartlett kernel, never negative)."""
    s = np.asarray(scores, float)
    total = np.sum(s * s, axis=0)
    for lag in range(1, bandwidth + 1):
        total = total + 2 * (1 - lag / (bandwidth + 1)) * np.sum(s[lag:] * s[:-lag], axis=0)
    out: np.ndarray = np.maximum(total, 0.0)
    return out


def fixed_b_quantile_95(windows: int, bandwidth: int) -> float:
    """The two-sided 95 % critical value of δ̂'s t statistic with a Bartlett variance of
    bandwidth L over W windows, in the fixed-b asymptotics of Kiefer & Vogelsang (2005),
    whose polynomial fit for the Bartlett kernel is 1.96 + 2.9694 b + 0.4160 b² − 0.5324 b³,
    b = (L+1)/W: a kernel estimate from few windows is itself uncertain, and biased low
    on correlated ones, which the normal quantile ignores.

    >>> round(fixed_b_quantile_95(10**9, 0), 3), round(fixed_b_quantile_95(60, 11), 2)
    (1.96, 2.57)
    """
    b = min(1.0, (bandwidth + 1) / max(1, windows))
    return Z95 + 2.9694 * b + 0.4160 * b**2 - 0.5324 * b**3


def robust_variance(a_windows: np.ndarray, d_windows: np.ndarray, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """Per hypothesis: Var δ̂ (module docstring) and the 95 % quantile its interval takes
    (:func:`fixed_b_quantile_95` where the sandwich counts, else the normal's), from the
    windows' a and d (W, H). Where Σ d = 0 the variance is infinite."""
    a, d = np.atleast_2d(a_windows), np.atleast_2d(d_windows)
    windows = a.shape[0]
    total_d = d.sum(axis=0)
    delta = np.divide(a.sum(axis=0), total_d, out=np.zeros(a.shape[1]), where=total_d > 0)
    bandwidth = bandwidth_for(windows)
    psi = a - d * delta
    sandwich = hac_sum(psi, bandwidth)
    noise = kappa * total_d
    var = np.full(a.shape[1], np.inf)
    np.divide(np.maximum(sandwich, noise), total_d ** 2, out=var, where=total_d > 0)
    quantile = np.where(sandwich > noise, fixed_b_quantile_95(windows, bandwidth), Z95)
    return var, quantile


def theta_covariance(z: np.ndarray, residual: np.ndarray, regularised_inverse: np.ndarray) -> np.ndarray:
    """Sandwich covariance of a ridge least-squares fit θ̂ over W windows: rows ``z`` (W, P),
    fit residuals (W,), (ZᵀZ + R)⁻¹ (P, P); the meat is :func:`hac_sum` of the scores
    z_w r_w, so the windows' correlation counts."""
    scores = z * residual[:, None]
    bandwidth = bandwidth_for(len(residual))
    meat = scores.T @ scores
    for lag in range(1, bandwidth + 1):
        cross = scores[lag:].T @ scores[:-lag]
        meat = meat + (1 - lag / (bandwidth + 1)) * (cross + cross.T)
    cov: np.ndarray = regularised_inverse @ meat @ regularised_inverse
    return cov
