"""How noisy the balances are now against just after calibration: sensor noise that rises is no fault.

The balances' alarm threshold holds for the residual spread calibration
learned (:mod:`hydrofdi.monitor.diagnosis`). If the sensors grow noisier
(a worn transducer, electrical interference, twice the noise), every g grows
with the spread and crosses the threshold with no fault. :class:`NoiseLevel`
follows the spread of the whitened residuals r̃ of each alarm balance from
the differences of consecutive windows, r̃_k − r̃_{k−1}, by the median of their
squares over the last ``RECENT_WINDOWS``: a step (a bias, a leak appearing)
moves one difference only and leaves the median where it was. Its reference
is the same median over the first ``REFERENCE_WINDOWS`` judged after
calibration. :meth:`factor` is the median over the balances of their ratios,
where it exceeds ``LEAST_RISE`` (else 1): the diagnosis multiplies the alarms'
κ by it, so g is judged against the spread the residuals have now. The median,
not the largest: noisier sensors spread every balance, while one balance's
spread also follows the motion (on healthy twin-plant runs the cap-side
continuity's alone ranged over ×0.8 to ×6 of its reference).

    level = NoiseLevel()
    kappa = healthy.alarm_kappa * level.factor(r_whitened)   # r: (windows, balances)
"""

from __future__ import annotations

from collections import deque

import numpy as np

REFERENCE_WINDOWS = 100  # 10 s of 0.1 s windows after calibration
RECENT_WINDOWS = 100
# Below this rise the median's own sampling error (about 20 % over 100 windows) and the
# motion's are taken for no change.
LEAST_RISE = 1.5


class NoiseLevel:
    """The rise of the residual spread since calibration (module docstring)."""

    def __init__(self) -> None:
        self._previous: np.ndarray | None = None
        self._reference_rows: list[np.ndarray] = []
        self.reference: np.ndarray | None = None
        self._recent: deque[np.ndarray] = deque(maxlen=RECENT_WINDOWS)
        self.last_factor = 1.0

    def factor(self, r: np.ndarray) -> float:
        """Take in the whitened residuals ``r`` (W, E) of the windows judged (all-zero rows, at
        an end stop, skipped); the factor on κ for them (1 until the reference is learned)."""
        taken = False
        for row in r:
            if not row.any():
                continue
            if self._previous is not None:
                taken = self._take(np.square(row - self._previous)) or taken
            self._previous = row
        if taken:  # the factor after the batch's last window: one median, not one a window
            self._update()
        return self.last_factor

    def _take(self, squared: np.ndarray) -> bool:
        """Keep one window's squared difference; whether it went to the recent ones."""
        if self.reference is None:
            self._reference_rows.append(squared)
            if len(self._reference_rows) >= REFERENCE_WINDOWS:
                self.reference = np.median(np.array(self._reference_rows), axis=0)
                self._reference_rows = []
            return False
        self._recent.append(squared)
        return True

    def _update(self) -> None:
        if self.reference is None or len(self._recent) < RECENT_WINDOWS // 2:
            return
        now = np.median(np.array(self._recent), axis=0)
        judged = self.reference > 0
        rise = float(np.median(now[judged] / self.reference[judged])) if judged.any() else 1.0
        self.last_factor = rise if rise > LEAST_RISE else 1.0

    def restart(self) -> None:
        """The stream jumped: the next window has no predecessor."""
        self._previous = None
