"""The monitor: one batch of samples in, one frame out (live and file analysis).

    samples -> validate -> residuals (observer) -> per-channel detectors
            -> fault state (calibrating | normal | fault) -> Frame

Detector names (``Monitor.set_detector``):

``monitor`` (default)  on every residual channel, CUSUMs of 0.2 s block means and
                       block RMS against allowances learned from calibration
                       (``block.py``): robust to the model mismatch of real rigs
``cusum``              per-sample two-sided Page CUSUM on the prewhitened residual,
                       h from the false-alarm target (Siegmund), every channel
``variance-cusum``     per-sample variance CUSUM, the same way
``sprt``               restarted two-sided Wald SPRT, the same way
``thesis-sprt``        eqs. 7.25/7.26 on the raw velocity residual, verbatim,
                       to reproduce thesis Figs. 8.7-8.18 (no calibration)

The calibrated detectors learn each channel from the first ``calibration_s``
of data after a ``startup_s`` the observer needs to converge (state
``calibrating`` meanwhile), or from a healthy recording
(:meth:`Monitor.calibrate_from`). A stream too short to calibrate is judged
against the preset's sensor noise instead, with a warning.

The fault state turns to ``fault`` at the first alarm and back to ``normal``
once ``clear_after_s`` has passed without one. Independently of the active
detector, every frame carries the thesis's chart: the cumulative velocity
residual between the lines of eqs. 7.25/7.26. The lines rise by θ̄ per
sample, so on a live stream (``restart_thesis_chart``) the test starts afresh
every 2 s of stream time, one thesis-length run after another; a file
analysis runs it once over the whole recording, exactly as written.
"""

from __future__ import annotations

import math

import numpy as np

from hydrofdi.monitor.calibration import ChannelCalibration, calibrate_channel
from hydrofdi.detect import DetectorTrace, ThesisSPRT
from hydrofdi.monitor.stages import BlockDetection, SampleDetection
from hydrofdi.errors import ParameterError
from hydrofdi.monitor.frame import Frame
from hydrofdi.model.params import Params
from hydrofdi.monitor.detectors import DETECTOR_NAMES, detector_options, thesis_options
from hydrofdi.monitor.residuals import ResidualGenerator
from hydrofdi.monitor.settle import MIN_SETTLED_FRACTION, SettleTracker
from hydrofdi.monitor.contract import DROP_REASONS, FIELDS, as_arrays, clean

THESIS_SEGMENT_S = 2.0  # live thesis chart: one thesis-length run after another
SIGMA_FLOORS = {"v": 1e-4, "p_a": 2e3, "p_b": 2e3, "p_s": 2e3, "xv": 2e-5}



class Monitor:
    """Streaming fault monitor for one rig (see module docstring).

    Parameters
    ----------
    params : nominal model and sensors (a preset, maybe overridden).
    detector, options : see :data:`DETECTOR_NAMES`, :func:`detector_options`.
    calibration_s : fault-free time to learn from, after ``startup_s``.
    startup_s : observer start-up transient skipped before calibrating.
    clear_after_s : alarm-free time after which a fault counts as cleared.
    initial_estimate : observer start z(0); ``None`` (default) starts from the first
        sample; pass ``observer.thesis_initial_estimate(params)`` to reproduce Fig. 8.2.
    """

    def __init__(self, params: Params, detector: str = "monitor", options: dict | None = None,
                 calibration_s: float = 10.0, startup_s: float = 0.5, clear_after_s: float = 2.0,
                 initial_estimate: np.ndarray | None = None, restart_thesis_chart: bool = True,
                 nonlinearity_at: str = "estimate") -> None:
        for name, value in (("calibration_s", calibration_s), ("startup_s", startup_s),
                            ("clear_after_s", clear_after_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(name, value, "a number of seconds >= 0")
        self.params = params
        self.calibration_s = calibration_s
        self.startup_s = startup_s
        self.clear_after_s = clear_after_s
        self.initial_estimate = initial_estimate
        self.nonlinearity_at = nonlinearity_at
        self.restart_thesis_chart = restart_thesis_chart
        self.warnings: list[str] = []
        self.dropped = dict.fromkeys(DROP_REASONS, 0)
        self.samples = 0  # processed (the index of the next sample in results)
        self.accepted = 0  # passed validation (processed or waiting for the next tick)
        self.channels: tuple[str, ...] | None = None
        self.generator: ResidualGenerator | None = None
        self.calibrations: dict[str, ChannelCalibration] = {}
        self._cal_buffer: dict[str, list[np.ndarray]] = {}
        self._t0: float | None = None
        self._last_t = -math.inf
        self._state, self._since, self._last_alarm_t = "calibrating", None, -math.inf
        self._last_stat, self._last_threshold, self._last_fired = 0.0, math.nan, ""
        self._healthy: dict[str, np.ndarray] | None = None
        self._fault_channel = ""
        self._pause_until_t = -math.inf
        self.set_detector(detector, options)

    # --- configuration ---------------------------------------------------------
    def set_detector(self, name: str, options: dict | None = None) -> None:
        """Switch the active detector (validated; raises ParameterError)."""
        self.options = detector_options(name, options, self.params)
        self.detector = name
        thesis = self.options if name == "thesis-sprt" else thesis_options(self.params)
        self._thesis = ThesisSPRT(**thesis)
        self._thesis_segment = -1
        self._detection: BlockDetection | SampleDetection | None = None
        if name == "thesis-sprt":
            if self._state == "calibrating":
                self._state, self._since = "normal", None
        elif self.calibrations:
            self._build_detectors()

    def calibrate_from(self, samples: dict[str, np.ndarray]) -> None:
        """Calibrate on a healthy recording's samples instead of this stream's start.

        The stream must then carry the same channels as the healthy recording.
        """
        probe = Monitor(self.params, "monitor", None, 1e12, self.startup_s,
                        initial_estimate=self.initial_estimate, nonlinearity_at=self.nonlinearity_at)
        probe.process(samples)
        if len(probe._cal_buffer.get("u", ())) == 0:
            raise ParameterError("calibration", "recording",
                                 f"a healthy recording longer than startup_s = {self.startup_s} s")
        self.channels = probe.channels
        self._start_stream()
        self._fit(probe._cal_buffer, self.params.sample_rate_hz)
        for cal in self.calibrations.values():
            cal.source = "recording"

    def restart_observer(self) -> None:
        """The rig jumped (a looped simulation or replay starting over): restart the
        observer and pause detection for ``startup_s``; calibration is kept."""
        if self.generator is None:
            return
        self.generator = ResidualGenerator(self.params, self.channels, self.initial_estimate,
                                           self.nonlinearity_at)
        self._pause_until_t = self._last_t + self.startup_s
        if self._detection is not None:
            self._detection.restart()

    def _start_stream(self) -> None:
        self.generator = ResidualGenerator(self.params, self.channels, self.initial_estimate,
                                           self.nonlinearity_at)
        self.settle = SettleTracker(self.params.stroke_m, self.params.sample_rate_hz)

    # --- processing ----------------------------------------------------------------
    def process(self, batch: dict) -> Frame:
        """Validate, generate residuals, detect; returns the frame of accepted samples."""
        kept, counts = self.accept(batch)
        return self.process_accepted(kept, counts)

    def accept(self, batch: dict) -> tuple[dict[str, np.ndarray], dict[str, int]]:
        """Validate a batch only (the contract's drop rules, counted in the state).

        Returns the kept samples, to be passed, in order, to :meth:`process_accepted`
        (a live ingest acknowledges at once and processes once a frame tick).
        """
        arrays, n = as_arrays(batch)
        if self.channels is None and n:
            self.channels = tuple(k for k in FIELDS if k in arrays)
            self._start_stream()
        kept, counts = clean(arrays, n, self._last_t, self.channels)
        for key, value in counts.items():
            self.dropped[key] += value
        if len(kept.get("t", ())):
            self._last_t = float(kept["t"][-1])
            self.accepted += len(kept["t"])
        return kept, counts

    def process_accepted(self, kept: dict[str, np.ndarray], counts: dict[str, int] | None = None) -> Frame:
        """Residuals and detection for samples that :meth:`accept` kept."""
        counts = counts if counts is not None else dict.fromkeys(DROP_REASONS, 0)
        if not len(kept.get("t", ())):
            return Frame.empty(counts)
        t = kept["t"]
        if self._t0 is None:
            self._t0 = float(t[0])
        res = self.generator.run(kept)
        settled = self.settle.run(t, res.u_v, kept.get("x")) & (t >= self._pause_until_t)
        first_index = self.samples
        self.samples += len(t)
        thesis = self._run_thesis(t, res.residuals["v"])
        lower, upper, total = thesis.lower, thesis.upper, thesis.statistic
        stat, threshold, alarm, fired = self._detect(res, thesis, settled)
        states, events = self._advance_state(t, alarm, fired, first_index, stat, threshold, res)
        measured = {"v": res.velocity_m_s, **{k: kept[k] for k in ("p_a", "p_b") if k in kept}}
        observed = {"v": res.estimate[:, 0], "p_a": res.estimate[:, 1], "p_b": res.estimate[:, 2],
                    "x_sp": res.estimate[:, 3]}
        return Frame(t, res.u_v, measured, observed, res.residuals, total, lower, upper, stat,
                     threshold, alarm, fired, states, events, counts)

    def _run_thesis(self, t: np.ndarray, r: np.ndarray) -> DetectorTrace:
        """The thesis's test on the velocity residual; with ``restart_thesis_chart`` it
        starts afresh every ``THESIS_SEGMENT_S`` of stream time, like the thesis's 2 s runs."""
        if not self.restart_thesis_chart:
            return self._thesis.run(r)
        segment = np.floor((t - self._t0) / THESIS_SEGMENT_S).astype(np.int64)
        cuts = [0, *(np.flatnonzero(np.diff(segment)) + 1).tolist(), len(t)]
        parts = []
        for lo, hi in zip(cuts, cuts[1:]):
            if segment[lo] != self._thesis_segment:
                self._thesis.reset()
                self._thesis_segment = int(segment[lo])
            parts.append(self._thesis.run(r[lo:hi]))
        if len(parts) == 1:
            return parts[0]
        return DetectorTrace(*(np.concatenate([getattr(p, f) for p in parts])
                               for f in ("statistic", "lower", "upper", "alarm", "decision")))

    def _detect(self, res, thesis, settled):
        n = len(res.t_s)
        if self.detector == "thesis-sprt":
            fired = ["v" if a else "" for a in thesis.alarm]
            return thesis.statistic, thesis.upper, thesis.alarm.astype(bool), fired
        stat = np.zeros(n)
        threshold = np.full(n, np.nan)
        alarm = np.zeros(n, bool)
        fired = [""] * n
        if not self.calibrations:
            start = self._collect(res, settled)
            if not self.calibrations:
                return stat, threshold, alarm, fired
        else:  # calibrated beforehand: still skip the observer's start-up transient
            start = int(np.searchsorted(res.t_s, self._t0 + self.startup_s))
        if not self.settle.enabled:
            settled = np.ones(n, bool)
        idx = start + np.flatnonzero(settled[start:])
        if start >= n or not len(idx):  # nothing settled: hold what was shown last
            held = [self._last_fired] * (n - start)
            return (np.concatenate((stat[:start], np.full(n - start, self._last_stat))),
                    np.concatenate((threshold[:start], np.full(n - start, self._last_threshold))), alarm,
                    fired[:start] + held)
        return self._detection.run(res, idx, start, self.samples - n)

    def _collect(self, res, settled) -> int:
        """Buffer calibration data; calibrate once enough has arrived. Returns the
        index in this batch from which detection runs (len(batch) if not yet)."""
        t = res.t_s
        begin, end = self._t0 + self.startup_s, self._t0 + self.startup_s + self.calibration_s
        inside = (t >= begin) & (t < end)
        if inside.any():
            columns = [("u", res.u_v), ("velocity", res.velocity_m_s), ("settled", settled),
                       *res.residuals.items()]
            for name, values in columns:
                self._cal_buffer.setdefault(name, []).append(values[inside])
        if t[-1] >= end:
            self._fit(self._cal_buffer, self.params.sample_rate_hz)
            return int(np.searchsorted(t, end))
        return len(t)

    def _fit(self, buffer: dict[str, list[np.ndarray]], rate: float) -> None:
        data = {k: np.concatenate(v) for k, v in buffer.items()}
        self._cal_buffer = {}
        if len(data.get("u", ())) < 50:
            self.finish_short()
            return
        settled = data["settled"].astype(bool)
        if settled.mean() < MIN_SETTLED_FRACTION or settled.sum() < 50:
            self.settle.enabled = False
            settled = np.ones(len(settled), bool)
            self.warnings.append(
                f"only {data['settled'].mean():.0%} of the calibration data is settled (the command "
                "changes too often), so transients are not excluded from detection")
        healthy = {k: v[settled] for k, v in data.items()}
        self.calibrations = {name: calibrate_channel(name, healthy["u"], healthy["velocity"], healthy[name],
                                                     rate, SIGMA_FLOORS[name])
                             for name in self.generator.names}
        self._healthy = healthy
        self._build_detectors()

    def finish_short(self) -> None:
        """For a recording too short to calibrate on: calibrate on a simulated healthy
        run of the preset instead (its sensor noise, this stream's channels and rate)."""
        if self.calibrations or self.detector == "thesis-sprt" or self.generator is None:
            return
        from hydrofdi.model.commands import parse_command
        from hydrofdi.model.simulate import simulate

        channels = tuple(c for c in self.channels if c != "t")
        params = self.params.replace(channels=channels)
        amplitude = 0.3 if params.area_a_m2 > 0.0015 else 0.1
        healthy = simulate(params, parse_command(f"square:{amplitude:g}:2.1577:0.4635"), [],
                           self.startup_s + self.calibration_s, seed=12345).samples()
        probe = Monitor(params, "monitor", None, self.calibration_s, self.startup_s)
        probe.process(healthy)
        self.calibrations = {name: ChannelCalibration(c.name, c.baseline.zero(), c.calibration, "prior",
                                                      c.warnings) for name, c in probe.calibrations.items()}
        self._healthy = probe._healthy
        if self._healthy is not None:  # allowances from simulated noise, no learned offsets
            for name, cal in probe.calibrations.items():
                self._healthy[name] = self._healthy[name] - cal.baseline.predict(
                    self._healthy["u"], self._healthy["velocity"])
        self._build_detectors()
        self.warnings.append(
            f"the recording is shorter than startup_s + calibration_s = {self.startup_s + self.calibration_s:g} s, "
            f"so the detectors were calibrated on a simulated healthy run of {self.params.name} with its "
            "sensor noise, not on this rig (give a healthy recording with --calibration to calibrate properly)")

    def _warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)

    def _build_detectors(self) -> None:
        """Fresh detectors per channel, thresholds hardened on the healthy data if any."""
        kind = BlockDetection if self.detector == "monitor" else SampleDetection
        args = (self.calibrations, self._healthy, self.options, self.params.sample_rate_hz)
        self._detection = kind(*args) if kind is BlockDetection else kind(self.detector, *args)
        for warning in self._detection.warnings:
            self._warn(warning)
        if self._state == "calibrating":
            self._state, self._since = "normal", None

    # --- state ---------------------------------------------------------------------
    def _advance_state(self, t, alarm, fired, first_index, stat, threshold, res):
        states = [self._state] * len(t)
        events: list[dict] = []
        if self._state == "calibrating" and (self.calibrations or self.detector == "thesis-sprt"):
            self._state = "normal"
        alarm_idx = np.flatnonzero(alarm)
        cursor = 0
        for i in alarm_idx.tolist() + [None]:
            stop = len(t) if i is None else i
            # Clear between alarms once clear_after_s passed without one.
            if self._state == "fault":
                clear_t = self._last_alarm_t + self.clear_after_s
                j = int(np.searchsorted(t, clear_t))
                if cursor <= j < stop:
                    states[cursor:j] = ["fault"] * (j - cursor)
                    self._state, self._since = "normal", float(t[j])
                    events.append({"type": "fault-cleared", "t_s": float(t[j]), "sample": first_index + j})
                    cursor = j
            states[cursor:stop] = [self._state] * (stop - cursor)
            if i is None:
                break
            if self._state != "fault":
                self._state, self._since = "fault", float(t[i])
                self._fault_channel = fired[i]
                events.append({"type": "fault-detected", "t_s": float(t[i]), "sample": first_index + i,
                               "channel": fired[i], "residual": float(res.residuals[fired[i] or "v"][i]),
                               "statistic": float(stat[i]), "threshold": float(threshold[i])})
            self._last_alarm_t = float(t[i])
            states[i] = "fault"
            cursor = i + 1
        if len(t):
            self._last_stat, self._last_threshold, self._last_fired = float(stat[-1]), float(threshold[-1]), fired[-1]
        return states, events

    def state(self) -> dict:
        """The current fault state, as ``GET /api/streams/{id}/state`` reports it."""
        return {"state": self._state, "since_t_s": self._since, "detector": self.detector,
                "statistic": self._last_stat,
                "threshold": None if not math.isfinite(self._last_threshold) else self._last_threshold,
                "channel": (self._fault_channel if self._state == "fault" else self._last_fired) or None,
                "last_t_s": None if self._last_t == -math.inf else self._last_t,
                "samples": self.accepted, "dropped": dict(self.dropped)}

    def calibration_summary(self) -> dict:
        return {"source": next(iter(self.calibrations.values())).source if self.calibrations else None,
                "startup_s": self.startup_s, "calibration_s": self.calibration_s,
                "channels": {name: self._channel_summary(name, cal)
                             for name, cal in self.calibrations.items()}}

    def _channel_summary(self, name: str, cal: ChannelCalibration) -> dict:
        if self._detection is None:
            return cal.to_dict()
        thresholds = [{"h_theory": a, "h": b} for a, b in self._detection.thresholds.get(name, [])]
        return {**cal.to_dict(), "thresholds": thresholds, **self._detection.summary(name)}
