"""The default ``monitor`` detector: block-mean and block-RMS CUSUMs on every residual channel.

Each channel's settled residual, less its learned baseline r̄(v), is judged by
:class:`hydrofdi.detect.block_cusum.BlockChannel` (0.2 s blocks, allowances
learned in calibration and never below :data:`ALLOWANCE_FLOORS`). The
statistic shown is the leading channel's, in allowance units: threshold 1.
"""

from __future__ import annotations

import numpy as np

from hydrofdi.detect.block_cusum import BlockChannel, calibrate_blocks
from hydrofdi.monitor.calibration import ChannelCalibration, Healthy
from hydrofdi.monitor.residuals import ResidualBatch
from hydrofdi.monitor.stage import Detection, held

# Least allowances (mean, RMS) per channel: what a model error can do that a
# short calibration does not show. SI units of each residual (m/s, Pa, m).
ALLOWANCE_FLOORS = {"v": (3e-4, 3e-4), "p_a": (2e5, 2e5), "p_b": (2e5, 2e5), "p_s": (1.5e5, 1e5),
                    "xv": (3e-4, 3e-4)}
NOISE_FREE_FRACTION = 1e-3  # calibration RMS below this share of the floor: "noise-free"
WHITENESS_PVALUE = 0.01  # Ljung-Box p below this: block means are not white


class BlockDetection:
    """Block CUSUMs per channel; statistic and threshold in allowance units (threshold 1)."""

    def __init__(self, calibrations: dict[str, ChannelCalibration], healthy: Healthy | None,
                 options: dict, sample_rate_hz: float) -> None:
        self.calibrations = calibrations
        self.channels: dict[str, BlockChannel] = {}
        self.warnings: list[str] = []
        self._last: dict[str, float] = {}
        noise_free = []
        for name, cal in calibrations.items():
            e = (healthy[name] - cal.baseline.predict(healthy["velocity"])
                 if healthy is not None else np.zeros(0))
            floors = ALLOWANCE_FLOORS[name]
            bc = calibrate_blocks(e, sample_rate_hz, options["false_alarms_per_hour"], floors,
                                  options["margin"], options["block_s"])
            self.channels[name] = BlockChannel(bc)
            if healthy is not None and bc.calibration_max_rms < NOISE_FREE_FRACTION * floors[1]:
                noise_free.append(f"{name} (floor {bc.mean_allowance:.3g})")
            data_driven = bc.mean_allowance > floors[0]
            if data_driven and bc.ljung_box_pvalue is not None and bc.ljung_box_pvalue < WHITENESS_PVALUE:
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

    def run(self, res: ResidualBatch, idx: np.ndarray, start: int, offset: int) -> Detection:
        n = len(res.t_s)
        alarm = np.zeros(n, bool)
        alarmed: dict[int, tuple[float, str]] = {}  # sample -> (statistic, channel) of alarms
        rows, names = [], []
        for name, channel in self.channels.items():
            cal = self.calibrations[name]
            e = res.residuals[name][idx] - cal.baseline.predict(res.velocity_m_s[idx])
            ends, s, a = channel.run(e, idx + offset)  # global indices across batches
            ends = ends - offset
            s = s / channel.calibration.h
            for j, value in zip(ends[a].tolist(), s[a].tolist()):
                alarm[j] = True
                if value > alarmed.get(j, (0.0, ""))[0]:  # several channels at once: the strongest
                    alarmed[j] = (value, name)
            rows.append(held(s, ends, n, self._last.get(name, 0.0)))
            if len(s):
                self._last[name] = float(s[-1])
            names.append(name)
        per_channel = np.vstack(rows)
        lead = np.argmax(per_channel, axis=0)
        stat = per_channel[lead, np.arange(n)]
        # Who leads, per sample: "" before ``start``, the alarming channel where one alarmed.
        fired_names = np.full(n, "", dtype=np.array(names).dtype)
        fired_names[start:] = np.array(names)[lead[start:]]
        for j, (_, name) in alarmed.items():
            fired_names[j] = name
        threshold = np.full(n, np.nan)
        threshold[start:] = 1.0
        return Detection(stat, threshold, alarm, fired_names.tolist())
