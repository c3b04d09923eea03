"""A rig's baseline: what calibration learned on its healthy recording, stored, and started from.

Commissioning learns, once, what a rig looks like healthy (:func:`learn_baseline`):
each residual channel's regime baseline r̄(v) and noise model (``monitor/calibration.py``),
the healthy samples the detectors harden their thresholds on, and the balances'
healthy parameters θ₀, whitening and long-run factor κ (``monitor/diagnosis.py``,
thesis §4.3). The result is a plain JSON-serialisable dict, versioned
(``BASELINE_VERSION``), with the preset, the sample rate and the channels it was
learned with; arrays are stored exactly (little-endian float64, base64).

A later stream or recording of the rig starts from it (:func:`start_monitor`,
``analyze_file(..., baseline=...)``): nothing is relearned, so a fault present
from the first sample is found and sized against the rig's own healthy state. A
baseline that does not fit (another preset, sample rate or set of channels)
raises :class:`BaselineMismatch` naming what differs.

Example
-------
    baseline = learn_baseline(healthy_samples, preset("thesis-sim"))
    json.dumps(baseline)                      # stored by RigStore.commission
    monitor = Monitor(preset("thesis-sim"))
    start_monitor(monitor, baseline)          # judges from the first sample on
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from hydrofdi.detect import Calibration
from hydrofdi.errors import NotFoundError, ParameterError
from hydrofdi.model.params import Params
from hydrofdi.monitor.baseline import RegimeBaseline
from hydrofdi.monitor.calibrating import BaselineMismatch, CalibratedStart
from hydrofdi.monitor.calibration import ChannelCalibration
from hydrofdi.monitor.diagnosis import Healthy as HealthyBalances
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.monitor.valve_fit import Valve

__all__ = ["BASELINE_VERSION", "BaselineMismatch", "learn_baseline", "start_monitor", "check_fits",
           "baseline_summary"]

BASELINE_VERSION = 1
RATE_TOLERANCE = 1e-6  # relative: the same sample rate, up to its printing


def learn_baseline(samples: dict[str, np.ndarray], params: Params, startup_s: float = 0.5) -> dict[str, Any]:
    """Learn a rig's baseline on a healthy recording's samples (module docstring).

    Parameters
    ----------
    samples : t (s), u (V) and the recorded channels, as a recording reads them.
    params : the rig's preset (maybe overridden); its name and sample rate are stored.
    startup_s : the observer's start-up skipped before learning, s.

    Raises ParameterError when the recording is too short to learn from.
    """
    monitor = Monitor(params, startup_s=startup_s)
    monitor.calibrate_from(samples)
    start = monitor.calibration.learned(monitor)
    if start is None:
        raise ParameterError("recording", f"{len(samples.get('t', ()))} samples",
                             "a healthy recording long enough to calibrate on")
    return {"version": BASELINE_VERSION, "preset": params.name, "sample_rate_hz": params.sample_rate_hz,
            "channels": list(start.channels), "startup_s": startup_s,
            "gate_on_settling": start.gate_on_settling, "warnings": list(monitor.warnings),
            "calibrations": {k: _channel_to_dict(c) for k, c in start.calibrations.items()},
            "healthy_samples": {k: _array(v) for k, v in start.healthy.items()},
            "balances": _balances_to_dict(start.balances)}


def check_fits(baseline: dict[str, Any], params: Params, channels: tuple[str, ...] | None = None) -> None:
    """Raise :class:`BaselineMismatch` unless ``baseline`` fits ``params`` (and ``channels``,
    when known); ParameterError for a baseline of another version."""
    if baseline.get("version") != BASELINE_VERSION:
        raise ParameterError("baseline version", baseline.get("version"),
                             f"{BASELINE_VERSION} (commission the rig again with this version)")
    if baseline["preset"] != params.name:
        raise BaselineMismatch("preset", baseline["preset"], params.name)
    rate = float(baseline["sample_rate_hz"])
    if not math.isclose(rate, params.sample_rate_hz, rel_tol=RATE_TOLERANCE):
        raise BaselineMismatch("sample rate", f"{rate:g} Hz", f"{params.sample_rate_hz:g} Hz")
    if channels is not None and tuple(channels) != tuple(baseline["channels"]):
        raise BaselineMismatch("channels", ", ".join(baseline["channels"]), ", ".join(channels))


def start_monitor(monitor: Monitor, baseline: dict[str, Any]) -> None:
    """Make ``monitor`` start from ``baseline`` instead of calibrating (checked first:
    :func:`check_fits`; the stream's channels are checked when its first batch fixes them)."""
    check_fits(baseline, monitor.params, monitor.channels)
    monitor.calibration.start_from(monitor, _start(baseline))


def starter_for(baseline_of: Callable[[str], dict[str, Any] | None],
                rig_id: str) -> Callable[[Monitor], None] | None:
    """How a live monitor of ``rig_id`` starts from the rig's baseline (``baseline_of(rig_id)``,
    e.g. ``RigStore.baseline``), or None when the rig is unknown or not commissioned."""
    try:
        baseline = baseline_of(rig_id)
    except NotFoundError:
        return None
    if baseline is None:
        return None
    return functools.partial(start_monitor, baseline=baseline)


def baseline_summary(baseline: dict[str, Any]) -> dict[str, Any]:
    """The small part of a baseline worth showing (``GET /api/rigs/{id}``): preset, rate,
    channels, the balances' healthy parameters and each channel's noise."""
    balances = _start(baseline).balances
    theta = {}
    if balances is not None:
        for name in ("C_i", "C_o", "b", "f_d", "p_s0"):
            value = balances.value(name, math.nan)
            if math.isfinite(value):
                theta["beta" if name == "b" else "p_s" if name == "p_s0" else name] = (
                    1.0 / value if name == "b" and value > 0 else value)
    return {"version": baseline["version"], "preset": baseline["preset"],
            "sample_rate_hz": baseline["sample_rate_hz"], "channels": baseline["channels"],
            "healthy": theta, "windows": balances.windows if balances is not None else 0,
            "noise": {k: c["calibration"]["innovation_sigma"] for k, c in baseline["calibrations"].items()}}


def _start(baseline: dict[str, Any]) -> CalibratedStart:
    calibrations = {k: _channel_from_dict(c) for k, c in baseline["calibrations"].items()}
    healthy = {k: _from_array(v) for k, v in baseline["healthy_samples"].items()}
    return CalibratedStart(tuple(baseline["channels"]), calibrations, healthy,
                           _balances_from_dict(baseline["balances"]), bool(baseline["gate_on_settling"]),
                           list(baseline.get("warnings", [])))


def _array(values: np.ndarray) -> dict[str, Any]:
    """An array, exactly: dtype, shape and its bytes in base64."""
    a = np.ascontiguousarray(values)
    kind = "bool" if a.dtype == np.bool_ else "<f8"
    data = a.astype(kind).tobytes()
    return {"dtype": kind, "shape": list(a.shape), "base64": base64.b64encode(data).decode("ascii")}


def _from_array(stored: dict[str, Any]) -> np.ndarray:
    raw = base64.b64decode(stored["base64"])
    return np.frombuffer(raw, dtype=np.dtype(stored["dtype"])).reshape(stored["shape"]).copy()


def _number(value: Any) -> Any:
    """A float JSON can hold (NaN and infinities as strings), other values as they are."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _channel_to_dict(cal: ChannelCalibration) -> dict[str, Any]:
    fields = {f.name: _number(getattr(cal.calibration, f.name)) for f in dataclasses.fields(Calibration)}
    fields["ar_coefficients"] = list(cal.calibration.ar_coefficients)
    fields["warnings"] = list(cal.calibration.warnings)
    return {"name": cal.name, "baseline": list(cal.baseline.coefficients), "calibration": fields,
            "warnings": list(cal.warnings)}


def _channel_from_dict(stored: dict[str, Any]) -> ChannelCalibration:
    fields: dict[str, Any] = {k: float(v) if isinstance(v, str) and k != "criterion" else v
                              for k, v in stored["calibration"].items()}
    fields["ar_coefficients"] = tuple(fields["ar_coefficients"])
    calibration = Calibration(**fields)
    return ChannelCalibration(stored["name"], RegimeBaseline(tuple(stored["baseline"])), calibration,
                              "baseline", list(stored["warnings"]))


def _balances_to_dict(balances: HealthyBalances | None) -> dict[str, Any] | None:
    """The balances' healthy fit, field by field (arrays exactly, dicts of arrays per key)."""
    if balances is None:
        return None
    out: dict[str, Any] = {}
    for f in dataclasses.fields(HealthyBalances):
        value = getattr(balances, f.name)
        if isinstance(value, np.ndarray):
            out[f.name] = {"array": _array(value)}
        elif isinstance(value, dict):
            out[f.name] = {"arrays": {k: _array(v) for k, v in value.items()}}
        elif isinstance(value, Valve):  # what calibration learned of the valve (valve_fit.py)
            out[f.name] = {"valve": {k: None if v is None else _number(v)
                                     for k, v in dataclasses.asdict(value).items()}}
        else:
            out[f.name] = {"value": _number(value.item() if isinstance(value, np.generic) else value)}
    return out


def _balances_from_dict(stored: dict[str, Any] | None) -> HealthyBalances | None:
    if stored is None:
        return None
    values: dict[str, Any] = {}
    for name, entry in stored.items():
        if "array" in entry:
            values[name] = _from_array(entry["array"])
        elif "arrays" in entry:
            values[name] = {k: _from_array(v) for k, v in entry["arrays"].items()}
        elif "valve" in entry:
            values[name] = Valve(**{k: float(v) if isinstance(v, str) else v for k, v in entry["valve"].items()})
        else:
            value = entry["value"]
            values[name] = float(value) if isinstance(value, str) else value
    return HealthyBalances(**values)
