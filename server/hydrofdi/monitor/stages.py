"""The detection stage of the monitor, once calibrated: every residual channel judged.

Two implementations share one interface (``run``, ``thresholds``, ``summary``,
``restart``):

:class:`BlockDetection`   the default ``monitor``: block-mean and block-RMS
                          CUSUMs per channel (``block.py``)
:class:`SampleDetection`  ``cusum``, ``variance-cusum``, ``sprt``: per-sample
                          detectors on prewhitened, standardised residuals
                          (``channel_detector.py``)

``run`` takes the residual batch, the indices of the settled samples it may
judge, and returns per-sample arrays ``(statistic, threshold, alarm, fired)``:
``fired`` names, per sample, the channel that alarmed or else the one whose
statistic leads. Between judged samples the last values are held.
"""

from __future__ import annotations

import numpy as np

from hydrofdi.detect import block_cusum as block
from hydrofdi.monitor.calibration import ChannelCalibration, harden_thresholds, make_detectors

Healthy = dict[str, np.ndarray]  # calibration samples: u, velocity, and one array per channel


def _held(values_at: np.ndarray, at: np.ndarray, n: int, before: float) -> np.ndarray:
    """Per-sample array: ``values_at[i]`` from sample ``at[i]`` on, ``before`` until the first."""
    holder = np.full(n, -1)
    holder[at] = np.arange(len(at))
    holder = np.maximum.accumulate(holder)
    if not len(values_at):
        return np.full(n, before)
    return np.where(holder >= 0, values_at[np.maximum(holder, 0)], before)


class BlockDetection:
    """Block CUSUMs per channel; statistic and threshold in allowance units (threshold 1)."""

    def __init__(self, calibrations: dict[str, ChannelCalibration], healthy: Healthy | None,
                 options: dict, sample_rate_hz: float) -> None:
        self.calibrations = calibrations
        self.channels: dict[str, block.BlockChannel] = {}
        self.warnings: list[str] = []
        self._last: dict[str, float] = {}
        noise_free = []
        for name, cal in calibrations.items():
            e = (healthy[name] - cal.baseline.predict(healthy["u"], healthy["velocity"])
                 if healthy is not None else np.zeros(0))
            bc = block.calibrate_blocks(name, e, sample_rate_hz, options["false_alarms_per_hour"],
                                        options["margin"], options["block_s"])
            self.channels[name] = block.BlockChannel(bc)
            if healthy is not None and bc.calibration_max_rms < 1e-3 * block.FLOORS[name][1]:
                noise_free.append(f"{name} (floor {bc.mean_allowance:.3g})")
            data_driven = bc.mean_allowance > block.FLOORS[name][0]
            if data_driven and bc.ljung_box_pvalue is not None and bc.ljung_box_pvalue < 0.01:
                self.warnings.append(
                    f"{name}: calibration block means are not white (Ljung-Box p = "
                    f"{bc.ljung_box_pvalue:.2g}); the allowance of {bc.mean_allowance:.3g} carries "
                    "the false-alarm protection")
        if noise_free:
            self.warnings.append("the calibration residual is (nearly) noise-free, so its spread "
                                 "cannot set the allowances; they are floored at the model "
                                 "uncertainty: " + ", ".join(noise_free))

    @property
    def thresholds(self) -> dict[str, list[tuple[float, float]]]:
        return {name: [(c.calibration.h, c.calibration.h)] for name, c in self.channels.items()}

    def summary(self, name: str) -> dict:
        return {"blocks": self.channels[name].calibration.to_dict()}

    def restart(self) -> None:
        for channel in self.channels.values():
            channel.drop_partial_block()

    def run(self, res, idx: np.ndarray, start: int, offset: int):
        n = len(res.t_s)
        alarm = np.zeros(n, bool)
        fired = [""] * n
        best = np.zeros(n)
        rows, names = [], []
        for name, channel in self.channels.items():
            cal = self.calibrations[name]
            e = res.residuals[name][idx] - cal.baseline.predict(res.u_v[idx], res.velocity_m_s[idx])
            ends, s, a = channel.run(e, idx + offset)  # global indices across batches
            ends = ends - offset
            s = s / channel.calibration.h
            for j, value in zip(ends[a].tolist(), s[a].tolist()):
                alarm[j] = True
                if value > best[j]:  # several channels at once: name the strongest
                    best[j], fired[j] = value, name
            rows.append(_held(s, ends, n, self._last.get(name, 0.0)))
            if len(s):
                self._last[name] = float(s[-1])
            names.append(name)
        per_channel = np.vstack(rows)
        lead = np.argmax(per_channel, axis=0)
        stat = per_channel[lead, np.arange(n)]
        for j in range(start, n):
            if not fired[j]:
                fired[j] = names[lead[j]]
        threshold = np.full(n, np.nan)
        threshold[start:] = 1.0
        return stat, threshold, alarm, fired


class SampleDetection:
    """Per-sample detectors on each channel's standardised, prewhitened residual."""

    def __init__(self, kind: str, calibrations: dict[str, ChannelCalibration], healthy: Healthy | None,
                 options: dict, sample_rate_hz: float) -> None:
        self.calibrations = calibrations
        self.clip = options["clip"]
        self.detectors, self.whiteners, self._thresholds = {}, {}, {}
        self.warnings = [w for cal in calibrations.values() for w in cal.warnings]
        self._last = (0.0, np.nan, "")
        for name, cal in calibrations.items():
            detectors = make_detectors(kind, options, sample_rate_hz)
            if healthy is not None:
                z = cal.standardise(cal.calibration.prewhitener(), healthy["u"], healthy["velocity"],
                                    healthy[name], self.clip)
                self._thresholds[name] = harden_thresholds(detectors, z)
            else:
                self._thresholds[name] = [(d.threshold, d.threshold) for d in detectors]
            self.detectors[name] = detectors
            self.whiteners[name] = cal.calibration.prewhitener()

    @property
    def thresholds(self) -> dict[str, list[tuple[float, float]]]:
        return self._thresholds

    def summary(self, name: str) -> dict:
        return {}

    def restart(self) -> None:
        pass

    def run(self, res, idx: np.ndarray, start: int, offset: int):
        n = len(res.t_s)
        stats, thresholds, alarms, names = [], [], [], []
        for name, detectors in self.detectors.items():
            z = self.calibrations[name].standardise(self.whiteners[name], res.u_v[idx],
                                                    res.velocity_m_s[idx], res.residuals[name][idx],
                                                    self.clip)
            for det in detectors:
                trace = det.run(z)
                stats.append(trace.statistic)
                thresholds.append(trace.upper)
                alarms.append(trace.alarm)
                names.append(name)
        stats, thresholds, alarms = np.vstack(stats), np.vstack(thresholds), np.vstack(alarms)
        cols = np.arange(len(idx))
        lead = np.argmax(stats / thresholds, axis=0)
        judged_alarm = alarms.any(axis=0)
        # The channel that fired: the first alarming detector, else the leading one.
        lead = np.where(judged_alarm, np.argmax(alarms, axis=0), lead)
        alarm = np.zeros(n, bool)
        alarm[idx] = judged_alarm
        last_stat, last_threshold, last_name = self._last
        stat = _held(stats[lead, cols], idx, n, last_stat)
        threshold = _held(thresholds[lead, cols], idx, n, last_threshold)
        lead_names = np.array([names[i] for i in lead] or [""], dtype=object)
        fired = _held_names(lead_names, idx, n, last_name)
        self._last = (float(stat[-1]), float(threshold[-1]), fired[-1])
        fired[:start] = [""] * start
        stat[:start], threshold[:start] = 0.0, np.nan
        return stat, threshold, alarm, fired


def _held_names(names: np.ndarray, at: np.ndarray, n: int, before: str) -> list[str]:
    holder = np.full(n, -1)
    holder[at] = np.arange(len(at))
    holder = np.maximum.accumulate(holder)
    return [before if h < 0 else names[h] for h in holder.tolist()]
