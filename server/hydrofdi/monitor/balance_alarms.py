"""What the diagnosis's balances hand the rest of the monitor for each run of windows.

:class:`BalanceRun` holds the windows one ``Diagnoser.run`` judged (their whitened
evidence, for the episodes of ``episodes.py``) and its :class:`BalanceAlarm` s, the
windows whose statistic passed the threshold, each with what its ``fault-detected``
event reports (``detection.py``): the GLR g, the threshold, and the change δ̂ of the
hypothesis whose g it is, in that change's own unit (:func:`change_unit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydrofdi.monitor.hypotheses import Hypothesis

# The unit of a hypothesis's change δ, by parameter (a bias: its reading's; a gain: relative
# to the reading; β: the change of b = 1/β).
CHANGE_UNITS = {"p_s": "Pa", "C_i": "m^3/(s*Pa)", "C_o": "m^3/(s*Pa)", "beta": "1/Pa", "f_d": "N*s/m",
                "gain": "1"}
BIAS_UNITS = {"v": "m/s", "x": "m", "p_a": "Pa", "p_b": "Pa", "p_s": "Pa"}


def change_unit(hyp: Hypothesis) -> str:
    """The unit of ``hyp``'s change δ.

    >>> change_unit(Hypothesis("pressure-sensor", "p_a", "bias")), change_unit(Hypothesis("bulk-modulus", None, "beta"))
    ('Pa', '1/Pa')
    """
    return BIAS_UNITS[hyp.sensor] if hyp.parameter == "bias" and hyp.sensor else CHANGE_UNITS[hyp.parameter]


@dataclass(frozen=True)
class BalanceAlarm:
    """A window whose statistic passed the threshold: its end ``t_s``, the GLR ``g`` and the
    ``threshold`` (a χ²₁ quantile, ``diagnosis.threshold_for``), the ``hypothesis`` whose g it is
    (:attr:`Hypothesis.key`) and its change δ̂ over that horizon, ``residual`` in ``unit``."""

    t_s: float
    g: float
    threshold: float
    hypothesis: str
    residual: float
    unit: str


@dataclass(frozen=True)
class BalanceRun:
    """The windows one :meth:`Diagnoser.run` judged, one row each: their end times (s), the
    whitened evidence a = J̃ᵀr̃ (W, H) and J̃ᵀJ̃ (W, H, H); and each window whose largest g
    passed the threshold (the balances' alarms)."""

    t_end_s: np.ndarray
    a: np.ndarray
    gram: np.ndarray
    alarms: list[BalanceAlarm]

    @classmethod
    def nothing(cls, hypotheses: int) -> BalanceRun:
        """No window judged."""
        return cls(np.zeros(0), np.zeros((0, hypotheses)), np.zeros((0, hypotheses, hypotheses)), [])
