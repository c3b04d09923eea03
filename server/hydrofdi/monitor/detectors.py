"""Detector names and their options: defaults, validation with a message that says what is allowed."""

from __future__ import annotations

import math

from hydrofdi.detect import block_cusum as block
from hydrofdi.monitor.calibration import make_detectors
from hydrofdi.detect import ThesisSPRT
from hydrofdi.errors import ParameterError
from hydrofdi.model.params import Params

DETECTOR_NAMES = ("monitor", "cusum", "variance-cusum", "sprt", "thesis-sprt")
CALIBRATED_OPTIONS = {"false_alarms_per_hour": 0.1, "shift": 1.0, "variance_ratio": 4.0, "clip": 4.0}
MONITOR_OPTIONS = {"false_alarms_per_hour": 0.1, "margin": block.MARGIN, "block_s": block.BLOCK_S}


def thesis_options(params: Params) -> dict:
    return {"alpha": params.sprt_alpha, "beta": params.sprt_beta, "sigma": params.sprt_sigma,
            "theta0": params.sprt_theta0, "theta1": params.sprt_theta1}


def detector_options(name: str, options: dict | None, params: Params) -> dict:
    """Validated options of detector ``name``, defaults filled in."""
    if name not in DETECTOR_NAMES:
        raise ParameterError("detector", name, f"one of {', '.join(DETECTOR_NAMES)}")
    defaults = (thesis_options(params) if name == "thesis-sprt" else
                dict(MONITOR_OPTIONS) if name == "monitor" else dict(CALIBRATED_OPTIONS))
    merged = dict(defaults)
    for key, value in (options or {}).items():
        if key not in defaults:
            raise ParameterError(key, value, f"an option of {name}: {', '.join(defaults)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParameterError(key, value, "a finite number")
        merged[key] = float(value)
    if name == "thesis-sprt":
        ThesisSPRT(**merged)  # validates alpha, beta, sigma, theta0 != theta1
    elif name == "monitor":
        for key in merged:
            if merged[key] <= 0:
                raise ParameterError(key, merged[key], "a number > 0")
    else:
        for key in ("false_alarms_per_hour", "shift", "clip"):
            if merged[key] <= 0:
                raise ParameterError(key, merged[key], "a number > 0")
        if merged["variance_ratio"] <= 1:
            raise ParameterError("variance_ratio", merged["variance_ratio"], "a ratio > 1")
        make_detectors(name, merged, params.sample_rate_hz)  # validates the rest
    return merged
