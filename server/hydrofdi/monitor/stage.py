"""What every detection stage of the monitor returns, and the helpers that hold values.

A stage judges one batch of residuals (:class:`~hydrofdi.monitor.residuals.ResidualBatch`)
at the indices of its settled samples and returns a :class:`Detection`: per
sample, the statistic and threshold to show, whether it alarmed and which
residual channel fired (or leads). Between judged samples the last values are
held (:func:`held`, :func:`held_names`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hydrofdi.monitor.residuals import ResidualBatch


@dataclass(frozen=True)
class Detection:
    """One batch's verdict, per sample."""

    statistic: np.ndarray
    threshold: np.ndarray  # NaN where nothing is judged yet
    alarm: np.ndarray  # bool
    fired: list[str]  # the channel that alarmed, else the one leading; "" before judging
    # Per sample index, the fields its fault-detected event reports instead of the stage's
    # (an alarm another test raised: its own statistic, threshold and residual).
    details: dict[int, dict[str, Any]] = field(default_factory=dict)

    @classmethod
    def silent(cls, n: int) -> Detection:
        """Nothing judged: statistic 0, no threshold, no alarm."""
        return cls(np.zeros(n), np.full(n, np.nan), np.zeros(n, bool), [""] * n)


class DetectionStage(Protocol):
    """A calibrated detection stage (block or per-sample), built by the detector registry."""

    warnings: list[str]

    @property
    def thresholds(self) -> dict[str, list[tuple[float, float]]]:
        """Per channel, (threshold from theory, threshold used) of each detector."""

    def summary(self, name: str) -> dict[str, Any]:
        """Extra calibration facts of channel ``name`` for the calibration summary."""

    def restart(self) -> None:
        """The stream jumped: forget partial work (calibration is kept)."""

    def run(self, res: ResidualBatch, idx: np.ndarray, start: int, offset: int) -> Detection:
        """Judge samples ``idx`` (settled, at or after ``start``) of ``res``; ``offset`` is the
        stream index of the batch's first sample."""


def held(values_at: np.ndarray, at: np.ndarray, n: int, before: float) -> np.ndarray:
    """Per-sample array: ``values_at[i]`` from sample ``at[i]`` on, ``before`` until the first.

    Example
    -------
    >>> held(np.array([1.0, 2.0]), np.array([1, 3]), 5, 0.5).tolist()
    [0.5, 1.0, 1.0, 2.0, 2.0]
    """
    if not len(values_at):
        return np.full(n, before)
    holder = _holder(at, n)
    return np.where(holder >= 0, values_at[np.maximum(holder, 0)], before)


def held_names(names: np.ndarray, at: np.ndarray, n: int, before: str) -> list[str]:
    """:func:`held` for channel names."""
    return [before if h < 0 else names[h] for h in _holder(at, n).tolist()]


def _holder(at: np.ndarray, n: int) -> np.ndarray:
    holder = np.full(n, -1)
    holder[at] = np.arange(len(at))
    return np.maximum.accumulate(holder)
