"""The valve as calibration finds it: the spool's time constant and a dead band.

The chamber balances (:mod:`hydrofdi.model.balances`, eqs. 6.7/6.8) compute the
orifice flows from the spool position x_sp, which eq. 6.9 filters from the
command u with the model's time constant τ. A spool slower than its data
sheet, or a valve whose overlap keeps it shut below a dead band d, makes those
flows wrong in every transient; calibration then learns a misfit several times
the noise and the small faults hide under it. Both are learned here instead,
on the calibration windows themselves:

    u_eff = sign(u)·max(|u| − d, 0),    τ_learned = factor · τ_model,

chosen as the pair whose θ₀ fit leaves the least healthy misfit of the
chamber balances, var(r_A) + var(r_B), searched over :data:`SPOOL_GRID` (with a
parabolic step between its best neighbours) and :data:`DEAD_BAND_GRID_V`, one
after the other. Over τ the misfit has a sharp minimum at the truth (on the
study's plant 1.5 times slower: 9.8, 5.0, 1.4, 5.1 ·10⁻⁷ m³/s at factors 1, 1.25,
1.5, 1.75), so a grid is enough. A value is taken only where it fits better than
the model's by :data:`BETTER`, so a valve close to the model's keeps the model's
values.

Use: a :class:`CalibrationRecord` keeps the samples of the calibration windows
(``keep``); :func:`learn_valve` returns the :class:`Valve`; ``record.rows(valve)``
gives the balances' rows with it, and :func:`spool_positions_with` the spool
positions of any later samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hydrofdi.model.balances import spool_positions, window_rows
from hydrofdi.model.params import Params

# Spool time constant / the model's, and valve dead bands (V), tried in calibration.
SPOOL_GRID = (0.7, 0.85, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5)
DEAD_BAND_GRID_V = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4)
# A learned value replaces the model's only where it leaves less than this fraction of the
# misfit's variance with the model's valve. A spool within a few per cent of the model's is
# kept: the twin's (1.05 times) fits at 1.03 with 0.64 (thesis-sim) and 0.86 (thesis-rig) of
# the variance, and taking that made the intervals narrower still without naming any fault
# better. A spool 1.5 times slower leaves 0.03 to 0.11 of it, a 0.2 V dead band 1e-4.
BETTER = 0.5
# A dead band must do better still: on the thesis's own simulated rig (no dead band) a
# 0.05 V band left 0.41 of the variance, from the start-up transients it smooths, and the
# balances then alarmed at every restart from rest; a real 0.2 V band leaves 1e-4.
DEAD_BAND_BETTER = 0.2
# The calibration warns of a learned τ further than this from the model's, or of any dead band.
NOTE_FACTOR = 0.1

Rows = dict[str, tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Valve:
    """The valve the balances use: τ as a factor of the model's, the dead band (V), and the
    chamber balances' healthy misfit (m³/s, their summed variance's root) with it and with
    the model's valve (None where nothing was learned)."""

    spool_factor: float = 1.0
    dead_band_v: float = 0.0
    misfit_m3_s: float | None = None
    model_misfit_m3_s: float | None = None

    def time_constant_s(self, params: Params) -> float:
        """The spool time constant (s) of eq. 6.9 the balances use."""
        return float(params.spool_time_constant_s * self.spool_factor)

    def summary(self, params: Params) -> dict[str, float | None]:
        """What the calibration summary reports."""
        return {"spool_time_constant_s": self.time_constant_s(params), "spool_factor": self.spool_factor,
                "dead_band_v": self.dead_band_v, "misfit_m3_s": self.misfit_m3_s,
                "model_misfit_m3_s": self.model_misfit_m3_s}

    def note(self, params: Params) -> str | None:
        """A warning that says what calibration learned of the valve, None where it is the
        model's within :data:`NOTE_FACTOR`."""
        near = abs(self.spool_factor - 1.0) <= NOTE_FACTOR and self.dead_band_v == 0.0
        if near or self.misfit_m3_s is None or self.model_misfit_m3_s is None:
            return None
        return (f"the valve is not the model's: calibration learned a spool time constant of "
                f"{self.time_constant_s(params) * 1e3:.1f} ms ({self.spool_factor:.2f} x the model's) and a dead "
                f"band of {self.dead_band_v:.2f} V, which fit the chamber balances "
                f"{self.model_misfit_m3_s / self.misfit_m3_s:.1f} x better; the balances use them")


def spool_positions_with(u_v: np.ndarray, params: Params, valve: Valve, x_sp0: float) -> np.ndarray:
    """Spool positions (m) of eq. 6.9 with ``valve``'s τ, the command reduced by its dead band."""
    u = np.asarray(u_v, float)
    if valve.dead_band_v > 0.0:
        u = np.sign(u) * np.maximum(np.abs(u) - valve.dead_band_v, 0.0)
    return spool_positions(u, params.replace(spool_time_constant_s=valve.time_constant_s(params)), x_sp0)


def start_position(u0_v: float, params: Params, valve: Valve) -> float:
    """The spool position (m) a stream is assumed to start from: k_sp·u_eff of its first sample."""
    u = float(np.sign(u0_v) * max(abs(u0_v) - valve.dead_band_v, 0.0))
    return params.spool_gain_m_v * u


@dataclass
class _Chunk:
    s: dict[str, np.ndarray]  # t and the channels, length W·n + 1
    u: np.ndarray
    v: np.ndarray
    inside: np.ndarray  # per window: kept for the fit
    restarted: bool  # the spool restarted at this chunk's first sample


@dataclass
class CalibrationRecord:
    """The samples of the calibration windows, in order, to close the balances with any valve."""

    params: Params
    n: int
    equations: tuple[str, ...]
    chunks: list[_Chunk] = field(default_factory=list)

    def keep(self, s: dict[str, np.ndarray], u_v: np.ndarray, v: np.ndarray, inside: np.ndarray,
             restarted: bool) -> None:
        """Keep one cut of windows (``inside`` marks those the fit uses). Cuts that follow each
        other share their end sample; ``restarted`` says the spool restarted at this one. A cut
        without such windows replaces one such before it (the spool then restarts at its first
        sample, as after a gap), so that a window that never closes holds one at most."""
        if self.chunks and not self.chunks[-1].inside.any() and not np.any(inside):
            self.chunks.pop()
            restarted = True
        self.chunks.append(_Chunk({k: np.array(x) for k, x in s.items()}, np.array(u_v), np.array(v),
                                  np.array(inside), restarted))

    @property
    def windows(self) -> int:
        """How many windows the fit would use."""
        return int(sum(c.inside.sum() for c in self.chunks))

    def rows(self, valve: Valve) -> Rows:
        """The balances' rows ``(y, φ)`` of the kept windows with ``valve``'s spool."""
        parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {e: [] for e in self.equations}
        x_sp_end = 0.0
        for i, c in enumerate(self.chunks):
            start = start_position(float(c.u[0]), self.params, valve) if c.restarted or i == 0 else x_sp_end
            x_sp = spool_positions_with(c.u, self.params, valve, start)
            x_sp_end = float(x_sp[-1])
            if not c.inside.any():
                continue
            rows = window_rows(c.s, x_sp, c.v, self.params, self.n, self.equations)
            for e in self.equations:
                parts[e].append((rows[e][0][c.inside], rows[e][1][c.inside]))
        return {e: (np.concatenate([p[0] for p in ps]), np.vstack([p[1] for p in ps]))
                for e, ps in parts.items()}


def learn_valve(record: CalibrationRecord, misfit: Callable[[Rows], float]) -> Valve:
    """The valve whose rows leave the least ``misfit`` (see the module docstring): τ over
    :data:`SPOOL_GRID` with the model's dead band 0, then the dead band at that τ, then τ
    again at that dead band. The model's valve where no balance sees the spool."""
    if not {"A", "B"} & set(record.equations):
        return Valve()
    cache: dict[tuple[float, float], float] = {}

    def cost(factor: float, band: float) -> float:
        key = (round(factor, 4), band)
        if key not in cache:
            cache[key] = misfit(record.rows(Valve(key[0], band)))
        return cache[key]

    model = cost(1.0, 0.0)
    factor = _best_factor(cost, 0.0, model)
    band = min(DEAD_BAND_GRID_V, key=lambda d: cost(factor, d))
    if band and cost(factor, band) > DEAD_BAND_BETTER * cost(factor, 0.0):
        band = 0.0
    if band:
        factor = _best_factor(cost, band, cost(1.0, band))
    return Valve(factor, band, float(np.sqrt(cost(factor, band))), float(np.sqrt(model)))


def _best_factor(cost: Callable[[float, float], float], band: float, at_model: float) -> float:
    """The τ factor of least cost at dead band ``band``: the grid's best, refined by the vertex
    of the parabola through it and its neighbours (in log τ) where that fits better; 1.0
    unless the best beats the model's τ by :data:`BETTER`."""
    costs = [cost(f, band) for f in SPOOL_GRID]
    k = int(np.argmin(costs))
    best = SPOOL_GRID[k]
    if 0 < k < len(SPOOL_GRID) - 1:
        x = np.log(SPOOL_GRID[k - 1:k + 2])
        y = np.array(costs[k - 1:k + 2])
        a, b, _ = np.polyfit(x, y, 2)
        if a > 0:
            vertex = float(np.exp(np.clip(-b / (2 * a), x[0], x[2])))
            if cost(vertex, band) < costs[k]:
                best = round(vertex, 4)
    return best if cost(best, band) < BETTER * at_model else 1.0


def chamber_misfit(covariance: np.ndarray, equations: tuple[str, ...]) -> float:
    """var(r_A) + var(r_B) (m⁶/s²) from the balances' residual covariance Σ."""
    return float(sum(covariance[equations.index(e), equations.index(e)] for e in ("A", "B") if e in equations))
