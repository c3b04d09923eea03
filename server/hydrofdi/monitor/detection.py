"""The monitor's active detector, the thesis chart beside it, and how alarms merge.

:class:`ActiveDetector` holds the detector chosen from the registry
(``detectors.py``), its validated options, its calibrated
:class:`~hydrofdi.monitor.stage.DetectionStage` (built once calibration is
done) and the thesis chart every frame carries (``thesis_chart.py``). The
stage's alarms are joined by others where the stage is calibrated
(:func:`merge_alarms`): the balances' of the diagnosis (channel ``balances``)
and, for a thesis scenario judged as the thesis did, the thesis test's
"fault" decisions (channel ``thesis-sprt``), both outside the observer's
start-up pauses.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hydrofdi.model.params import Params
from hydrofdi.monitor.calibration import ChannelCalibration, Healthy
from hydrofdi.monitor.detectors import DEFAULT_DETECTOR, detector_options, detector_spec, thesis_options
from hydrofdi.monitor.balance_alarms import BalanceAlarm
from hydrofdi.monitor.fault_state import FaultState
from hydrofdi.monitor.residuals import ResidualBatch
from hydrofdi.monitor.stage import Detection, DetectionStage
from hydrofdi.monitor.thesis_chart import ThesisChart, ThesisChartRun

BALANCES_CHANNEL = "balances"  # the channel of an alarm that the diagnosis's balances raised
THESIS_CHANNEL = "thesis-sprt"  # the channel of an alarm that the thesis's test raised


class ActiveDetector:
    """The detector a monitor runs (module docstring).

    Parameters
    ----------
    params : the rig's model (the sample rate, the thesis SPRT of its preset).
    restart_thesis_chart : live: a new thesis-chart pass at each observer restart (``thesis_chart.py``).
    thesis_alarms : also alarm where the thesis's test decides "fault" (see :func:`merge_alarms`).

    It starts with the default detector; :meth:`choose` another.
    """

    def __init__(self, params: Params, restart_thesis_chart: bool, thesis_alarms: bool) -> None:
        self.params = params
        self.restart_thesis_chart = restart_thesis_chart
        self.thesis_alarms = thesis_alarms
        self.name = DEFAULT_DETECTOR
        self.options: dict[str, Any] = {}
        self.thesis_chart: ThesisChart
        self.stage: DetectionStage | None = None
        self.choose(DEFAULT_DETECTOR, None)

    @property
    def calibrated(self) -> bool:
        """Whether the detector learns from calibration (all but ``thesis-sprt``)."""
        return detector_spec(self.name).calibrated

    def choose(self, name: str, options: dict[str, Any] | None) -> None:
        """Switch to detector ``name``: validated first (ParameterError, nothing changed); its
        stage is to be built again."""
        self.options = detector_options(name, options, self.params)
        self.name = name
        chart_options = thesis_options(self.params) if self.calibrated else self.options
        self.thesis_chart = ThesisChart(chart_options, self.restart_thesis_chart,
                                        sample_rate_hz=self.params.sample_rate_hz)
        self.stage = None

    def build(self, calibrations: dict[str, ChannelCalibration], healthy: Healthy | None) -> list[str]:
        """A fresh stage on a calibration, thresholds hardened on the healthy data if any;
        returns its warnings."""
        build = detector_spec(self.name).build
        if build is None:
            return []
        self.stage = build(calibrations, healthy, self.options, self.params.sample_rate_hz)
        return self.stage.warnings

    def restart(self) -> None:
        """The stream jumped: the stage forgets its partial work, the thesis chart starts a pass."""
        self.thesis_chart.new_pass()
        if self.stage is not None:
            self.stage.restart()

    def run(self, res: ResidualBatch, chart: ThesisChartRun, settled: np.ndarray, start: int | None,
            offset: int, fault: FaultState) -> Detection:
        """The verdict on a batch: the thesis's own detector's is the chart's test; a calibrated
        stage judges the ``settled`` samples of ``res`` from index ``start`` on (None: not
        calibrated yet, nothing is judged; ``offset``: the stream index of the batch's first
        sample). Where nothing settled is judged, what ``fault`` showed last is held."""
        if not self.calibrated:
            trace = chart.trace
            return Detection(trace.statistic, trace.upper, trace.alarm.astype(bool),
                             ["v" if a else "" for a in trace.alarm])
        n = len(res.t_s)
        if start is None:
            return Detection.silent(n)
        assert self.stage is not None, "build() the stage first"
        idx = start + np.flatnonzero(settled[start:])
        if start >= n or not len(idx):  # nothing settled: hold what was shown last
            return joined(Detection.silent(start), fault.held(n - start))
        return self.stage.run(res, idx, start, offset)

    def merged(self, detection: Detection, t_s: np.ndarray, balance_alarms: list[BalanceAlarm],
               chart: ThesisChartRun, quiet: np.ndarray) -> Detection:
        """The stage's ``detection`` and the balances' alarms, and with
        ``thesis_alarms`` the thesis test's "fault" decisions, none where ``quiet``."""
        detection = merge_alarms(detection, at_times(t_s, [a.t_s for a in balance_alarms]) & ~quiet,
                                 BALANCES_CHANNEL, balance_details(t_s, balance_alarms))
        if self.thesis_alarms:
            trace = chart.trace
            detection = merge_alarms(detection, trace.alarm & ~quiet, THESIS_CHANNEL,
                                     {i: {"statistic": float(trace.statistic[i]), "threshold": float(trace.upper[i])}
                                      for i in np.flatnonzero(trace.alarm).tolist()})
        return detection

    def summary(self) -> dict[str, Any]:
        """The detector's name and options; for ``thesis-sprt`` also its lines."""
        summary: dict[str, Any] = {"name": self.name, "options": dict(self.options)}
        if not self.calibrated:
            test = self.thesis_chart.test
            summary.update(slope=test.slope, h0=test.h0, h1=test.h1,
                           note="thesis eqs. 7.25/7.26 and its rule, verbatim (reproduction, not a sound test)")
        return summary


def balance_details(t_s: np.ndarray, alarms: list[BalanceAlarm]) -> dict[int, dict[str, Any]]:
    """Per sample a balances alarm lands on (the first, of several on one sample), what its
    event reports: the GLR g and its threshold, the strongest hypothesis's change and unit."""
    details: dict[int, dict[str, Any]] = {}
    for alarm in alarms:
        i = int(np.searchsorted(t_s, alarm.t_s).clip(0, len(t_s) - 1)) if len(t_s) else 0
        details.setdefault(i, {"statistic": alarm.g, "threshold": alarm.threshold, "residual": alarm.residual,
                               "residual_unit": alarm.unit, "residual_of": alarm.hypothesis})
    return details


def merge_alarms(detection: Detection, extra: np.ndarray, channel: str,
                 details: dict[int, dict[str, Any]] | None = None) -> Detection:
    """``detection`` with an alarm, fired by ``channel``, where ``extra`` holds and it had none;
    ``details`` (per sample) are what those alarms' events report instead of the stage's.

    Example
    -------
    >>> merged = merge_alarms(Detection.silent(3), np.array([False, True, False]), "balances")
    >>> merged.alarm.tolist(), merged.fired
    ([False, True, False], ['', 'balances', ''])
    """
    new = extra & ~detection.alarm
    if not new.any():
        return detection
    fired = list(detection.fired)
    merged = dict(detection.details)
    for i in np.flatnonzero(new).tolist():
        fired[i] = channel
        if details and i in details:
            merged[i] = details[i]
    return Detection(detection.statistic, detection.threshold, detection.alarm | new, fired, merged)


def at_times(t_s: np.ndarray, times_s: list[float]) -> np.ndarray:
    """Per sample of ``t_s``: whether it is the first at or after one of ``times_s`` (the last
    sample for a time beyond it).

    >>> at_times(np.array([0.0, 0.1, 0.2]), [0.05, 0.3]).tolist()
    [False, True, True]
    """
    mask = np.zeros(len(t_s), bool)
    if times_s and len(t_s):
        mask[np.searchsorted(t_s, times_s).clip(0, len(t_s) - 1)] = True
    return mask


def joined(first: Detection, second: Detection) -> Detection:
    """Two detections of consecutive samples as one."""
    return Detection(np.concatenate((first.statistic, second.statistic)),
                     np.concatenate((first.threshold, second.threshold)),
                     np.concatenate((first.alarm, second.alarm)), first.fired + second.fired,
                     {**first.details, **{i + len(first.alarm): d for i, d in second.details.items()}})
