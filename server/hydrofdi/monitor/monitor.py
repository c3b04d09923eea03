"""The monitor: one batch of samples in, one frame out (live and file analysis). Wiring only.

    samples -> contract (validate) -> residuals, restarted after gaps (gaps.py) -> settle
            -> calibration (calibrating.py) -> active detector (detection.py) -> fault state -> Frame
                          thesis chart (always) -^         |                         |
              -> balances (diagnosis.py) -> alarms --------^      fault episodes, diagnosed (episodes.py)

The calibrated detectors learn each channel from the first ``calibration_s``
of data after a ``startup_s`` the observer needs to converge (state
``calibrating`` meanwhile), from a healthy recording's samples
(:meth:`Monitor.calibrate_from`) or, for a stream too short, from a prior
(see ``calibrating.py``). The monitor runs no simulator and does no I/O.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydrofdi.errors import ParameterError
from hydrofdi.model.params import Params
from hydrofdi.monitor.calibrating import Calibrator, PriorSamples, warn_once
from hydrofdi.monitor.balance_totals import BalanceTotals
from hydrofdi.monitor.calibration import ChannelCalibration
from hydrofdi.monitor.contract import DROP_REASONS, Intake, MalformedBatch, PhysicalLimits
from hydrofdi.monitor.detection import ActiveDetector
from hydrofdi.monitor.detectors import DEFAULT_DETECTOR
from hydrofdi.monitor.diagnosis import FALSE_ALARMS_PER_HOUR, Diagnoser
from hydrofdi.monitor.episodes import Episodes
from hydrofdi.monitor.fault_state import FaultState
from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.gaps import ResidualStream, replace_gap_warning
from hydrofdi.monitor.residuals import ResidualBatch
from hydrofdi.monitor.settle import SettleTracker
from hydrofdi.monitor.stage import Detection
from hydrofdi.monitor.thesis_chart import ThesisChartRun, lead_in

Samples = dict[str, np.ndarray]


class Monitor:
    """Streaming fault monitor for one rig (see module docstring).

    Parameters
    ----------
    params : nominal model and sensors (a preset, maybe overridden).
    detector, options : a name of :data:`hydrofdi.monitor.detectors.DETECTORS` and its options.
    calibration_s, startup_s, prior : the calibration window after the observer's start-up, s,
        and what makes reference samples when it is too short (:class:`~.calibrating.Calibrator`).
    clear_after_s : alarm-free time after which a fault counts as cleared, s.
    initial_estimate, nonlinearity_at : the observer's start z(0) (``None``: from the first
        sample) and where eq. 7.1's nonlinearity is evaluated (:class:`~.gaps.ResidualStream`).
    restart_thesis_chart, thesis_alarms : live: a thesis-chart pass at each observer restart; also alarm where
        the thesis's test decides "fault" (:class:`~.detection.ActiveDetector`).
    """

    def __init__(self, params: Params, detector: str = DEFAULT_DETECTOR, options: dict[str, Any] | None = None,
                 calibration_s: float = 10.0, startup_s: float = 0.5, clear_after_s: float = 2.0,
                 initial_estimate: np.ndarray | None = None, restart_thesis_chart: bool = True,
                 nonlinearity_at: str = "estimate", prior: PriorSamples | None = None,
                 thesis_alarms: bool = False) -> None:
        _check_seconds(calibration_s=calibration_s, startup_s=startup_s, clear_after_s=clear_after_s)
        self.params = params
        self.warnings: list[str] = []
        self.intake = Intake(PhysicalLimits.for_params(params))  # the stream's fields, last accepted t, drops
        self.residuals = ResidualStream(params, initial_estimate, nonlinearity_at, startup_s)
        self.calibration = Calibrator(startup_s, calibration_s, prior, _probe)
        self.detection = ActiveDetector(params, restart_thesis_chart, thesis_alarms)
        self.fault = FaultState(clear_after_s)
        self.settle = SettleTracker(params.stroke_m, params.sample_rate_hz)
        self.diagnoser: Diagnoser | None = None  # these two from the stream's first complete batch
        self.episodes: Episodes | None = None
        self.balance_totals = BalanceTotals()  # the balances' evidence since the last health point
        self.set_detector(detector, options)

    @property
    def channels(self) -> tuple[str, ...] | None:
        """The stream's fields, fixed by its first complete batch (or a calibration's samples)."""
        return self.intake.channels

    @property
    def detector(self) -> str:
        return self.detection.name

    @property
    def options(self) -> dict[str, Any]:
        return self.detection.options

    @property
    def initial_estimate(self) -> np.ndarray | None:
        return self.residuals.initial_estimate

    @property
    def samples(self) -> int:
        """Samples processed."""
        return self.residuals.samples

    @property
    def calibrations(self) -> dict[str, ChannelCalibration]:
        return self.calibration.calibrations

    @property
    def diagnoses(self) -> dict[int, dict[str, Any]]:
        """The diagnosis of each fault episode, by the sample of its ``fault-detected`` event."""
        return self.episodes.diagnoses if self.episodes is not None else {}

    def set_detector(self, name: str, options: dict[str, Any] | None = None) -> None:
        """Switch the active detector (validated; raises ParameterError)."""
        self.detection.choose(name, options)
        self.fault.forget_shown()
        if not self.detection.calibrated:
            self.fault.calibrated()
        elif self.calibrations:
            self.use_calibration()

    def calibrate_from(self, samples: Samples, prior: bool = False, prior_noise: str = "with its sensor noise") -> None:
        """Calibrate on a healthy recording's samples instead of this stream's start.

        The stream must then carry the same channels. With ``prior`` the samples are a
        reference run (not this rig): the calibration keeps their noise but none of
        their offsets, and says so in the warnings, describing the run's noise as
        ``prior_noise``.
        """
        if prior:
            self.calibration.on_prior(self, samples, prior_noise)
        else:
            self.calibration.from_recording(self, samples)

    def restart_observer(self, from_first_sample: bool = False, pause: bool = True) -> None:
        """The rig jumped (a looped simulation or replay starting over): restart the
        observer and pause detection for ``startup_s``; calibration is kept. With
        ``from_first_sample`` the observer starts from the next sample (as after a gap)
        instead of ``initial_estimate``, now and at later restarts. ``pause=False`` is for
        a plant that starts over from the very state ``initial_estimate`` holds (a thesis
        run from rest): the observer starts there, so it has no transient to wait out."""
        if self.residuals.restart(self.intake.last_t_s, from_first_sample, pause) and self.diagnoser is not None:
            self.diagnoser.restart(None if from_first_sample else spool_of(self.initial_estimate))
            self.detection.restart()

    def process(self, batch: dict[str, Any]) -> Frame:
        """Validate, generate residuals, detect: the frame of accepted samples (empty for a malformed batch)."""
        try:
            kept, counts = self.accept(batch)
        except MalformedBatch:
            return Frame.empty(dict.fromkeys(DROP_REASONS, 0) | {"malformed_batch": 1})
        return self.process_accepted(kept, counts)

    def accept(self, batch: dict[str, Any]) -> tuple[Samples, dict[str, int]]:
        """Validate a batch only (the contract's drop rules, counted in the state).

        Returns the kept samples, to be passed, in order, to :meth:`process_accepted`
        (a live ingest acknowledges at once and processes once a frame tick). The
        first batch with every required field fixes the stream's fields. A malformed
        batch is counted and raises :class:`~.contract.MalformedBatch` saying why.
        """
        kept, counts = self.intake.accept(batch)
        self._start_once_fixed()
        return kept, counts

    def accept_kept(self, kept: Samples) -> None:
        """Take samples that another intake of this stream validated (the server's, for a
        monitor in another process) as :meth:`accept` would have; then :meth:`process_accepted`."""
        self.intake.take_kept(kept)
        self._start_once_fixed()

    def _start_once_fixed(self) -> None:
        if self.diagnoser is None and self.intake.channels is not None:  # fixed now
            self.start_stream(self.intake.channels)

    def process_accepted(self, kept: Samples, counts: dict[str, int] | None = None) -> Frame:
        """Residuals and detection for samples that :meth:`accept` kept."""
        counts = counts if counts is not None else dict.fromkeys(DROP_REASONS, 0)
        if not len(kept.get("t", ())):
            return Frame.empty(counts)
        assert self.diagnoser is not None and self.episodes is not None, "accept() the samples first"
        t = kept["t"]
        self.calibration.start(float(t[0]))
        run = self.residuals.run(kept)
        if run.events:  # the observer restarted after a jump in t: so do the others
            self.diagnoser.restart()
            self.detection.restart()
            self.calibration.restart_after_gap(run.events[-1]["t_s"])
            replace_gap_warning(self.warnings, self.residuals.gap_warning())
        res = run.batch
        settled = self.settle.run(t, res.u_v, kept.get("x")) & ~run.paused
        chart = self.detection.thesis_chart.run(t, res.residuals["v"], lead_in=lead_in(t, run.paused, self.calibration))
        balances = self.diagnoser.run(kept, res.velocity_m_s, self.calibration.balance_window_s)
        self.episodes.extend(balances)
        self.balance_totals.add(balances.a, balances.gram, balances.t_end_s)
        for note in self.diagnoser.notes:
            warn_once(self.warnings, note)
        start = self.calibration.detection_start(self, res, settled) if self.detection.calibrated else None
        settled = settled if self.settle.enabled else np.ones(len(t), bool)
        detection = self.detection.run(res, chart, settled, start, run.first_index, self.fault)
        if self.detection.calibrated and self.calibrations:
            quiet = run.paused | (t < self.calibration.detect_from_s)
            detection = self.detection.merged(detection, t, balances.alarms, chart, quiet)
        if self.calibrations or not self.detection.calibrated:
            self.fault.calibrated()
        state = self.fault.advance(t, detection, run.first_index, res.residuals)
        self.episodes.advance(state.events, t, run.first_index)
        events = sorted(run.events + state.events, key=lambda e: e["sample"])
        return _frame(kept, res, chart, detection, state.states, events, counts)

    def start_stream(self, channels: tuple[str, ...]) -> None:
        """Fix the stream's fields and start what needs them: the observer, the balances and their
        episodes, the settle tracker, a baseline waiting for them (the first complete batch, or calibration)."""
        self.intake.channels = channels
        self.residuals.start(channels)
        self.diagnoser = Diagnoser(self.params, channels, self.options.get("false_alarms_per_hour",
                                                                           FALSE_ALARMS_PER_HOUR))
        self.episodes = Episodes(self.diagnoser, self.fault.clear_after_s)
        self.settle = SettleTracker(self.params.stroke_m, self.params.sample_rate_hz)
        self.calibration.take_pending(self)

    def use_calibration(self) -> None:
        """Calibration is done: a fresh stage for the active detector on what it learned."""
        for warning in self.detection.build(self.calibrations, self.calibration.healthy):
            warn_once(self.warnings, warning)
        self.fault.calibrated()

    def diagnosis(self) -> dict[str, Any] | None:
        """The diagnosis of the fault episode under way (None when there is none)."""
        return self.episodes.diagnosis() if self.episodes is not None else None

    def state(self) -> dict[str, Any]:
        """The current fault state, as ``GET /api/streams/{id}/state`` reports it."""
        fault = self.fault.to_dict()
        return {"state": fault["state"], "since_t_s": fault["since_t_s"], "detector": self.detector,
                "statistic": fault["statistic"], "threshold": fault["threshold"], "channel": fault["channel"],
                "diagnosis": self.diagnosis() if fault["state"] == "fault" else None, **self.intake.summary()}

    def detector_summary(self) -> dict[str, Any]:
        """The active detector's name and options; for ``thesis-sprt`` also its lines."""
        return self.detection.summary()

    def calibration_summary(self) -> dict[str, Any]:
        """What calibration learned: per channel, with the thresholds in use; the balances' valve."""
        return {**self.calibration.summary(self.detection.stage), "valve": _valve(self.diagnoser)}


def _valve(diagnoser: Diagnoser | None) -> dict[str, float | None] | None:
    """The valve the balances learned (``Diagnoser.valve_summary``), None before a stream starts."""
    return diagnoser.valve_summary() if diagnoser is not None else None


def spool_of(estimate: np.ndarray | None) -> float | None:
    """The spool position x_sp (m) of an observer state z = [v, p_a, p_b, x_sp], if any."""
    return None if estimate is None else float(estimate[3])


def _check_seconds(**durations: float) -> None:
    for name, value in durations.items():
        if not (math.isfinite(value) and value >= 0):
            raise ParameterError(name, value, "a number of seconds >= 0")


def _probe(monitor: Monitor, samples: Samples, calibration_s: float, same_observer: bool) -> Monitor:
    """A monitor of ``monitor``'s rig (default detector; its observer start if ``same_observer``)
    that processed ``samples``: what calibration learns from (``calibrating.py``)."""
    residuals = monitor.residuals
    start, at = (residuals.initial_estimate, residuals.nonlinearity_at) if same_observer else (None, "estimate")
    probe = Monitor(monitor.params, DEFAULT_DETECTOR, None, calibration_s, monitor.calibration.startup_s,
                    initial_estimate=start, nonlinearity_at=at)
    probe.process(samples)
    return probe


def _frame(kept: Samples, res: ResidualBatch, chart: ThesisChartRun, detection: Detection,
           states: list[str], events: list[dict[str, Any]], counts: dict[str, int]) -> Frame:
    measured: Samples = {"v": res.velocity_m_s, **{k: kept[k] for k in ("p_a", "p_b") if k in kept}}
    z = res.estimate
    observed = {"v": z[:, 0], "p_a": z[:, 1], "p_b": z[:, 2], "x_sp": z[:, 3]}
    trace = chart.trace
    return Frame(res.t_s, res.u_v, measured, observed, res.residuals, trace.statistic, trace.lower,
                 trace.upper, chart.restart, detection.statistic, detection.threshold,
                 detection.alarm, detection.fired, states, events, counts)
