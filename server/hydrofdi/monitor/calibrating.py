"""Calibrating a stream: on its own first seconds, on a healthy recording, or on a prior.

The calibrated detectors learn each channel (``calibration.py``) from the
first ``calibration_s`` of data after the ``startup_s`` the observer needs to
converge; the balances of the diagnosis learn on the same window. A
:class:`Calibrator` keeps that window for one stream and what was learned,
and calibrates in one of three ways:

* on the stream itself (:meth:`Calibrator.detection_start`, every batch until
  the window closes);
* on a healthy recording's samples (:meth:`Calibrator.from_recording`): a
  *probe*, a fresh monitor of the same rig, runs on them with a window that
  never closes, and the stream learns on what it collected;
* on a prior (:meth:`Calibrator.on_prior`): the samples of a reference run
  (given, or made by ``prior``), when the stream's window holds too few.
  The calibration keeps their noise but none of their offsets, and the
  balances learned on them diagnose but raise no alarm; the warnings say so;
* from what an earlier calibration learned (:meth:`Calibrator.start_from`, a
  :class:`CalibratedStart`: a commissioned rig's stored baseline), with no
  relearning, so a fault present from the first sample is judged against it.

The monitor being calibrated is passed in as a :class:`Calibrated`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.model.params import Params
from hydrofdi.monitor.calibration import (
    CalibrationWindow,
    ChannelCalibration,
    Healthy,
    as_prior,
    enough_to_fit,
    fit_channels,
)
from hydrofdi.monitor.contract import FIELDS, Intake
from hydrofdi.monitor.detection import ActiveDetector
from hydrofdi.monitor.diagnosis import Diagnoser
from hydrofdi.monitor.diagnosis import Healthy as HealthyBalances
from hydrofdi.monitor.gaps import ResidualStream
from hydrofdi.monitor.residuals import ResidualBatch
from hydrofdi.monitor.settle import SettleTracker
from hydrofdi.monitor.stage import DetectionStage

NEVER_S = 1e12  # a calibration window that never closes: the probe of a healthy recording
# A reference run for a stream too short to calibrate on: (params, channels, duration_s) -> samples.
PriorSamples = Callable[[Params, tuple[str, ...], float], dict[str, np.ndarray]]


class BaselineMismatch(HydroFDIError, ValueError):
    """A stored baseline does not fit the stream or recording it is to judge: ``what``
    (the preset, the channels, the sample rate) was ``stored`` when the rig was
    commissioned and is ``given`` now."""

    def __init__(self, what: str, stored: object, given: object) -> None:
        self.what, self.stored, self.given = what, stored, given
        super().__init__(f"the rig's baseline was learned with {what} {stored}, but this stream or "
                         f"recording has {what} {given}: analyse it with the rig's {what}, or "
                         "commission the rig again on a healthy recording of its new set-up")


@dataclass
class CalibratedStart:
    """What a calibration learned, to start another stream of the same rig from: the
    channels it was learned on, each channel's calibration, the healthy samples the
    detectors harden their thresholds on, the balances' healthy parameters (or None),
    and whether detection gates on settling."""

    channels: tuple[str, ...]
    calibrations: dict[str, ChannelCalibration]
    healthy: Healthy
    balances: HealthyBalances | None
    gate_on_settling: bool = True
    warnings: list[str] = field(default_factory=list)


class Calibrated(Protocol):
    """What calibration uses of the monitor it calibrates (and of the probe it runs)."""

    params: Params
    warnings: list[str]
    settle: SettleTracker
    diagnoser: Diagnoser | None
    calibration: Calibrator
    intake: Intake
    residuals: ResidualStream
    detection: ActiveDetector

    @property
    def channels(self) -> tuple[str, ...] | None: ...

    def start_stream(self, channels: tuple[str, ...]) -> None: ...

    def use_calibration(self) -> None: ...


# A probe: (monitor, samples, calibration_s, same_observer) -> a fresh monitor of the same rig
# (with the monitor's observer start if same_observer) that processed the samples.
Probe = Callable[[Any, dict[str, np.ndarray], float, bool], Calibrated]


class Calibrator:
    """One stream's calibration window and what it learned (module docstring).

    Parameters
    ----------
    startup_s : observer start-up transient skipped before the window, s.
    calibration_s : the window's length, s.
    prior : makes a reference run's samples when the window holds too few (or None).
    probe : runs a probe (see :data:`Probe`).
    """

    def __init__(self, startup_s: float, calibration_s: float, prior: PriorSamples | None, probe: Probe) -> None:
        self.startup_s = startup_s
        self.calibration_s = calibration_s
        self.prior = prior
        self.probe = probe
        self.window = CalibrationWindow(startup_s, calibration_s)
        self.calibrations: dict[str, ChannelCalibration] = {}
        self.healthy: Healthy | None = None  # the samples learned on
        self.t0_s: float | None = None  # the start of the window's stream (its first sample's t)
        self.pending: CalibratedStart | None = None  # a start to take once the stream's fields are known

    @property
    def span_s(self) -> float:
        """The start-up and the window after it: how long a stream must be to calibrate on itself, s."""
        return self.startup_s + self.calibration_s

    @property
    def detect_from_s(self) -> float:
        """When the observer's start-up is over: detection judges samples from here on, s."""
        return (self.t0_s if self.t0_s is not None else 0.0) + self.startup_s

    @property
    def balance_window_s(self) -> tuple[float, float]:
        """(begin_s, end_s) of the window the balances learn on."""
        return self.detect_from_s, self.detect_from_s + self.calibration_s

    def start(self, t_s: float) -> None:
        """A batch begins at ``t_s``: the first one starts the window's clock."""
        if self.t0_s is None:
            self.t0_s = t_s

    def restart_after_gap(self, t_s: float) -> None:
        """The observer restarted at ``t_s``: still uncalibrated, learn on what follows the
        jump, as on a new stream."""
        if not self.calibrations:
            self.t0_s = t_s
            self.window = CalibrationWindow(self.startup_s, self.calibration_s)

    def detection_start(self, monitor: Calibrated, res: ResidualBatch, settled: np.ndarray) -> int | None:
        """The index in this batch from which detection runs: past the start-up once
        calibrated; while not, the batch's samples go to the window, which calibrates
        ``monitor`` when it closes. None while nothing is calibrated."""
        if self.calibrations:
            return int(np.searchsorted(res.t_s, self.detect_from_s))
        assert self.t0_s is not None, "start() the window's clock first"
        closed_at = self.window.collect(self.t0_s, res, settled)
        if closed_at is None:
            return None
        self._fit(monitor, self.window.take())
        return closed_at if self.calibrations else None

    def from_recording(self, monitor: Calibrated, samples: dict[str, np.ndarray]) -> None:
        """Calibrate ``monitor`` on a healthy recording's samples (module docstring)."""
        probe = self.probe(monitor, samples, NEVER_S, True)
        data = probe.calibration.window.take()
        if not len(data.get("u", ())) or probe.channels is None:
            raise ParameterError("calibration", "recording",
                                 f"a healthy recording longer than startup_s = {self.startup_s} s")
        monitor.start_stream(probe.channels)
        _adopt_balances(monitor, probe, alarms=True)
        self._fit(monitor, data)
        for cal in self.calibrations.values():
            cal.source = "recording"

    def start_from(self, monitor: Calibrated, start: CalibratedStart) -> None:
        """Take what ``start`` learned instead of learning (module docstring): now if the
        stream's fields are known, else when its first complete batch fixes them (the
        monitor's ``start_stream`` calls :meth:`take_pending`). They must be
        ``start.channels``, else :class:`BaselineMismatch`."""
        self.pending = start
        if monitor.diagnoser is not None:
            self.take_pending(monitor)

    def take_pending(self, monitor: Calibrated) -> None:
        """Start ``monitor``, its fields just fixed, from the pending start, if any. Fields
        other than the start's raise :class:`BaselineMismatch` and are unfixed again, so
        every batch until one fits says so."""
        start = self.pending
        if start is None:
            return
        assert monitor.diagnoser is not None and monitor.channels is not None, "start_stream() first"
        given = tuple(monitor.channels)
        if given != tuple(start.channels):
            monitor.intake.channels, monitor.diagnoser = None, None
            raise BaselineMismatch("channels", ", ".join(start.channels), ", ".join(given))
        self.pending = None
        monitor.diagnoser.healthy = start.balances
        monitor.diagnoser.alarms_enabled = True
        monitor.settle.enabled = start.gate_on_settling
        self.calibrations, self.healthy = dict(start.calibrations), start.healthy
        for text in start.warnings:
            warn_once(monitor.warnings, text)
        monitor.use_calibration()

    def learned(self, monitor: Calibrated) -> CalibratedStart | None:
        """What ``monitor`` learned, to start another stream from (None before calibration)."""
        if not self.calibrations or self.healthy is None or monitor.channels is None:
            return None
        balances = monitor.diagnoser.healthy if monitor.diagnoser is not None else None
        return CalibratedStart(tuple(monitor.channels), dict(self.calibrations), self.healthy, balances,
                               monitor.settle.enabled, [])

    def on_prior(self, monitor: Calibrated, samples: dict[str, np.ndarray] | None,
                 noise: str = "with its sensor noise") -> None:
        """Calibrate ``monitor`` on a reference run's samples (given, or made by ``prior``),
        described as ``noise`` in the warning."""
        if self.calibrations or not monitor.detection.calibrated:
            return
        duration_s = self.span_s
        if samples is None and self.prior is None:
            warn_once(monitor.warnings, f"the calibration window ({duration_s:g} s) holds too few samples to "
                      "learn from and no prior was given, so the detectors stay uncalibrated")
            return
        if monitor.residuals.generator is None and samples is not None:
            monitor.start_stream(tuple(k for k in FIELDS if k in samples))
        if samples is None:
            assert self.prior is not None and monitor.channels is not None
            samples = self.prior(monitor.params, monitor.channels, duration_s)
        probe = self.probe(monitor, samples, self.calibration_s, False)
        learned = probe.calibration
        if not learned.calibrations or learned.healthy is None:
            raise ParameterError("prior", "reference run", f"samples spanning startup_s + calibration_s "
                                 f"= {duration_s:g} s")
        self.calibrations, self.healthy = as_prior(learned.calibrations, learned.healthy)
        _adopt_balances(monitor, probe, alarms=False)
        monitor.use_calibration()
        monitor.warnings.append(
            f"the recording is shorter than startup_s + calibration_s = {duration_s:g} s, "
            f"so the detectors were calibrated on a simulated healthy run of {monitor.params.name}, {noise}, "
            "not on this rig (give a healthy recording with --calibration to calibrate properly)")

    def summary(self, stage: DetectionStage | None) -> dict[str, Any]:
        """What calibration learned, per channel, with the thresholds ``stage`` uses."""
        return {"source": next(iter(self.calibrations.values())).source if self.calibrations else None,
                "startup_s": self.startup_s, "calibration_s": self.calibration_s,
                "channels": {name: _channel_summary(name, cal, stage) for name, cal in self.calibrations.items()}}

    def _fit(self, monitor: Calibrated, data: dict[str, np.ndarray]) -> None:
        """Calibrate on a closed window's columns, or on a prior when they are too few."""
        if not enough_to_fit(data):
            self.on_prior(monitor, None)
            return
        assert monitor.residuals.generator is not None
        fit = fit_channels(data, monitor.residuals.generator.names, monitor.params.sample_rate_hz)
        if not fit.gate_on_settling:
            monitor.settle.enabled = False
            monitor.warnings.append(
                f"only {fit.settled_fraction:.0%} of the calibration data is settled (the command "
                "changes too often), so transients are not excluded from detection")
        self.calibrations, self.healthy = fit.calibrations, fit.healthy
        monitor.use_calibration()


def warn_once(warnings: list[str], text: str) -> None:
    """Add ``text`` to ``warnings`` unless it is there already."""
    if text not in warnings:
        warnings.append(text)


def _adopt_balances(monitor: Calibrated, probe: Calibrated, alarms: bool) -> None:
    if monitor.diagnoser is not None and probe.diagnoser is not None:
        monitor.diagnoser.adopt(probe.diagnoser, alarms)


def _channel_summary(name: str, cal: ChannelCalibration, stage: DetectionStage | None) -> dict[str, Any]:
    if stage is None:
        return cal.to_dict()
    thresholds = [{"h_theory": a, "h": b} for a, b in stage.thresholds.get(name, [])]
    return {**cal.to_dict(), "thresholds": thresholds, **stage.summary(name)}
