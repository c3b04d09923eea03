"""Operating changes that are no fault: a change of the external load, told from a sensor fault.

A rig picks up and sheds load all the time (a mass set on the rod, a
second actuator pushing, a spring engaged). Such a change moves the force
balance (thesis eq. 6.10) by F_0 Σ dt and the chamber pressures truly, so
the chamber continuities (eqs. 6.7, 6.8) stay closed: the orifice flows
computed from the measured pressures still match A Δx. A chamber-pressure
bias moves the force balance the same way, but opens the continuities. The
balances' alarms leave the force balance out (:mod:`hydrofdi.monitor.diagnosis`),
so a load raises none; :class:`LoadWatch` says what the force balance saw.

Over the last ``HORIZON_S`` of windows, with the load change reported so
far (``level_n``) taken out of the residuals, it fits every hypothesis of
:mod:`hydrofdi.monitor.hypotheses` alone. Where the load change
(``LOAD``, δ = ΔF_0 in N) explains the windows best of all, its g passes
the balances' threshold and |δ| is at least ``RELEVANT["F_0"]``, it emits
an ``operating-change`` event and moves ``level_n`` by δ, estimated over the
windows from where the change began (the start of greatest g)::

    {"type": "operating-change", "kind": "external-load", "t_s": 90.4, "sample": 90400,
     "force_n": 801.0, "change_n": 801.0, "interval_n": [790.0, 812.0],
     "summary": "the external load rose by 801 N (801 N more than in calibration)"}

``force_n`` is the load change since calibration, ``change_n`` since the
event before, both positive for a load that pushes against extension (the
twin's ``load_n``). The event leaves the fault state alone, and none is sent
while a fault is under way (:class:`~hydrofdi.monitor.episodes.Episodes` drops
them). A slowly growing force gives an event each time it has grown by a
relevant step.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from hydrofdi.monitor.balance_alarms import BalanceRun
from hydrofdi.monitor.diagnosis import RELEVANT, WINDOW_S, Diagnoser, glr
from hydrofdi.monitor.hypotheses import LOAD, load_index

HORIZON_S = 2.0  # the windows a load change is judged over
Z95 = 1.959964
OPERATING_CHANGE = "operating-change"  # the event's type


class LoadWatch:
    """Watches one stream's balance windows for a change of the external load (module docstring)."""

    def __init__(self, diagnoser: Diagnoser) -> None:
        self.diagnoser = diagnoser
        self.index = load_index(diagnoser.hypotheses)
        self.level_n = 0.0
        self.recent: deque[tuple[float, np.ndarray, np.ndarray]] = deque(maxlen=int(round(HORIZON_S / WINDOW_S)))
        self.pending: list[dict[str, Any]] = []

    def extend(self, run: BalanceRun) -> None:
        """Judge the windows of ``run``; an event for each load change goes to ``pending``.

        Each full horizon is judged as :meth:`_judge` does, the horizons' sums taken at once
        from running sums; only where the load may lead is :meth:`_judge` itself called (a
        window at a time cost half of ``analyze``'s time)."""
        healthy = self.diagnoser.healthy
        if self.index is None or healthy is None or not len(run.t_end_s):
            return
        width = self.recent.maxlen or 1
        windows: list[tuple[float, np.ndarray, np.ndarray]] = [*self.recent, *zip(run.t_end_s.tolist(), run.a,
                                                                                 run.gram)]
        start, first = 0, len(self.recent)  # the horizon's first window; the first new one
        while True:
            emitted = False
            for j in self._may_lead(windows, start, max(first, start + width - 1), healthy.kappa):
                self.recent.clear()
                self.recent.extend(windows[j - width + 1:j + 1])
                before = len(self.pending)
                self._judge(windows[j][0], healthy.kappa)
                if len(self.pending) > before:  # a change: judged afresh from the next window
                    start, first, emitted = j + 1, j + 1, True
                    break
            if not emitted:
                break
        self.recent.clear()
        self.recent.extend(windows[max(start, len(windows) - width):])

    def _may_lead(self, windows: list[tuple[float, np.ndarray, np.ndarray]], start: int, first_end: int,
                  kappa: float) -> list[int]:
        """The ends j >= ``first_end`` of full horizons from ``start`` on where the load leads
        and passes the threshold (with a hair of slack for rounding: :meth:`_judge` decides)."""
        k, width = self.index, self.recent.maxlen or 1
        assert k is not None
        if len(windows) - start < width or first_end >= len(windows):
            return []
        a = np.array([w[1] for w in windows[start:]])
        gram = np.array([w[2] for w in windows[start:]])
        run_a = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
        run_g = np.concatenate([np.zeros((1, *gram.shape[1:])), np.cumsum(gram, axis=0)])
        ends = np.arange(max(first_end, start + width - 1), len(windows)) - start  # local indices
        sum_a, sum_g = run_a[ends + 1] - run_a[ends + 1 - width], run_g[ends + 1] - run_g[ends + 1 - width]
        sum_a = sum_a - sum_g[:, :, k] * self.level_n
        d = np.diagonal(sum_g, axis1=1, axis2=2)
        g = np.where(self.diagnoser.impulse, 0.0, glr(sum_a, d) / kappa)
        lead = (d[:, k] > 0) & (np.argmax(g, axis=1) == k) & (g[:, k] > self.diagnoser.threshold * (1 - 1e-6))
        return [int(j) for j in ends[lead] + start]

    def _judge(self, t_end_s: float, kappa: float) -> None:
        k = self.index
        assert k is not None
        a = np.sum([item[1] for item in self.recent], axis=0)
        gram = np.sum([item[2] for item in self.recent], axis=0)
        a = a - gram[:, k] * self.level_n  # the load reported so far, taken out
        d = np.diag(gram)
        g = np.where(self.diagnoser.impulse, 0.0, glr(a, d) / kappa)
        if d[k] <= 0 or int(np.argmax(g)) != k or g[k] <= self.diagnoser.threshold:
            return
        change, information = self._since_change(k)
        if abs(change) < RELEVANT["F_0"]:
            return
        half = Z95 * float(np.sqrt(kappa / information))
        self.level_n += change
        self.pending.append({
            "type": OPERATING_CHANGE, "kind": LOAD, "t_s": t_end_s, "force_n": round(self.level_n, 1),
            "change_n": round(change, 1), "interval_n": [round(self.level_n - half, 1), round(self.level_n + half, 1)],
            "summary": f"the external load {'rose' if change > 0 else 'fell'} by {abs(change):.0f} N "
                       f"({self.level_n:+.0f} N against calibration)"})
        self.recent.clear()

    def _since_change(self, k: int) -> tuple[float, float]:
        """The load change and its Σ J̃ᵀJ̃ over the recent windows from where it began: of the
        starts in the horizon, the one that maximises its g (a step's size, not its average
        with the windows before it)."""
        a = np.array([item[1][k] - item[2][k, k] * self.level_n for item in self.recent])
        d = np.array([item[2][k, k] for item in self.recent])
        a_from, d_from = np.cumsum(a[::-1])[::-1], np.cumsum(d[::-1])[::-1]
        start = int(np.argmax(glr(a_from, d_from)))
        return float(a_from[start] / d_from[start]), float(d_from[start])

    def events(self, t_s: np.ndarray, first_index: int) -> list[dict[str, Any]]:
        """The pending events, each given the stream index of its window's last sample among the
        batch's times ``t_s`` (``first_index`` that of ``t_s[0]``); none pending after."""
        out, self.pending = self.pending, []
        for event in out:
            i = int(np.clip(np.searchsorted(t_s, event["t_s"] - 1e-9), 0, max(len(t_s) - 1, 0)))
            event["sample"] = first_index + i
        return out

    def restart(self) -> None:
        """The stream jumped: forget the windows before it (the level stays)."""
        self.recent.clear()
