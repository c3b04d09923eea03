"""The stream's fault state: ``calibrating``, ``normal`` or ``fault``, and its events.

The state turns to ``fault`` at the first alarm (event ``fault-detected``,
naming the residual channel that fired, or ``balances`` for the diagnosis's balance
equations, whose event carries their GLR g, its threshold and the strongest hypothesis's
change in its own unit, ``residual_unit``) and back to ``normal`` once
``clear_after_s`` has passed without an alarm (event ``fault-cleared``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrofdi.monitor.stage import Detection

STATES = ("calibrating", "normal", "fault")


@dataclass(frozen=True)
class StateRun:
    """The state of every sample of a batch and the events it raised, in time order."""

    states: list[str]
    events: list[dict[str, Any]]


class FaultState:
    """See the module docstring; ``since_t_s`` is when the current state began (None at start)."""

    def __init__(self, clear_after_s: float) -> None:
        self.clear_after_s = clear_after_s
        self.state = "calibrating"
        self.since_t_s: float | None = None
        self.fault_channel = ""
        self.last_statistic, self.last_threshold, self.last_fired = 0.0, math.nan, ""
        self._last_alarm_t = -math.inf

    def calibrated(self) -> None:
        """Calibration is done (or not needed): ``calibrating`` becomes ``normal``."""
        if self.state == "calibrating":
            self.state, self.since_t_s = "normal", None

    def advance(self, t_s: np.ndarray, detection: Detection, first_index: int,
                residuals: dict[str, np.ndarray]) -> StateRun:
        """Step through a batch's alarms; ``first_index`` is the stream index of ``t_s[0]``."""
        t, alarm, fired = t_s, detection.alarm, detection.fired
        states = [self.state] * len(t)
        events: list[dict[str, Any]] = []
        cursor = 0
        for i in np.flatnonzero(alarm).tolist() + [None]:
            stop = len(t) if i is None else i
            if self.state == "fault":  # clear between alarms once clear_after_s passed without one
                j = int(np.searchsorted(t, self._last_alarm_t + self.clear_after_s))
                if cursor <= j < stop:
                    states[cursor:j] = ["fault"] * (j - cursor)
                    self.state, self.since_t_s = "normal", float(t[j])
                    events.append({"type": "fault-cleared", "t_s": float(t[j]), "sample": first_index + j})
                    cursor = j
            states[cursor:stop] = [self.state] * (stop - cursor)
            if i is None:
                break
            if self.state != "fault":
                self.state, self.since_t_s = "fault", float(t[i])
                self.fault_channel = fired[i]
                events.append({"type": "fault-detected", "t_s": float(t[i]), "sample": first_index + i,
                               "channel": fired[i], "residual": float(residuals.get(fired[i], residuals["v"])[i]),
                               "statistic": float(detection.statistic[i]),
                               "threshold": float(detection.threshold[i]), **detection.details.get(i, {})})
            self._last_alarm_t = float(t[i])
            states[i] = "fault"
            cursor = i + 1
        if len(t):
            self.last_statistic = float(detection.statistic[-1])
            self.last_threshold = float(detection.threshold[-1])
            self.last_fired = fired[-1]
        return StateRun(states, events)

    def forget_shown(self) -> None:
        """Another detector took over: what the old one showed is not held any longer."""
        self.last_statistic, self.last_threshold, self.last_fired = 0.0, math.nan, ""

    def held(self, n: int) -> Detection:
        """What was shown last, held over ``n`` samples nothing judged."""
        return Detection(np.full(n, self.last_statistic), np.full(n, self.last_threshold),
                         np.zeros(n, bool), [self.last_fired] * n)

    def to_dict(self) -> dict[str, Any]:
        """The state fields of ``GET /api/streams/{id}/state``."""
        threshold = self.last_threshold
        return {"state": self.state, "since_t_s": self.since_t_s, "statistic": self.last_statistic,
                "threshold": None if not math.isfinite(threshold) else threshold,
                "channel": (self.fault_channel if self.state == "fault" else self.last_fired) or None}
