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

    r̄(u) = b0 + b1·max(u, 0) + b2·min(u, 0),

(one line per spool direction, eqs. 6.1/6.2 being linear in the opening) by
ridge-regularised least squares, so commands never seen during calibration
are interpolated sensibly. Detectors then judge r − r̄(u).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def features(u_v: np.ndarray) -> np.ndarray:
    """Columns [1, u⁺, u⁻] of the baseline regression (u in V)."""
    u = np.asarray(u_v, float)
    return np.column_stack([np.ones_like(u), np.maximum(u, 0.0), np.minimum(u, 0.0)])


@dataclass(frozen=True)
class RegimeBaseline:
    """Coefficients [b0 (residual unit), b1, b2 (residual unit per V)]."""

    coefficients: tuple[float, float, float]

    @classmethod
    def fit(cls, u_v: np.ndarray, residual: np.ndarray, ridge: float = 1e-6) -> "RegimeBaseline":
        """Least squares of ``residual`` on :func:`features` (``ridge`` keeps the
        fit defined when calibration saw only one direction)."""
        x = features(u_v)
        scale = max(float(np.mean(x * x)), 1e-12)
        gram = x.T @ x + ridge * scale * len(x) * np.eye(3)
        beta = np.linalg.solve(gram, x.T @ np.asarray(residual, float))
        return cls(tuple(float(b) for b in beta))

    def predict(self, u_v: np.ndarray) -> np.ndarray:
        b0, b1, b2 = self.coefficients
        u = np.asarray(u_v, float)
        return b0 + b1 * np.maximum(u, 0.0) + b2 * np.minimum(u, 0.0)

    def to_dict(self) -> dict:
        return {"b0": self.coefficients[0], "b_extend": self.coefficients[1],
                "b_retract": self.coefficients[2]}
