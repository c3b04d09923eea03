"""Analyse a recording: read it, run the monitor over it, report the detections.

:func:`analyze_file` is what ``hydrofdi analyze`` and ``POST /api/analyses``
both run, so the CLI and the server always agree. The result is one JSON
object (see :func:`analyze_file`); :func:`write_results_mcap` and
:func:`write_results_csv` store the per-sample results.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timedelta

import numpy as np

from hydrofdi.errors import ParameterError, RecordingError
from hydrofdi.io import METADATA_NAME, open_recording
from hydrofdi.io.chunk_copy import SourceChunks
from hydrofdi.io.recording_metadata import params_for
from hydrofdi.analysis.priors import prior_samples
from hydrofdi.analysis.collect import RunArrays
from hydrofdi.model.params import Params
from hydrofdi.model.reference import reference_samples
from hydrofdi.monitor.contract import FIELDS
from hydrofdi.monitor.detectors import DEFAULT_DETECTOR
from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.monitor import Monitor
from hydrofdi.rigs.baseline import check_fits, start_monitor
from hydrofdi.rigs.commissioning import health_of, recorded_at
from hydrofdi.rigs.health import as_dicts, take_health

BATCH_SAMPLES = 65536
HEALTH_EVERY_S = 60.0  # a rig's health points: one set a minute


@dataclass
class Analysis:
    """``result``: the ``--json`` object. ``traces``: per-sample arrays (the frame keys,
    plus ``r_<channel>`` residuals, ``state`` and ``log_time_ns``, each result's sample's
    log time in the recording) when asked for. ``inputs``: then also the samples as read
    (fields and ``log_time_ns``), for results files that carry their input."""

    result: dict
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    inputs: dict[str, np.ndarray] = field(default_factory=dict)
    #: the recording's chunks, if they hold exactly ``inputs`` (``io/chunk_copy.py``): the
    #: results file copies them instead of encoding the inputs again
    source_chunks: SourceChunks | None = None


def analyze_file(path: str, *, preset: str | None = None, detector: str | None = None,
                 options: dict | None = None, calibration_s: float = 10.0,
                 calibration_path: str | None = None, channel_map: dict | None = None,
                 progress: Callable[[float], None] | None = None, keep_traces: bool = False,
                 baseline: dict | None = None, health_every_s: float | None = None,
                 ) -> Analysis:
    """Run the monitor over the recording at ``path``.

    The result has ``samples``, ``duration_s``, ``sample_rate_hz``, ``preset``,
    ``detector`` (name and options; for ``thesis-sprt`` also ``slope``,
    ``h0``, ``h1``), ``calibration``, ``warnings``, ``dropped``,
    ``channels``, ``detections`` (``{t_s, sample, residual, statistic,
    threshold, channel, diagnosis}``, a ``balances`` one also ``residual_unit`` and
    ``residual_of``, in time order: each start of a fault episode, with
    the diagnosis of the whole episode, see ``monitor/findings.py``) and
    ``cleared`` (``{t_s, sample}``). Raises ``RecordingError``,
    ``ParameterError`` or ``SpecError`` with a message for the user.

    With ``baseline`` (a commissioned rig's, ``rigs/baseline.py``) the monitor starts from
    it instead of calibrating (a baseline that does not fit raises ``BaselineMismatch``).
    With ``health_every_s`` the result also has ``health``: ``[{t_s, points}]``, the
    balances' estimates over each span of about that many seconds (``rigs/health.py``).
    """
    if baseline is not None and calibration_path is not None:
        raise ParameterError("calibration", calibration_path, "none: a commissioned rig starts from its baseline")
    recording = open_recording(path, channel_map=channel_map)
    warnings: list[str] = []
    try:
        params = params_for(recording.metadata, preset, warnings)
    except ParameterError as error:
        raise RecordingError(path, f"its {METADATA_NAME} metadata record is not usable: {error}") from None
    # One read of the file: its first batch tells the rate, then goes to the monitor.
    size = BATCH_SAMPLES if not health_every_s else int(min(BATCH_SAMPLES, max(
        1000, params.sample_rate_hz * health_every_s)))  # a health point at each minute, not each batch
    batches = recording.iter_batches(size, log_times=keep_traces)
    with contextlib.closing(batches):
        first = next(batches, None)
        params = _checked_rate(params, first, "sample_rate_hz" in recording.metadata, warnings)
        monitor = _new_monitor(params, detector, options, calibration_s)
        if baseline is not None:
            check_fits(baseline, params, tuple(k for k in FIELDS if k == "t" or k in recording.channels))
            start_monitor(monitor, baseline)
        else:
            _calibrate(monitor, path, recording, first, calibration_path, channel_map)
        rest = itertools.chain([first] if first is not None else [], batches)
        health: list[dict] | None = [] if health_every_s else None
        frames, collected = _run(monitor, rest, recording, progress, keep_traces, health)
    if not monitor.calibrations and monitor.detection.calibrated and frames:
        # Too short to calibrate, and the file did not say so up front: rerun on priors.
        if collected is not None:
            collected.close()
        monitor = _new_monitor(params, detector, options, calibration_s)
        _calibrate_on_prior(monitor, recording, first)
        frames, collected = _run(monitor, recording.iter_batches(BATCH_SAMPLES, log_times=keep_traces),
                                 recording, progress, keep_traces)
    warnings = recording.warnings + warnings + monitor.warnings
    summary = _summary(monitor, frames, params, recording, warnings)
    if health is not None:
        t_first = next((float(f.t_s[0]) for f in frames if len(f)), 0.0)
        summary["health"] = [{**h, "offset_s": h["t_s"] - t_first} for h in _health_at(monitor, health, 0.0)]
    result = json_safe(summary)
    traces, samples = collected.finish() if collected is not None else ({}, {})
    chunks = recording.own_chunks(samples["log_time_ns"]) if "log_time_ns" in samples else None
    if progress:
        progress(1.0)
    return Analysis(result, traces, samples, chunks)


def analyze_for_rig(store, rig_id: str, path: str, at: datetime | None = None, **options) -> Analysis:
    """Analyse the recording at ``path`` as rig ``rig_id``'s: from its stored baseline (as
    today, calibrating on the recording's own start, when it is not commissioned), with a
    set of health points a minute; then record the analysis and the health points in
    ``store`` (a :class:`~hydrofdi.rigs.store.RigStore`) at wall-clock times, the
    recording's (:func:`~hydrofdi.rigs.commissioning.recorded_at`, or ``at``) plus each
    point's offset in it. ``options`` go to :func:`analyze_file`. The result also has
    ``rig``, ``recorded_at`` and ``commissioned``."""
    baseline = store.baseline(rig_id)
    when = recorded_at(path, at)
    analysis = analyze_file(path, baseline=baseline, health_every_s=HEALTH_EVERY_S, **options)
    result = analysis.result
    result.update(rig=rig_id, recorded_at=when.isoformat(), commissioned=baseline is not None)
    store.ensure_rig(rig_id, result["preset"])
    store.record_analysis(rig_id, result, when, str(path))
    for entry in result["health"]:
        store.record_health(rig_id, when + timedelta(seconds=entry["offset_s"]),
                            [health_of(p) for p in entry["points"]])
    return analysis


def _calibrate(monitor: Monitor, path: str, recording, first: dict | None,
               calibration_path: str | None, channel_map: dict | None) -> None:
    """Calibrate on the healthy recording named, or on priors when the file is known to
    be too short; otherwise the monitor calibrates on the file's own first seconds."""
    if calibration_path is not None:
        healthy_recording = open_recording(calibration_path, channel_map=channel_map)
        if healthy_recording.channels != recording.channels:
            raise ParameterError("calibration", calibration_path,
                                 f"a healthy recording with the same channels as {path} "
                                 f"({', '.join(recording.channels)}); it has "
                                 f"{', '.join(healthy_recording.channels)}")
        monitor.calibrate_from(healthy_recording.read_all())
    elif recording.message_count is not None and monitor.detection.calibrated:
        if recording.message_count / monitor.params.sample_rate_hz < monitor.calibration.span_s:
            _calibrate_on_prior(monitor, recording, first)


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


RATE_TOLERANCE = 0.05  # a stated rate more than 5 % off the measured one is not believed
RATE_PROBE_SAMPLES = 4096


def _checked_rate(params: Params, first: dict | None, stated: bool, warnings: list[str]) -> Params:
    """The rate to analyse at: the file's stated rate if its samples bear it out, else the
    median sample interval of its first samples (warned). ``first`` is the file's first
    batch. A rate beyond what the monitor takes (see ``model/params.py``) is a
    ParameterError, before any work is done."""
    if first is None or len(first["t"]) < 3:
        return params
    t = first["t"][:RATE_PROBE_SAMPLES]
    rate = float(f"{1.0 / float(np.median(np.diff(t))):.6g}")  # 200 Hz, not 199.99999999999983
    if not stated:
        warnings.append(f"the file does not state sample_rate_hz; measured {rate:.6g} Hz from its first "
                        f"{len(t)} samples (the {params.name} preset says {params.sample_rate_hz:g})")
    elif abs(rate / params.sample_rate_hz - 1.0) > RATE_TOLERANCE:
        warnings.append(f"the file states sample_rate_hz = {params.sample_rate_hz:g}, but its first "
                        f"{len(t)} samples come at {rate:.6g} Hz; analysed at {rate:.6g} Hz")
    else:
        return params
    return params.replace(sample_rate_hz=rate)


def _new_monitor(params: Params, detector: str | None, options: dict | None,
                 calibration_s: float) -> Monitor:
    return Monitor(params, detector or DEFAULT_DETECTOR, options, calibration_s=calibration_s,
                   restart_thesis_chart=False, prior=reference_samples)


def _calibrate_on_prior(monitor: Monitor, recording, first: dict | None) -> None:
    """A recording too short to calibrate on: calibrate on a reference run of its preset,
    as noisy as the recording (``priors.py``); ``first`` is its first batch."""
    head = {k: v for k, v in (first or {}).items() if k != "log_time_ns"}
    duration_s = monitor.calibration.span_s
    samples, noise = prior_samples(monitor.params, head, tuple(recording.channels), duration_s)
    monitor.calibrate_from(samples, prior=True, prior_noise=noise)


def _run(monitor: Monitor, batches, recording, progress, keep_traces: bool = False,
         health: list[dict] | None = None) -> tuple[list[Frame], RunArrays | None]:
    """Frames of every batch, and with ``keep_traces`` the run's arrays gathered as it goes
    (each frame with its batch as read, log times included; ``collect.py``); into
    ``health`` (if given) the health points of each batch."""
    frames = []
    collected = RunArrays(recording.message_count) if keep_traces else None
    try:
        for batch in batches:
            frames.append(monitor.process({k: v for k, v in batch.items() if k != "log_time_ns"}
                                          if collected is not None else batch))
            if collected is not None:
                collected.add(frames[-1], batch)
            if health is not None:  # a batch is health_every_s long (analyze_file)
                _health_at(monitor, health, 0.0)
            if progress:
                progress(min(recording.progress, 0.999))
    except BaseException:
        if collected is not None:
            collected.close()
        raise
    return frames, collected


def _health_at(monitor: Monitor, health: list[dict], every_s: float) -> list[dict]:
    """Append the health points since the last ones to ``health`` once they span ``every_s``."""
    if monitor.balance_totals.duration_s >= every_s:
        span, points = take_health(monitor)
        if span is not None and points:
            health.append({"t_s": span.t_s[1], "span_s": span.duration_s, "points": as_dicts(points)})
    return health


def _summary(monitor: Monitor, frames: list[Frame], params: Params, recording, warnings) -> dict:
    events = [e for f in frames for e in f.events]
    monitor.diagnosis()  # an episode still open at the end: its diagnosis over all of it
    diagnoses = monitor.diagnoses
    t_first = next((float(f.t_s[0]) for f in frames if len(f)), math.nan)
    t_last = next((float(f.t_s[-1]) for f in reversed(frames) if len(f)), math.nan)
    return {
        "file": recording.path,
        "samples": monitor.samples,
        "duration_s": (t_last - t_first) if monitor.samples else 0.0,
        "sample_rate_hz": params.sample_rate_hz,
        "preset": params.name,
        "channels": list(recording.channels),
        "residuals": list(monitor.residuals.generator.names) if monitor.residuals.generator else [],
        "detector": monitor.detector_summary(),
        "calibration": monitor.calibration_summary(),
        "warnings": warnings,
        "dropped": dict(monitor.intake.dropped),
        "detections": [{**{k: e[k] for k in ("t_s", "sample", "residual", "statistic", "threshold", "channel")},
                        **{k: e[k] for k in ("residual_unit", "residual_of") if k in e},
                        "diagnosis": diagnoses.get(e["sample"], e.get("diagnosis"))}
                       for e in events if e["type"] == "fault-detected"],
        "cleared": [{"t_s": e["t_s"], "sample": e["sample"]} for e in events if e["type"] == "fault-cleared"],
        "state": monitor.state(),
    }
