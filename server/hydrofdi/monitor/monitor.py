"""The monitor: one batch of samples in, one frame out (live and file analysis). Wiring only.

    samples -> contract (validate) -> residuals (observer) -> settle
            -> calibration -> detection stage (registry) -> fault state -> Frame
                                    thesis chart (always) -^        |
              -> balances (diagnosis.py) -> alarms -^   diagnosis of each episode

The calibrated detectors learn each channel from the first ``calibration_s``
of data after a ``startup_s`` the observer needs to converge (state
``calibrating`` meanwhile), or from a healthy recording's samples
(:meth:`Monitor.calibrate_from`). A stream whose calibration window holds too
few samples is calibrated on a prior: the samples of a reference run that the
caller supplies (``prior``), or, without one, stays ``calibrating`` with a
warning. The monitor runs no simulator and does no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hydrofdi.errors import ParameterError
from hydrofdi.model.params import Params
from hydrofdi.monitor.calibration import (
    CalibrationWindow, ChannelCalibration, Healthy, as_prior, enough_to_fit, fit_channels,
)
from hydrofdi.monitor.contract import DROP_REASONS, FIELDS, Intake, PhysicalLimits
from hydrofdi.monitor.detectors import DEFAULT_DETECTOR, detector_options, detector_spec, thesis_options
from hydrofdi.monitor.diagnosis import FALSE_ALARMS_PER_HOUR, Diagnoser
from hydrofdi.monitor.fault_state import FaultState
from hydrofdi.monitor.findings import diagnose
from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.residuals import ResidualBatch, ResidualGenerator
from hydrofdi.monitor.settle import SettleTracker
from hydrofdi.monitor.stage import Detection, DetectionStage
from hydrofdi.monitor.thesis_chart import ThesisChart, ThesisChartRun

# A reference run for a stream too short to calibrate on: (params, channels, duration_s) -> samples.
GAP_PERIODS = 10  # a jump in t longer than this many sample periods restarts the observer
GAP_WARNING = "t jumped"
THESIS_CHANNEL = "thesis-sprt"  # the channel of an alarm that the thesis's test raised
NEVER_S = 1e12  # a calibration window that never closes: the probe of calibrate_from
PriorSamples = Callable[[Params, tuple[str, ...], float], dict[str, np.ndarray]]


class Monitor:
    """Streaming fault monitor for one rig (see module docstring).

    Parameters
    ----------
    params : nominal model and sensors (a preset, maybe overridden).
    detector, options : a name of :data:`hydrofdi.monitor.detectors.DETECTORS` and its options.
    calibration_s : fault-free time to learn from, after ``startup_s``, s.
    startup_s : observer start-up transient skipped before calibrating, s.
    clear_after_s : alarm-free time after which a fault counts as cleared, s.
    initial_estimate : observer start z(0); ``None`` (default) starts from the first
        sample; pass ``observer.thesis_initial_estimate(params)`` to reproduce Fig. 8.2.
    restart_thesis_chart : live: restart the thesis chart every 2 s (see ``thesis_chart.py``).
    nonlinearity_at : ``"estimate"`` or ``"measured"``: where eq. 7.1's nonlinearity is evaluated.
    prior : makes reference samples when the calibration window is too short (see above).
    thesis_alarms : also alarm (channel ``thesis-sprt``) where the thesis's test, run on
        the thesis chart, decides "fault" outside the observer's start-up pauses: a thesis
        scenario judged as the thesis did (issue 10 item 4; the live scenario runner).
    """

    def __init__(self, params: Params, detector: str = DEFAULT_DETECTOR, options: dict | None = None,
                 calibration_s: float = 10.0, startup_s: float = 0.5, clear_after_s: float = 2.0,
                 initial_estimate: np.ndarray | None = None, restart_thesis_chart: bool = True,
                 nonlinearity_at: str = "estimate", prior: PriorSamples | None = None,
                 thesis_alarms: bool = False) -> None:
        for name, value in (("calibration_s", calibration_s), ("startup_s", startup_s),
                            ("clear_after_s", clear_after_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(name, value, "a number of seconds >= 0")
        self.params = params
        self.calibration_s = calibration_s
        self.startup_s = startup_s
        self.initial_estimate = initial_estimate
        self.nonlinearity_at = nonlinearity_at
        self.restart_thesis_chart = restart_thesis_chart
        self.prior = prior
        self.thesis_alarms = thesis_alarms
        self.limits = PhysicalLimits.for_params(params)
        self.max_gap_s = GAP_PERIODS / params.sample_rate_hz
        self.gaps = 0  # jumps in t that restarted the observer
        self._first_gap = ""
        self.warnings: list[str] = []
        self.intake = Intake(self.limits)  # the stream's fields, last accepted t, drop counts
        self.samples = 0  # processed (the index of the next sample in results)
        self.generator: ResidualGenerator | None = None
        self.settle: SettleTracker | None = None
        self.calibrations: dict[str, ChannelCalibration] = {}
        self.fault = FaultState(clear_after_s)
        self._window = CalibrationWindow(startup_s, calibration_s)
        self.diagnoser: Diagnoser | None = None
        self.diagnoses: dict[int, dict] = {}  # sample of each fault-detected -> its episode's diagnosis
        self._episode_sample: int | None = None
        self._shown: tuple[int, int] | None = None  # (episode, windows) whose diagnosis is in diagnoses
        self._healthy: Healthy | None = None
        self._stage: DetectionStage | None = None
        self._t0: float | None = None
        self._last_processed_t = -math.inf
        self._pause_until_t = -math.inf
        self.set_detector(detector, options)

    # --- the contract's state (kept by the intake) ----------------------------------
    @property
    def channels(self) -> tuple[str, ...] | None:
        """The stream's fields, fixed by its first complete batch (or a calibration's samples)."""
        return self.intake.channels

    @channels.setter
    def channels(self, value: tuple[str, ...] | None) -> None:
        self.intake.channels = value

    @property
    def dropped(self) -> dict[str, int]:
        return self.intake.dropped

    @property
    def accepted(self) -> int:
        """Samples that passed validation (processed or waiting for the next tick)."""
        return self.intake.accepted

    @property
    def _last_t(self) -> float:
        return self.intake.last_t_s

    # --- configuration ---------------------------------------------------------
    @property
    def calibrated_detector(self) -> bool:
        """Whether the active detector learns from calibration (all but ``thesis-sprt``)."""
        return detector_spec(self.detector).calibrated

    def set_detector(self, name: str, options: dict | None = None) -> None:
        """Switch the active detector (validated; raises ParameterError)."""
        self.options = detector_options(name, options, self.params)
        self.detector = name
        spec = detector_spec(name)
        self.thesis_chart = ThesisChart(self.options if not spec.calibrated else thesis_options(self.params),
                                        self.restart_thesis_chart)
        self._stage = None
        self.fault.forget_shown()
        if not spec.calibrated:
            self.fault.calibrated()
        elif self.calibrations:
            self._build_stage()

    def calibrate_from(self, samples: dict[str, np.ndarray], prior: bool = False,
                       prior_noise: str = "with its sensor noise") -> None:
        """Calibrate on a healthy recording's samples instead of this stream's start.

        The stream must then carry the same channels. With ``prior`` the samples are a
        reference run (not this rig): the calibration keeps their noise but none of
        their offsets, and says so in the warnings, describing the run's noise as
        ``prior_noise``.
        """
        if prior:
            self._calibrate_on_prior(samples, prior_noise)
            return
        probe = Monitor(self.params, DEFAULT_DETECTOR, None, NEVER_S, self.startup_s,
                        initial_estimate=self.initial_estimate, nonlinearity_at=self.nonlinearity_at)
        probe.process(samples)
        data = probe._window.take()
        if not len(data.get("u", ())):
            raise ParameterError("calibration", "recording",
                                 f"a healthy recording longer than startup_s = {self.startup_s} s")
        self.channels = probe.channels
        self._start_stream()
        self._adopt_balances(probe, alarms=True)
        self._fit(data)
        for cal in self.calibrations.values():
            cal.source = "recording"

    def restart_observer(self, from_first_sample: bool = False, pause: bool = True) -> None:
        """The rig jumped (a looped simulation or replay starting over): restart the
        observer and pause detection for ``startup_s``; calibration is kept. With
        ``from_first_sample`` the observer starts from the next sample (as after a gap)
        instead of ``initial_estimate``, now and at later restarts. ``pause=False`` is for
        a plant that starts over from the very state ``initial_estimate`` holds (a thesis
        run from rest): the observer starts there, so it has no transient to wait out."""
        if from_first_sample:
            self.initial_estimate = None
        if self.generator is None:
            return
        self.diagnoser.restart()
        self.generator = self._new_generator()
        if pause or self.initial_estimate is None:
            self._pause_until_t = self._last_t + self.startup_s
        if self._stage is not None:
            self._stage.restart()

    # --- processing ----------------------------------------------------------------
    def process(self, batch: dict) -> Frame:
        """Validate, generate residuals, detect; returns the frame of accepted samples."""
        kept, counts = self.accept(batch)
        return self.process_accepted(kept, counts)

    def accept(self, batch: dict) -> tuple[dict[str, np.ndarray], dict[str, int]]:
        """Validate a batch only (the contract's drop rules, counted in the state).

        Returns the kept samples, to be passed, in order, to :meth:`process_accepted`
        (a live ingest acknowledges at once and processes once a frame tick). The
        first batch with every required field fixes the stream's fields.
        """
        return self._through_intake(self.intake.accept, batch)

    def accept_kept(self, kept: dict[str, np.ndarray]) -> None:
        """Take samples that another intake of this stream validated (the server's, for a
        monitor in another process) as :meth:`accept` would have; then :meth:`process_accepted`."""
        self._through_intake(self.intake.take_kept, kept)

    def _through_intake(self, take: Callable, samples: dict):
        """``take(samples)``; the stream starts (observer, diagnoser) when that fixes its fields."""
        had_channels = self.channels is not None
        out = take(samples)
        if not had_channels and self.channels is not None:
            self._start_stream()
        return out

    def process_accepted(self, kept: dict[str, np.ndarray], counts: dict[str, int] | None = None) -> Frame:
        """Residuals and detection for samples that :meth:`accept` kept."""
        counts = counts if counts is not None else dict.fromkeys(DROP_REASONS, 0)
        if not len(kept.get("t", ())):
            return Frame.empty(counts)
        t = kept["t"]
        if self._t0 is None:
            self._t0 = float(t[0])
        first_index = self.samples
        res, paused, gap_events = self._residuals(kept, first_index)
        settled = self.settle.run(t, res.u_v, kept.get("x")) & ~paused & (t >= self._pause_until_t)
        self.samples += len(t)
        chart = self.thesis_chart.run(t, res.residuals["v"], self._t0)
        balance_alarms = self._balances(kept, res)
        quiet = paused | (t < self._pause_until_t) | (t < self._t0 + self.startup_s)
        detection = self._with_balance_alarms(self._detect(res, chart, settled), t, balance_alarms, quiet)
        detection = self._with_thesis_alarms(detection, chart, quiet)
        if self.calibrations or not self.calibrated_detector:
            self.fault.calibrated()
        run = self.fault.advance(t, detection, first_index, res.residuals)
        self._diagnose_episodes(run.events)
        events = sorted(gap_events + run.events, key=lambda e: e["sample"])
        return self._frame(kept, res, chart, detection, run.states, events, counts)

    # --- stages ----------------------------------------------------------------------
    def _residuals(self, kept: dict[str, np.ndarray],
                   first_index: int) -> tuple[ResidualBatch, np.ndarray, list[dict]]:
        """Residuals of a batch, the observer restarted after every jump in t longer than
        ``max_gap_s`` (never integrated across: u and y are unknown inside a gap). A jump
        before calibration is done starts the calibration window afresh after it.

        Returns the residuals, a mask of the samples paused for ``startup_s`` after a
        restart, and one ``observer-restarted`` event per jump.
        """
        t = kept["t"]
        steps = np.diff(np.concatenate(([self._last_processed_t], t)))
        gaps = np.flatnonzero(steps > self.max_gap_s)
        if self._last_processed_t == -math.inf:
            gaps = gaps[gaps > 0]
        self._last_processed_t = float(t[-1])
        paused = np.zeros(len(t), bool)
        if not len(gaps):
            return self.generator.run(kept), paused, []
        parts, events = [], []
        starts = sorted({0, *gaps.tolist()})
        for lo, hi in zip(starts, [*starts[1:], len(t)]):
            if lo in gaps:
                self._restart_after_gap(float(t[lo]), float(steps[lo]))
                paused |= (t >= t[lo]) & (t < t[lo] + self.startup_s)
                events.append({"type": "observer-restarted", "t_s": float(t[lo]), "sample": first_index + lo,
                               "gap_s": float(steps[lo])})
            if hi > lo:
                parts.append(self.generator.run({k: v[lo:hi] for k, v in kept.items()}))
        return _concatenated(parts), paused, events

    def _restart_after_gap(self, t_s: float, gap_s: float) -> None:
        self.gaps += 1
        self.diagnoser.restart()
        self.generator = ResidualGenerator(self.params, self.channels, None, self.nonlinearity_at)
        if self._stage is not None:
            self._stage.restart()
        if not self.calibrations:  # calibrate on what follows the jump, as on a new stream
            self._t0 = t_s
            self._window = CalibrationWindow(self.startup_s, self.calibration_s)
        if self.gaps == 1:
            self._first_gap = f"{gap_s:g} s at t = {t_s:g} s"
        self.warnings[:] = [w for w in self.warnings if not w.startswith(GAP_WARNING)]
        self.warnings.append(
            f"{GAP_WARNING} {self.gaps} time(s) by more than {GAP_PERIODS} sample periods "
            f"({self.max_gap_s:g} s; the first: {self._first_gap}): the observer restarted after "
            f"each jump, never integrating across one, and detection paused for {self.startup_s:g} s")

    def _detect(self, res: ResidualBatch, chart: ThesisChartRun, settled: np.ndarray) -> Detection:
        n = len(res.t_s)
        if not self.calibrated_detector:
            trace = chart.trace
            return Detection(trace.statistic, trace.upper, trace.alarm.astype(bool),
                             ["v" if a else "" for a in trace.alarm])
        if not self.calibrations:
            start = self._collect(res, settled)
            if not self.calibrations:
                return Detection.silent(n)
        else:  # calibrated beforehand: still skip the observer's start-up transient
            start = int(np.searchsorted(res.t_s, self._t0 + self.startup_s))
        if not self.settle.enabled:
            settled = np.ones(n, bool)
        idx = start + np.flatnonzero(settled[start:])
        if start >= n or not len(idx):  # nothing settled: hold what was shown last
            return _joined(Detection.silent(start), self.fault.held(n - start))
        return self._stage.run(res, idx, start, self.samples - n)

    def _collect(self, res: ResidualBatch, settled: np.ndarray) -> int:
        """Buffer calibration data; calibrate once the window closes. Returns the index
        in this batch from which detection runs (len(batch) while calibrating)."""
        closed_at = self._window.collect(self._t0, res, settled)
        if closed_at is None:
            return len(res.t_s)
        self._fit(self._window.take())
        return closed_at

    def _fit(self, data: dict[str, np.ndarray]) -> None:
        if not enough_to_fit(data):
            self._calibrate_on_prior(None)
            return
        fit = fit_channels(data, self.generator.names, self.params.sample_rate_hz)
        if not fit.gate_on_settling:
            self.settle.enabled = False
            self.warnings.append(
                f"only {fit.settled_fraction:.0%} of the calibration data is settled (the command "
                "changes too often), so transients are not excluded from detection")
        self.calibrations, self._healthy = fit.calibrations, fit.healthy
        self._build_stage()

    def _calibrate_on_prior(self, samples: dict[str, np.ndarray] | None,
                            noise: str = "with its sensor noise") -> None:
        """Calibrate on a reference run's samples (given, or made by ``self.prior``)."""
        if self.calibrations or not self.calibrated_detector:
            return
        duration_s = self.startup_s + self.calibration_s
        if samples is None and self.prior is None:
            self._warn(f"the calibration window ({duration_s:g} s) holds too few samples to learn "
                       "from and no prior was given, so the detectors stay uncalibrated")
            return
        if self.generator is None:
            self.channels = tuple(k for k in FIELDS if k in samples)
            self._start_stream()
        if samples is None:
            samples = self.prior(self.params, self.channels, duration_s)
        probe = Monitor(self.params, DEFAULT_DETECTOR, None, self.calibration_s, self.startup_s)
        probe.process(samples)
        if not probe.calibrations:
            raise ParameterError("prior", "reference run", f"samples spanning startup_s + calibration_s "
                                 f"= {duration_s:g} s")
        self.calibrations, self._healthy = as_prior(probe.calibrations, probe._healthy)
        self._adopt_balances(probe, alarms=False)
        self._build_stage()
        self.warnings.append(
            f"the recording is shorter than startup_s + calibration_s = {duration_s:g} s, "
            f"so the detectors were calibrated on a simulated healthy run of {self.params.name}, {noise}, "
            "not on this rig (give a healthy recording with --calibration to calibrate properly)")

    # --- balances and diagnosis ---------------------------------------------------
    def _balances(self, kept: dict[str, np.ndarray], res: ResidualBatch) -> list[tuple[float, float]]:
        """Feed the balances (diagnosis.py); they learn on the calibration window and,
        once learned, return (t_s, g) of the windows whose evidence passed the threshold."""
        begin = self._t0 + self.startup_s
        alarms = self.diagnoser.run(kept, res.velocity_m_s, (begin, begin + self.calibration_s))
        if self.diagnoser.too_few_windows:
            self._warn("the calibration window held too few 0.1 s windows clear of the end stops "
                       "to learn the balances: faults are detected but not diagnosed")
        return alarms

    def _with_balance_alarms(self, detection: Detection, t: np.ndarray, alarms: list[tuple[float, float]],
                             paused: np.ndarray) -> Detection:
        """The stage's alarms, and the balances' where the stage is calibrated (not for the
        thesis's own test, which stays as written); channel ``balances``."""
        if not alarms or not self.calibrated_detector or not self.calibrations:
            return detection
        at = np.searchsorted(t, [a[0] for a in alarms]).clip(0, len(t) - 1)
        at = at[~paused[at]]
        alarm = detection.alarm.copy()
        fired = list(detection.fired)
        for i in at.tolist():
            if not alarm[i]:
                alarm[i], fired[i] = True, "balances"
        return Detection(detection.statistic, detection.threshold, alarm, fired)

    def _with_thesis_alarms(self, detection: Detection, chart: ThesisChartRun, quiet: np.ndarray) -> Detection:
        """With ``thesis_alarms``, the stage's alarms and the thesis test's "fault" decisions
        outside start-up pauses (channel ``thesis-sprt``); the thesis's own detector is
        that test already."""
        if not self.thesis_alarms or not self.calibrated_detector or not self.calibrations:
            return detection
        extra = chart.trace.alarm & ~quiet & ~detection.alarm
        if not extra.any():
            return detection
        fired = list(detection.fired)
        for i in np.flatnonzero(extra).tolist():
            fired[i] = THESIS_CHANNEL
        return Detection(detection.statistic, detection.threshold, detection.alarm | extra, fired)

    def _diagnose_episodes(self, events: list[dict]) -> None:
        """Open an episode at each fault-detected event and attach its diagnosis so far (the
        windows ended by then); keep the episode's in ``diagnoses`` as evidence grows, and
        attach the final one to the fault-cleared event."""
        for event in events:
            if event["type"] == "fault-detected":
                until = next((e["t_s"] - self.fault.clear_after_s for e in events
                              if e["type"] == "fault-cleared" and e["t_s"] > event["t_s"]), None)
                self.diagnoser.open_episode(event["t_s"], until)
                self._episode_sample = event["sample"]
                event["diagnosis"] = diagnose(self.diagnoser, self.diagnoser.episode_until(event["t_s"]))
                self.diagnoses[event["sample"]] = diagnose(self.diagnoser)
            elif event["type"] == "fault-cleared" and self._episode_sample is not None:
                self.diagnoser.end_episode(event["t_s"] - self.fault.clear_after_s)
                event["diagnosis"] = self.diagnoses[self._episode_sample] = diagnose(self.diagnoser)
                self.diagnoser.close_episode()
                self._episode_sample = None
                self._shown = None

    def diagnosis(self) -> dict | None:
        """The diagnosis of the fault episode under way (None when there is none); made
        again only when the episode took in a window since the last call."""
        if self._episode_sample is None:
            return None
        episode = self.diagnoser.episode
        key = (self._episode_sample, episode.windows if episode is not None else -1)
        if self._shown != key:
            self.diagnoses[self._episode_sample] = diagnose(self.diagnoser)
            self._shown = key
        return self.diagnoses[self._episode_sample]

    def _adopt_balances(self, probe: "Monitor", alarms: bool) -> None:
        """Take the balances a probe learned (a healthy recording, or a prior: then they
        diagnose but raise no alarms, their θ₀ being the model's, not this rig's)."""
        if probe.diagnoser is not None and probe.diagnoser.calibrate():
            self.diagnoser.healthy = probe.diagnoser.healthy
            self.diagnoser.alarms_enabled = alarms

    def _build_stage(self) -> None:
        """A fresh stage for the active detector, thresholds hardened on the healthy data if any."""
        build = detector_spec(self.detector).build
        self._stage = build(self.calibrations, self._healthy, self.options, self.params.sample_rate_hz)
        for warning in self._stage.warnings:
            self._warn(warning)
        self.fault.calibrated()

    def _new_generator(self) -> ResidualGenerator:
        return ResidualGenerator(self.params, self.channels, self.initial_estimate, self.nonlinearity_at)

    def _start_stream(self) -> None:
        self.generator = self._new_generator()
        budget = self.options.get("false_alarms_per_hour", FALSE_ALARMS_PER_HOUR)
        self.diagnoser = Diagnoser(self.params, self.channels, budget)
        self.settle = SettleTracker(self.params.stroke_m, self.params.sample_rate_hz)

    def _warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)

    def _frame(self, kept: dict[str, np.ndarray], res: ResidualBatch, chart: ThesisChartRun, detection: Detection,
               states: list[str], events: list[dict], counts: dict[str, int]) -> Frame:
        measured = {"v": res.velocity_m_s, **{k: kept[k] for k in ("p_a", "p_b") if k in kept}}
        z = res.estimate
        observed = {"v": z[:, 0], "p_a": z[:, 1], "p_b": z[:, 2], "x_sp": z[:, 3]}
        trace = chart.trace
        return Frame(res.t_s, res.u_v, measured, observed, res.residuals, trace.statistic, trace.lower,
                     trace.upper, chart.restart, detection.statistic, detection.threshold,
                     detection.alarm, detection.fired, states, events, counts)

    # --- reports ---------------------------------------------------------------------
    def state(self) -> dict:
        """The current fault state, as ``GET /api/streams/{id}/state`` reports it."""
        fault = self.fault.to_dict()
        return {"state": fault["state"], "since_t_s": fault["since_t_s"], "detector": self.detector,
                "statistic": fault["statistic"], "threshold": fault["threshold"],
                "channel": fault["channel"],
                "diagnosis": self.diagnosis() if fault["state"] == "fault" else None,
                **self.intake.summary()}

    def detector_summary(self) -> dict:
        """The active detector's name and options; for ``thesis-sprt`` also its lines."""
        summary = {"name": self.detector, "options": dict(self.options)}
        if not self.calibrated_detector:
            test = self.thesis_chart.test
            summary.update(slope=test.slope, h0=test.h0, h1=test.h1,
                           note="thesis eqs. 7.25/7.26 and its rule, verbatim (reproduction, not a sound test)")
        return summary

    def calibration_summary(self) -> dict:
        """What calibration learned, per channel, with the thresholds in use."""
        return {"source": next(iter(self.calibrations.values())).source if self.calibrations else None,
                "startup_s": self.startup_s, "calibration_s": self.calibration_s,
                "channels": {name: self._channel_summary(name, cal)
                             for name, cal in self.calibrations.items()}}

    def _channel_summary(self, name: str, cal: ChannelCalibration) -> dict:
        if self._stage is None:
            return cal.to_dict()
        thresholds = [{"h_theory": a, "h": b} for a, b in self._stage.thresholds.get(name, [])]
        return {**cal.to_dict(), "thresholds": thresholds, **self._stage.summary(name)}


def _concatenated(parts: list[ResidualBatch]) -> ResidualBatch:
    cat = np.concatenate
    return ResidualBatch(cat([p.t_s for p in parts]), cat([p.u_v for p in parts]),
                         cat([p.velocity_m_s for p in parts]), np.vstack([p.estimate for p in parts]),
                         {k: cat([p.residuals[k] for p in parts]) for k in parts[0].residuals})


def _joined(first: Detection, second: Detection) -> Detection:
    return Detection(np.concatenate((first.statistic, second.statistic)),
                     np.concatenate((first.threshold, second.threshold)),
                     np.concatenate((first.alarm, second.alarm)), first.fired + second.fired)
