"""Detection on one residual channel: baseline, prewhitening, detectors.

For a calibrated channel the chain is

    r  ->  r − r̄(u, v)  (baseline.RegimeBaseline)  ->  AR prewhitening
       ->  z = clip(e/σ_e, ±clip)  ->  CUSUM(s) on z (μ0 = 0, σ = 1),

applied to the settled samples only (``settle.py``).

The clip (a Huber-type bound, default 4σ) stops one outlier, a sensor spike
or a short transient the model does not know, from deciding alone, while a
sustained shift still accumulates at up to clip − k per sample.

Thresholds come from the target false-alarm rate through Siegmund's
approximation (mean CUSUM) or the run-length integral equation (variance
CUSUM). That theory assumes i.i.d. Gaussian innovations; model mismatch on a
real rig makes the healthy residual heavier-tailed. So each threshold is
also checked against the calibration data: it is raised to ``margin`` × the
largest statistic the healthy calibration data reached (reported as
``h_theory`` and ``h`` in the calibration summary).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hydrofdi.monitor.baseline import RegimeBaseline
from hydrofdi.detect import Calibration, Cusum, Prewhitener, VarianceCusum, calibrate, calibrated_detector
from hydrofdi.detect.base import Detector
from hydrofdi.detect.calibrate import MIN_SAMPLES

EMPIRICAL_MARGIN = 1.5


@dataclass
class ChannelCalibration:
    """Everything learned about one channel from fault-free data."""

    name: str
    baseline: RegimeBaseline
    calibration: Calibration
    source: str  # "data" or "prior"
    warnings: list[str] = field(default_factory=list)

    def standardise(self, prewhitener: Prewhitener, u_v: np.ndarray, v_m_s: np.ndarray,
                    residual: np.ndarray, clip: float) -> np.ndarray:
        e = prewhitener.run(residual - self.baseline.predict(u_v, v_m_s))
        return np.clip(e / self.calibration.innovation_sigma, -clip, clip)

    def to_dict(self) -> dict:
        return {"channel": self.name, "source": self.source, "baseline": self.baseline.to_dict(),
                **self.calibration.to_dict()}


def calibrate_channel(name: str, u_v: np.ndarray, v_m_s: np.ndarray, residual: np.ndarray,
                      sample_rate_hz: float, sigma_floor: float) -> ChannelCalibration:
    baseline = RegimeBaseline.fit(u_v, v_m_s, residual)
    cal = calibrate(residual - baseline.predict(u_v, v_m_s), sample_rate_hz, sigma_floor)
    return ChannelCalibration(name, baseline, cal, "data", [f"{name}: {w}" for w in cal.warnings])


def make_detectors(kind: str, options: dict, sample_rate_hz: float) -> list[Detector]:
    """Fresh detectors on standardised innovations for detector ``kind``."""
    fa = options["false_alarms_per_hour"]
    # Split the false-alarm budget over the detectors of the channel.
    if kind == "monitor":
        fa = fa / 2
    detectors: list[Detector] = []
    if kind in ("monitor", "cusum"):
        detectors.append(Cusum(mu0=0.0, sigma=1.0, shift=options["shift"], false_alarms_per_hour=fa,
                               sample_rate_hz=sample_rate_hz))
    if kind in ("monitor", "variance-cusum"):
        detectors.append(VarianceCusum(mu0=0.0, sigma=1.0, variance_ratio=options["variance_ratio"],
                                       false_alarms_per_hour=fa, sample_rate_hz=sample_rate_hz))
    if kind == "sprt":
        # A unit-σ, white calibration: the input is already standardised innovations.
        unit = calibrate(np.zeros(MIN_SAMPLES), sample_rate_hz, 1.0)
        detectors.append(calibrated_detector("sprt", unit, sample_rate_hz, fa, options["shift"]))
    return detectors


def harden_thresholds(detectors: list[Detector], z: np.ndarray) -> list[tuple[float, float]]:
    """Raise each CUSUM's h to EMPIRICAL_MARGIN × its largest value on healthy ``z``.

    Returns (h_theory, h) per detector and replaces the detectors in place.
    """
    out = []
    for i, det in enumerate(detectors):
        if isinstance(det, Cusum):
            probe = Cusum(mu0=0.0, sigma=1.0, k=det.k, h=1e300, sides=det.sides)
        elif isinstance(det, VarianceCusum):
            probe = VarianceCusum(mu0=0.0, sigma=1.0, variance_ratio=det.variance_ratio, h=1e300)
        else:
            out.append((det.threshold, det.threshold))
            continue
        peak = float(probe.run(z).statistic.max()) if len(z) else 0.0
        h_theory = det.h
        h = max(h_theory, EMPIRICAL_MARGIN * peak)
        if h > h_theory:
            if isinstance(det, Cusum):
                detectors[i] = Cusum(mu0=0.0, sigma=1.0, k=det.k, h=h, sides=det.sides)
            else:
                detectors[i] = VarianceCusum(mu0=0.0, sigma=1.0, variance_ratio=det.variance_ratio, h=h)
        out.append((h_theory, h))
    return out
