"""What a healthy residual looks like at each operating point.

On a real rig the observer's model never matches the plant exactly, so even a
healthy residual is not zero (thesis §8.4, Fig. 8.16: the residual sum drifts
without a fault). The offset depends on where the actuator is operating: a
few percent error in the orifice coefficient shifts the velocity residual in
proportion to the valve opening, with a different factor for extension and
retraction. A detector that compares against one global mean then sees every
command reversal as a "fault".

:class:`RegimeBaseline` learns, from fault-free data, the residual's mean as a
function of the valve command,

    r̄(u, v) = b0 + b1·max(u, 0) + b2·min(u, 0) + b3·max(v, 0) + b4·min(v, 0),

(one line per spool direction in the command and in the measured velocity:
eqs. 6.1/6.2 are linear in the opening, and a wrong orifice coefficient or
area shows in proportion to the flow) by ridge-regularised least squares, so
operating points never seen during calibration are interpolated sensibly.
Detectors then judge r − r̄(u, v).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def features(u_v: np.ndarray, v_m_s: np.ndarray) -> np.ndarray:
    """Columns [1, v⁺, v⁻] of the baseline regression (m/s)."""
    v = np.asarray(v_m_s, float)
    return np.column_stack([np.ones_like(v), np.maximum(v, 0.0), np.minimum(v, 0.0)])


@dataclass(frozen=True)
class RegimeBaseline:
    """Coefficients [b0, b1, b2 (per V), b3, b4 (per m/s)] in residual units."""

    coefficients: tuple[float, ...]

    @classmethod
    def fit(cls, u_v: np.ndarray, v_m_s: np.ndarray, residual: np.ndarray,
            ridge: float = 1e-6) -> "RegimeBaseline":
        """Least squares of ``residual`` on :func:`features`; ``ridge`` (relative to
        each column's scale) keeps it defined when calibration saw one direction only."""
        x = features(u_v, v_m_s)
        scale = np.maximum(np.mean(x * x, axis=0), 1e-12)
        gram = x.T @ x + ridge * len(x) * np.diag(scale)
        beta = np.linalg.solve(gram, x.T @ np.asarray(residual, float))
        return cls(tuple(float(b) for b in beta))

    @classmethod
    def zero(cls) -> "RegimeBaseline":
        return cls((0.0,) * 3)

    def predict(self, u_v: np.ndarray, v_m_s: np.ndarray) -> np.ndarray:
        return features(u_v, v_m_s) @ np.asarray(self.coefficients)

    def to_dict(self) -> dict:
        names = ("b0", "per_v_extend", "per_v_retract")
        return dict(zip(names, self.coefficients))
