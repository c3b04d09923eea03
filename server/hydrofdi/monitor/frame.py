"""What the monitor hands out per batch: the chart and decision data of each sample."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Frame:
    """What one batch produced; arrays are per accepted sample."""

    t_s: np.ndarray
    u_v: np.ndarray
    measured: dict[str, np.ndarray]  # v (or its estimate), p_a, p_b where recorded
    observed: dict[str, np.ndarray]  # v, p_a, p_b, x_sp from the observer
    residuals: dict[str, np.ndarray]
    residual_sum: np.ndarray
    line_lower: np.ndarray
    line_upper: np.ndarray
    statistic: np.ndarray
    threshold: np.ndarray
    alarm: np.ndarray
    fired: list[str]  # per sample: the channel whose detector leads ("" when calibrating)
    state: list[str]
    events: list[dict] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_s)

    def to_json(self) -> dict:
        """A JSON-ready dict (NaN -> None) for WebSocket frames."""
        def listed(a: np.ndarray) -> list:
            return [None if not math.isfinite(x) else x for x in a.tolist()]

        out = {"t": self.t_s.tolist(), "u": self.u_v.tolist()}
        for name in ("v", "p_a", "p_b"):
            out[f"{name}_measured"] = listed(self.measured[name]) if name in self.measured else None
            out[f"{name}_observed"] = listed(self.observed[name])
        out.update(residual=listed(self.residuals["v"]), residual_sum=listed(self.residual_sum),
                   line_lower=listed(self.line_lower), line_upper=listed(self.line_upper),
                   statistic=listed(self.statistic), threshold=listed(self.threshold),
                   alarm=self.alarm.tolist(), channel=self.fired, decision=self.state,
                   events=self.events, dropped=self.dropped)
        return out

    @classmethod
    def empty(cls, dropped: dict[str, int]) -> "Frame":
        e = np.empty(0)
        return cls(e, e, {}, {"v": e, "p_a": e, "p_b": e, "x_sp": e}, {"v": e}, e, e, e, e, e,
                   np.empty(0, bool), [], [], [], dropped)
