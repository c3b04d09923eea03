"""Analyse a recording: read it, run the monitor over it, report the detections.

:func:`analyze_file` is what ``hydrofdi analyze`` and ``POST /api/analyses``
both run, so the CLI and the server always agree. The result is one JSON
object (see :func:`analyze_file`); :func:`write_results_mcap` and
:func:`write_results_csv` store the per-sample results.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hydrofdi.errors import ParameterError
from hydrofdi.io import open_recording
from hydrofdi.io.recording_metadata import params_for
from hydrofdi.model.params import Params
from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.monitor import Monitor

BATCH_SAMPLES = 65536


@dataclass
class Analysis:
    """``result``: the ``--json`` object. ``traces``: per-sample arrays (the frame keys,
    plus ``r_<channel>`` residuals and ``state``) when asked for."""

    result: dict
    traces: dict[str, np.ndarray] = field(default_factory=dict)


def analyze_file(path: str, *, preset: str | None = None, detector: str | None = None,
                 options: dict | None = None, calibration_s: float = 10.0,
                 calibration_path: str | None = None, channel_map: dict | None = None,
                 progress: Callable[[float], None] | None = None, keep_traces: bool = False,
                 ) -> Analysis:
    """Run the monitor over the recording at ``path``.

    The result has ``samples``, ``duration_s``, ``sample_rate_hz``, ``preset``,
    ``detector`` (name and options; for ``thesis-sprt`` also ``slope``,
    ``h0``, ``h1``), ``calibration``, ``warnings``, ``dropped``,
    ``channels``, ``detections`` (``{t_s, sample, residual, statistic,
    threshold, channel}`` in time order: each start of a fault episode) and
    ``cleared`` (``{t_s, sample}``). Raises ``RecordingError``,
    ``ParameterError`` or ``SpecError`` with a message for the user.
    """
    recording = open_recording(path, channel_map=channel_map)
    warnings: list[str] = []
    params = params_for(recording.metadata, preset, warnings)
    if "sample_rate_hz" not in recording.metadata:
        params = _with_measured_rate(params, recording, warnings)
    monitor = Monitor(params, detector or "monitor", options, calibration_s=calibration_s,
                      restart_thesis_chart=False)
    if calibration_path is not None:
        healthy_recording = open_recording(calibration_path, channel_map=channel_map)
        if healthy_recording.channels != recording.channels:
            raise ParameterError("calibration", calibration_path,
                                 f"a healthy recording with the same channels as {path} "
                                 f"({', '.join(recording.channels)}); it has "
                                 f"{', '.join(healthy_recording.channels)}")
        monitor.calibrate_from(healthy_recording.read_all())
    elif recording.message_count is not None and monitor.detector != "thesis-sprt":
        if recording.message_count / params.sample_rate_hz < monitor.startup_s + calibration_s:
            monitor.channels = tuple(recording.channels)
            _prepare_short(monitor)
    frames = _run(monitor, recording, progress)
    if not monitor.calibrations and monitor.detector != "thesis-sprt" and frames:
        # Too short to calibrate, and the file did not say so up front: rerun on priors.
        monitor = Monitor(params, detector or "monitor", options, calibration_s=calibration_s,
                          restart_thesis_chart=False)
        monitor.channels = tuple(recording.channels)
        _prepare_short(monitor)
        frames = _run(monitor, recording, progress)
    warnings = recording.warnings + warnings + monitor.warnings
    result = json_safe(_summary(monitor, frames, params, recording, warnings))
    traces = _traces(frames) if keep_traces else {}
    if progress:
        progress(1.0)
    return Analysis(result, traces)


def json_safe(value):
    """``value`` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return value


def _with_measured_rate(params: Params, recording, warnings: list[str]) -> Params:
    """A file that does not state its rate: take the median sample interval of its start."""
    with contextlib.closing(recording.iter_batches(4096)) as batches:
        first = next(batches, None)
    if first is None or len(first["t"]) < 3:
        return params
    rate = 1.0 / float(np.median(np.diff(first["t"])))
    warnings.append(f"the file does not state sample_rate_hz; measured {rate:.6g} Hz from its first "
                    f"{len(first['t'])} samples (the {params.name} preset says {params.sample_rate_hz:g})")
    return params.replace(sample_rate_hz=rate)


def _prepare_short(monitor: Monitor) -> None:
    monitor._start_stream()
    monitor.finish_short()


def _run(monitor: Monitor, recording, progress) -> list[Frame]:
    frames = []
    for batch in recording.iter_batches(BATCH_SAMPLES):
        frames.append(monitor.process(batch))
        if progress:
            progress(min(recording.progress, 0.999))
    return frames


def _summary(monitor: Monitor, frames: list[Frame], params: Params, recording, warnings) -> dict:
    events = [e for f in frames for e in f.events]
    t_first = next((float(f.t_s[0]) for f in frames if len(f)), math.nan)
    t_last = next((float(f.t_s[-1]) for f in reversed(frames) if len(f)), math.nan)
    detector = {"name": monitor.detector, "options": dict(monitor.options)}
    if monitor.detector == "thesis-sprt":
        thesis = monitor._thesis
        detector.update(slope=thesis.slope, h0=thesis.h0, h1=thesis.h1,
                        note="thesis eqs. 7.25/7.26 and its rule, verbatim (reproduction, not a sound test)")
    return {
        "file": recording.path,
        "samples": monitor.samples,
        "duration_s": (t_last - t_first) if monitor.samples else 0.0,
        "sample_rate_hz": params.sample_rate_hz,
        "preset": params.name,
        "channels": list(recording.channels),
        "residuals": list(monitor.generator.names) if monitor.generator else [],
        "detector": detector,
        "calibration": monitor.calibration_summary(),
        "warnings": warnings,
        "dropped": dict(monitor.dropped),
        "detections": [{k: e[k] for k in ("t_s", "sample", "residual", "statistic", "threshold", "channel")}
                       for e in events if e["type"] == "fault-detected"],
        "cleared": [{"t_s": e["t_s"], "sample": e["sample"]} for e in events if e["type"] == "fault-cleared"],
        "state": monitor.state(),
    }


def _traces(frames: list[Frame]) -> dict[str, np.ndarray]:
    frames = [f for f in frames if len(f)]
    if not frames:
        return {}
    cat = np.concatenate
    out = {"t": cat([f.t_s for f in frames]), "u": cat([f.u_v for f in frames])}
    for name in ("v", "p_a", "p_b"):
        if name in frames[0].measured:
            out[f"{name}_measured"] = cat([f.measured[name] for f in frames])
        out[f"{name}_observed"] = cat([f.observed[name] for f in frames])
    out["residual"] = cat([f.residuals["v"] for f in frames])
    for name in frames[0].residuals:
        out[f"r_{name}"] = cat([f.residuals[name] for f in frames])
    for key, attr in (("residual_sum", "residual_sum"), ("line_lower", "line_lower"),
                      ("line_upper", "line_upper"), ("statistic", "statistic"),
                      ("threshold", "threshold"), ("alarm", "alarm")):
        out[key] = cat([getattr(f, attr) for f in frames])
    out["state"] = np.array([s for f in frames for s in f.state])
    return out

