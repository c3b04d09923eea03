"""The thesis's chart: the cumulative velocity residual between the lines of eqs. 7.25/7.26.

Every frame carries it, whatever detector is active. The test is
:class:`hydrofdi.detect.ThesisSPRT`, verbatim (lines, slope and rule); what
it is fed is the *reading* of the thesis's residual, :data:`THESIS_RESIDUAL`:
the velocity residual in a unit and with a sign that the thesis leaves open
(§8.2 says "observed minus measured", §8.4 "measured minus observed", and
neither names the unit). ``bench/reproduce_search.py`` tried every
combination on Figs. 8.8a-8.18; docs/decisions/011-thesis-reading.md
shows the table behind the choice.

The chart reads like the thesis's Figs. 8.7-8.18, in *passes*: a pass starts
with a lead-in (the samples where the observer still converges, as the 0.5 s
:data:`THESIS_LEAD_S` ``hydrofdi reproduce`` lets the plant run before its
iteration 1; none for a thesis run restarted from rest), then the sum
and both lines run from m = 1, and the first sample where the sum reaches the
upper line is the pass's one "fault" decision (the sum goes on, as in the
figures). A pass lasts :data:`RIG_PASS_S` after its lead-in; a live stream
also starts one at every observer restart, so a looped thesis scenario's pass
is one loop, the scenario's own length. ``ThesisChartRun.restart`` marks the
first sample of each pass.

On a rig with noise the test as written decides "fault" in most passes of
healthy data (its σ and θ are the thesis's simulation's, not the rig's); the
page says so beside the chart instead of reading those decisions as alarms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrofdi.detect import DetectorTrace, ThesisSPRT
from hydrofdi.errors import ParameterError
from hydrofdi.model.compiled import njit

#: Velocity residual units the thesis's test may be read in: factor from m/s.
RESIDUAL_UNITS: dict[str, float] = {"m/s": 1.0, "cm/s": 100.0, "mm/s": 1000.0}
#: How the residual enters the sum: the two signs the thesis writes, or its magnitude.
RESIDUAL_SIGNS: dict[str, str] = {
    "measured-observed": "e = v_measured − v_observed (§8.4's wording)",
    "observed-measured": "e = v_observed − v_measured (§8.2's wording)",
    "magnitude": "e = |v_measured − v_observed| (either wording; a fault of either direction adds up)",
}


@dataclass(frozen=True)
class ResidualReading:
    """How the velocity residual (m/s, measured − observed) is fed to the thesis's test."""

    unit: str = "cm/s"
    sign: str = "magnitude"

    def __post_init__(self) -> None:
        if self.unit not in RESIDUAL_UNITS:
            raise ParameterError("unit", self.unit, f"one of {', '.join(RESIDUAL_UNITS)}")
        if self.sign not in RESIDUAL_SIGNS:
            raise ParameterError("sign", self.sign, f"one of {', '.join(RESIDUAL_SIGNS)}")

    def apply(self, r_m_s: np.ndarray) -> np.ndarray:
        """The test's input e_k from the velocity residual ``r_m_s`` (measured − observed, m/s)."""
        e: np.ndarray = np.asarray(r_m_s, float) * RESIDUAL_UNITS[self.unit]
        if self.sign == "observed-measured":
            return -e
        return np.abs(e) if self.sign == "magnitude" else e

    def describe(self) -> str:
        """One line for chart subtitles and reports."""
        what = {"measured-observed": "measured − observed", "observed-measured": "observed − measured",
                "magnitude": "|measured − observed|"}[self.sign]
        return f"Σ {what} velocity, {self.unit}"


#: The reading the product uses (chosen by the search, docs/decisions/011-thesis-reading.md).
THESIS_RESIDUAL = ResidualReading("cm/s", "magnitude")


#: The lead-in of ``hydrofdi reproduce``'s reading, s: the plant runs this long before the test's
#: iteration 1. Live and in a file the lead-in is the observer's start-up (the monitor's
#: ``startup_s``, also 0.5 s, and again after each restart that pauses detection).
THESIS_LEAD_S = 0.5
#: A pass's length on a rig, s: the test starts afresh this often (and at every observer restart,
#: so a looped thesis scenario's pass is one loop, the scenario's own length).
RIG_PASS_S = 10.0


@dataclass(frozen=True)
class ThesisChartRun:
    """The chart for one batch: the test's trace, and where a new pass of it began."""

    trace: DetectorTrace
    restart: np.ndarray  # bool per sample: the first sample of a pass


@njit(cache=True)
def _pass_kernel(x: np.ndarray, lead_in: np.ndarray, carry: np.ndarray, h_low: float, h_high: float,
                 slope: float, length: int, out_s: np.ndarray, out_lo: np.ndarray, out_hi: np.ndarray,
                 out_alarm: np.ndarray, out_dec: np.ndarray, out_restart: np.ndarray) -> None:
    """Eqs. 7.25/7.26 with the thesis's rule over passes of ``length`` samples after a lead-in.

    A pass's lead-in is its first samples where ``lead_in`` holds (NaN: no sum, no lines);
    then the sum and both lines run from m = 1, and the first sample where the sum reaches
    the upper line is the pass's one decision of "fault" (``out_alarm``). ``carry`` =
    [sum, m, decided, new pass pending] is updated in place.
    """
    total, m, decided, pending = carry[0], carry[1], carry[2], carry[3]
    for i in range(x.shape[0]):
        out_restart[i] = pending != 0.0
        if pending != 0.0:
            total, m, decided, pending = 0.0, 0.0, 0.0, 0.0
        out_alarm[i] = False
        out_dec[i] = 0
        if m == 0.0 and lead_in[i]:
            out_s[i] = np.nan
            out_lo[i] = np.nan
            out_hi[i] = np.nan
            continue
        total += x[i]
        m += 1.0
        lo = h_low + m * slope
        hi = h_high + m * slope
        out_s[i] = total
        out_lo[i] = lo
        out_hi[i] = hi
        if total >= hi:
            out_dec[i] = 1
            if decided == 0.0:
                out_alarm[i] = True
                decided = 1.0
        elif total <= lo:
            out_dec[i] = -1
        if m >= length:
            pending = 1.0
    carry[0], carry[1], carry[2], carry[3] = total, m, decided, pending


def lead_in(t_s: np.ndarray, paused: np.ndarray, calibration: Any) -> np.ndarray:
    """Where the observer still converges: ``paused`` (after a restart), and the stream's
    first ``calibration.startup_s`` from ``calibration.t0_s`` (the batch's first t if unset)."""
    t0_s = float(calibration.t0_s if calibration.t0_s is not None else t_s[0])
    lead: np.ndarray = np.asarray(paused, bool) | (np.asarray(t_s) < t0_s + float(calibration.startup_s))
    return lead


class ThesisChart:
    """The thesis's SPRT on the read residual, in passes (module docstring).

    Parameters
    ----------
    options : the thesis test's α, β, σ, θ0, θ1 (:class:`~hydrofdi.detect.ThesisSPRT`).
    restart : whether :meth:`new_pass` (called at an observer restart) starts a new pass
        (live); a file's analysis passes False and its passes follow the clock only.
    reading : how the velocity residual is fed to the test.
    sample_rate_hz, pass_s : the samples' rate and a pass's length after its lead-in.
    """

    def __init__(self, options: dict[str, Any], restart: bool, reading: ResidualReading = THESIS_RESIDUAL,
                 sample_rate_hz: float = 1000.0, pass_s: float = RIG_PASS_S) -> None:
        if not pass_s > 0.0:
            raise ParameterError("pass_s", pass_s, "a pass longer than 0 s")
        self.test = ThesisSPRT(**options)
        self.restart = restart
        self.reading = reading
        self.pass_s = pass_s
        self._length = max(1, int(round(pass_s * sample_rate_hz)))
        self._carry = np.array([0.0, 0.0, 0.0, 1.0])  # the first sample starts a pass

    def new_pass(self) -> None:
        """The rig started over (an observer restart): with ``restart``, the next sample begins a pass."""
        if self.restart:
            self._carry[3] = 1.0

    def describe(self) -> dict[str, Any]:
        """The chart's reading and pass length, for the page and the API."""
        return {"reading": self.reading.describe(), "unit": self.reading.unit, "pass_s": self.pass_s,
                "restarts_with_observer": self.restart}

    def run(self, t_s: np.ndarray, r_m_s: np.ndarray, t0_s: float | None = None,
            lead_in: np.ndarray | None = None) -> ThesisChartRun:
        """The chart of samples ``t_s`` with velocity residual ``r_m_s`` (m/s, measured − observed).

        ``lead_in`` (bool per sample, default none): where the observer is still converging;
        a pass's first such samples are its lead-in. ``t0_s`` is accepted for callers of the
        earlier segmented chart and not needed any more.
        """
        e = np.ascontiguousarray(self.reading.apply(r_m_s))
        n = len(e)
        lead = np.zeros(n, np.bool_) if lead_in is None else np.ascontiguousarray(lead_in, np.bool_)
        test = self.test
        total, lower, upper = np.empty(n), np.empty(n), np.empty(n)
        alarm, decision, restarted = np.empty(n, np.bool_), np.empty(n, np.int8), np.empty(n, np.bool_)
        _pass_kernel(e, lead, self._carry, min(test.h0, test.h1), max(test.h0, test.h1), test.slope,
                     self._length, total, lower, upper, alarm, decision, restarted)
        return ThesisChartRun(DetectorTrace(total, lower, upper, alarm, decision), restarted)
