"""The detector contract: one residual in, one small frozen result out.

Every detector of :mod:`hydrofdi.detect` is a :class:`Detector`: a small
streaming object in the style of river's drift detectors. Hyperparameters are
public and validated in ``__init__``; state is private; :meth:`Detector.update`
takes one residual sample and returns a :class:`DetectorResult`, which the
pipeline, the charts and the REST state all read. :meth:`Detector.run` is the
array form: a numba kernel that gives *exactly* the same numbers as calling
``update`` on each element in turn, continuing from (and advancing) the same
state.

Decision codes (``DetectorTrace.decision``, ``int8``):

====  ============  ==============================================
code  text          meaning
====  ============  ==============================================
 0    ``continue``  take another sample
 1    ``fault``     a fault is declared at this sample (H1)
-1    ``no-fault``  the test accepted H0 at this sample
====  ============  ==============================================
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from hydrofdi.errors import ParameterError, SampleError

CONTINUE = 0
FAULT = 1
NO_FAULT = -1
DECISION_TEXT: dict[int, str] = {CONTINUE: "continue", FAULT: "fault", NO_FAULT: "no-fault"}


@dataclass(frozen=True, slots=True)
class DetectorResult:
    """What a detector says about one sample.

    Attributes
    ----------
    statistic:
        The quantity compared with the lines (thesis SPRT: the cumulative
        residual sum, residual units; Wald SPRT: the log-likelihood ratio;
        CUSUMs: the CUSUM statistic, dimensionless).
    lower:
        Lower threshold line at this sample (``math.nan`` if the detector has
        none).
    upper:
        Upper threshold line at this sample.
    alarm:
        A fault is declared at this sample.
    decision:
        ``"continue"``, ``"fault"`` or ``"no-fault"``.
    """

    statistic: float
    lower: float
    upper: float
    alarm: bool
    decision: str


@dataclass(frozen=True)
class DetectorTrace:
    """The array form of a sequence of :class:`DetectorResult`.

    ``decision`` is ``int8``: 0 continue, 1 fault, -1 no-fault (see
    :data:`DECISION_TEXT`). ``extra`` holds detector-specific arrays (the
    CUSUM's ``g_pos``/``g_neg``), empty for the others.
    """

    statistic: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    alarm: np.ndarray
    decision: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.statistic.shape[0])

    def result(self, i: int) -> DetectorResult:
        """Sample ``i`` as a :class:`DetectorResult`."""
        return DetectorResult(
            float(self.statistic[i]), float(self.lower[i]), float(self.upper[i]),
            bool(self.alarm[i]), DECISION_TEXT[int(self.decision[i])],
        )

    def alarm_indices(self) -> np.ndarray:
        """Indices of the samples at which a fault is declared."""
        return np.flatnonzero(self.alarm)


def empty_outputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Output arrays for a kernel: statistic, lower, upper, alarm, decision."""
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.int8))


class Detector(ABC):
    """A sequential detector operating on a scalar residual stream.

    Subclasses set ``name`` (how the thesis and the product call it) and implement the abstract
    methods. ``samples_seen`` counts samples since construction or
    :meth:`reset`.
    """

    name: ClassVar[str]

    def __init__(self) -> None:
        self.samples_seen = 0

    @abstractmethod
    def update(self, residual: float) -> DetectorResult:
        """Take one residual sample; return the detector's view of it."""

    @abstractmethod
    def _run(self, x: np.ndarray) -> DetectorTrace:
        """Kernel call for :meth:`run` (``x`` is finite, contiguous float64)."""

    @abstractmethod
    def reset(self) -> None:
        """Forget all state (hyperparameters stay)."""

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-serialisable hyperparameters plus derived values."""

    @property
    @abstractmethod
    def threshold(self) -> float:
        """The single number reported as ``threshold`` in the REST state."""

    def run(self, residuals: np.ndarray) -> DetectorTrace:
        """Process an array of residuals (fast path, numba kernel).

        Continues from the current state and leaves the detector in the state
        after the last element: identical to calling :meth:`update` on each
        element in turn.

        Raises
        ------
        SampleError
            A residual is NaN or infinite (nothing is processed).
        """
        x = np.ascontiguousarray(residuals, dtype=np.float64).reshape(-1)
        finite = np.isfinite(x)
        if not finite.all():
            bad = int(np.argmin(finite))
            raise SampleError(self.samples_seen + bad, f"residual {x[bad]!r} is not finite")
        trace = self._run(x)
        self.samples_seen += x.shape[0]
        return trace

    def _check_sample(self, residual: float) -> float:
        y = float(residual)
        if not math.isfinite(y):
            raise SampleError(self.samples_seen, f"residual {y!r} is not finite")
        return y

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({inner})"


# --- validation helpers (messages say what is allowed) -----------------------

def check_real(name: str, value: object) -> float:
    """``value`` as a finite float, or :class:`ParameterError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, value, "a finite real number")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, "a finite real number")
    return v


def check_positive(name: str, value: object) -> float:
    """``value`` as a finite float > 0, or :class:`ParameterError`."""
    try:
        v = check_real(name, value)
    except ParameterError:
        raise ParameterError(name, value, "a finite number > 0") from None
    if v <= 0:
        raise ParameterError(name, value, "a finite number > 0")
    return v


def check_probability(name: str, value: object) -> float:
    """An error probability in the open interval (0, 0.5)."""
    try:
        v = check_real(name, value)
    except ParameterError:
        raise ParameterError(name, value, "a probability in (0, 0.5)") from None
    if not 0.0 < v < 0.5:
        raise ParameterError(name, value, "a probability in (0, 0.5)")
    return v
