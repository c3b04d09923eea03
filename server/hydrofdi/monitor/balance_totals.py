"""The balances' evidence summed over a span, whether or not anything alarms: what a
rig's health points are sized from (``hydrofdi.rigs.health``).

Each window the balances judge gives, per hypothesis f, a = J̃_fᵀr̃ and d = J̃_fᵀJ̃_f
(:mod:`hydrofdi.monitor.diagnosis`); over a span the least-squares change of f's
parameter, with every other parameter at its healthy value, is δ̂_f = Σa / Σd with
standard error √(κ / Σd), as a fault episode's size is. A :class:`BalanceTotals` keeps
those sums from the last :meth:`~BalanceTotals.take` on.

Example
-------
>>> import numpy as np
>>> totals = BalanceTotals()
>>> totals.add(np.array([[5.0], [11.0]]), np.array([[[2.0]], [[6.0]]]), [0.1, 0.2])
>>> span = totals.take()
>>> span.windows, span.a.tolist(), span.d.tolist(), span.t_s
(2, [16.0], [8.0], (0.0, 0.2))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydrofdi.monitor.diagnosis import WINDOW_S


@dataclass(frozen=True)
class BalanceSpan:
    """Σa and Σd (one entry per hypothesis) over ``windows`` windows spanning ``t_s`` =
    (first window's start, last window's end), s."""

    a: np.ndarray
    d: np.ndarray
    windows: int
    t_s: tuple[float, float]

    @property
    def duration_s(self) -> float:
        return self.t_s[1] - self.t_s[0]


class BalanceTotals:
    """Sums of the judged windows' evidence since the last :meth:`take` (module docstring)."""

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self._a: np.ndarray | None = None
        self._d: np.ndarray | None = None
        self._windows = 0
        self._t: tuple[float, float] | None = None

    def add(self, a: np.ndarray, gram: np.ndarray, t_end_s: np.ndarray | list[float]) -> None:
        """Add the windows of one balance run: a (W, H), J̃ᵀJ̃ (W, H, H), their end times (s).
        Windows that carry no evidence (at an end stop: d = 0 throughout) still count in time."""
        t = np.asarray(t_end_s, float)
        if not len(t):
            return
        diagonal = np.diagonal(gram, 0, 1, 2)  # (W, H), a view
        d, a_sum = diagonal.sum(axis=0), a.sum(axis=0)
        self._a = a_sum if self._a is None else self._a + a_sum
        self._d = d if self._d is None else self._d + d
        self._windows += int(np.count_nonzero(diagonal.any(axis=1)))
        first = float(t[0]) - WINDOW_S
        self._t = (first if self._t is None else self._t[0], float(t[-1]))

    @property
    def duration_s(self) -> float:
        """The time the sums span so far, s (0 before any window)."""
        return 0.0 if self._t is None else self._t[1] - self._t[0]

    def take(self) -> BalanceSpan | None:
        """The sums so far (None if no window was judged), and start again."""
        if self._a is None or self._d is None or self._t is None:
            return None
        span = BalanceSpan(self._a, self._d, self._windows, (round(self._t[0], 9), self._t[1]))
        self._reset()
        return span
