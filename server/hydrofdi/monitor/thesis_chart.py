"""The thesis's chart: the cumulative velocity residual between the lines of eqs. 7.25/7.26.

Every frame carries it, whatever detector is active. The test is
:class:`hydrofdi.detect.ThesisSPRT`, verbatim. Its lines rise by θ̄ per
sample, so on a live stream (``restart=True``) the test starts afresh every
:data:`THESIS_SEGMENT_S` of stream time, one thesis-length run after another;
a file analysis (``restart=False``) runs it once over the whole recording,
exactly as written. ``ThesisChartRun.restart`` marks the first sample of each run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydrofdi.detect import DetectorTrace, ThesisSPRT

THESIS_SEGMENT_S = 2.0  # live: one thesis-length run (Figs. 8.7-8.12 are 2 s) after another


@dataclass(frozen=True)
class ThesisChartRun:
    """The chart for one batch: the test's trace, and where a new run of it began."""

    trace: DetectorTrace
    restart: np.ndarray  # bool per sample


class ThesisChart:
    """The thesis's SPRT on the velocity residual, restarted per segment when ``restart``."""

    def __init__(self, options: dict, restart: bool) -> None:
        self.test = ThesisSPRT(**options)
        self.restart = restart
        self._segment = -1
        self._started = False

    def run(self, t_s: np.ndarray, r_m_s: np.ndarray, t0_s: float) -> ThesisChartRun:
        """The chart of samples ``t_s`` with residual ``r_m_s``; ``t0_s`` is the stream's first time."""
        restarted = np.zeros(len(t_s), bool)
        if not self.restart:
            if not self._started and len(t_s):
                restarted[0], self._started = True, True
            return ThesisChartRun(self.test.run(r_m_s), restarted)
        segment = np.floor((t_s - t0_s) / THESIS_SEGMENT_S).astype(np.int64)
        cuts = [0, *(np.flatnonzero(np.diff(segment)) + 1).tolist(), len(t_s)]
        parts = []
        for lo, hi in zip(cuts, cuts[1:]):
            if segment[lo] != self._segment:
                self.test.reset()
                self._segment = int(segment[lo])
                restarted[lo] = True
            parts.append(self.test.run(r_m_s[lo:hi]))
        if len(parts) == 1:
            return ThesisChartRun(parts[0], restarted)
        trace = DetectorTrace(*(np.concatenate([getattr(p, f) for p in parts])
                                for f in ("statistic", "lower", "upper", "alarm", "decision")))
        return ThesisChartRun(trace, restarted)
