"""Commissioning a rig, and analysing a recording against it: what ``hydrofdi commission``,
``hydrofdi analyze --rig`` and ``POST /api/rigs/{id}/commission`` run.

:func:`commission` learns the rig's baseline (``baseline.py``) on a healthy recording, or on
the samples of a live stream's last healthy minutes, and stores it with the rig's preset
(``RigStore.commission``). ``analysis.analyze.analyze_for_rig`` analyses a recording against the rig's
baseline and records the analysis and its health points at wall-clock times: the
recording's time (:func:`recorded_at`) plus each point's offset in it.

``store`` is a :class:`hydrofdi.rigs.store.RigStore` (or anything with its methods).

Example
-------
    store = RigStore.open(None, data_dir)
    commission(store, "rig-3", "healthy.mcap")
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from hydrofdi.errors import ParameterError, RecordingError
from hydrofdi.io import METADATA_NAME, open_recording
from hydrofdi.io.recording_metadata import params_for
from hydrofdi.model.params import Params
from hydrofdi.rigs.baseline import baseline_summary, learn_baseline
from hydrofdi.rigs.health import HealthPoint

REAL_DATE_NS = 946_684_800 * 10**9  # 2000-01-01: a first log time before it is a clock from 0, not a date


def recorded_at(path: str | Path, given: datetime | None = None) -> datetime:
    """When a recording was made: ``given`` if set (made timezone-aware UTC), else its first
    log time when that is a real date (after 2000), else now."""
    if given is not None:
        return given if given.tzinfo is not None else given.replace(tzinfo=UTC)
    recording = open_recording(str(path))
    batches = recording.iter_batches(1, log_times=True)
    first = next(batches, None)
    if hasattr(batches, "close"):
        batches.close()
    if first is not None and len(first.get("log_time_ns", ())) and int(first["log_time_ns"][0]) > REAL_DATE_NS:
        return datetime.fromtimestamp(int(first["log_time_ns"][0]) / 1e9, tz=UTC)
    return datetime.now(UTC)


def parse_time(text: str) -> datetime:
    """An ISO 8601 time (``2027-03-02T08:00:00Z``; UTC when it names no zone)."""
    try:
        at = datetime.fromisoformat(text.replace("Z", "+00:00") if text.endswith("Z") else text)
    except ValueError:
        raise ParameterError("recorded-at", text, "an ISO 8601 time, e.g. 2027-03-02T08:00:00Z") from None
    return at if at.tzinfo is not None else at.replace(tzinfo=UTC)


def commission(store: Any, rig_id: str, recording: str | Path | dict[str, np.ndarray],
               at: datetime | None = None, *, preset: str | None = None,
               params: Params | None = None, source: str | None = None) -> dict[str, Any]:
    """Learn rig ``rig_id``'s baseline on a healthy recording (a path) or samples (then
    ``params`` says the rig's preset) and store it, commissioned at ``at`` (default: the
    recording's time). Returns ``{rig, preset, commissioned_at, source, baseline}`` (the
    baseline's summary, :func:`~hydrofdi.rigs.baseline.baseline_summary`)."""
    if isinstance(recording, dict):
        if params is None:
            raise ParameterError("params", None, "the rig's preset, to commission it on samples")
        samples, when, what = recording, at or datetime.now(UTC), source or "samples"
    else:
        samples, params = _read(str(recording), preset)
        when, what = recorded_at(recording, at), source or str(recording)
    baseline = learn_baseline(samples, params)
    store.ensure_rig(rig_id, params.name)
    store.commission(rig_id, params.name, baseline, when, what)
    return {"rig": rig_id, "preset": params.name, "commissioned_at": when.isoformat(), "source": what,
            "baseline": baseline_summary(baseline)}


def _read(path: str, preset: str | None) -> tuple[dict[str, np.ndarray], Params]:
    recording = open_recording(path)
    warnings: list[str] = []
    try:
        params = params_for(recording.metadata, preset, warnings)
    except ParameterError as error:
        raise RecordingError(path, f"its {METADATA_NAME} metadata record is not usable: {error}") from None
    return recording.read_all(), params


def health_of(stored: dict[str, Any]) -> HealthPoint:
    """A health point from its dict in an analysis's ``health`` (``rigs.health.as_dicts``)."""
    low, high = stored["interval"]
    return HealthPoint(stored["parameter"], stored["unit"], float(stored["estimate"]), float(low), float(high))


async def commission_request(request: Any, store: Any, rig_id: str) -> dict[str, Any]:
    """The body of ``POST /api/rigs/{id}/commission``: the multipart field ``file`` (a healthy
    recording; optional text fields ``recorded_at`` (ISO 8601) and ``preset``) is received
    into a temporary folder under the server's data folder, and the rig commissioned on it
    (in a worker thread: learning takes a second or two). Answers :func:`commission`'s dict.
    With ``?minutes=N`` instead, the rig is commissioned on the last N minutes its own live
    stream ran healthy on this server (``hydrofdi.live.healthy_tail``)."""
    import asyncio
    import shutil
    import tempfile

    from hydrofdi.api.uploads import receive_upload  # the server's own upload receiver

    if request.query_params.get("minutes") is not None:
        return await _from_live_stream(request, store, rig_id, request.query_params["minutes"])
    settings = request.app.state.settings
    Path(settings.data_dir).mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix="commission-", dir=settings.data_dir))
    try:
        filename, fields = await receive_upload(request, folder / "healthy.mcap", settings.max_upload_bytes)
        at = parse_time(fields["recorded_at"]) if fields.get("recorded_at") else None
        preset = fields.get("preset") or None
        return await asyncio.to_thread(commission, store, rig_id, folder / "healthy.mcap", at,
                                       preset=preset, source=f"upload {filename}")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


async def _from_live_stream(request: Any, store: Any, rig_id: str, minutes_text: str) -> dict[str, Any]:
    """Commission ``rig_id`` on the last ``minutes_text`` minutes its live stream ran healthy."""
    import asyncio

    try:
        minutes = float(minutes_text)
    except ValueError:
        minutes = math.nan
    if not (math.isfinite(minutes) and minutes > 0):
        raise ParameterError("minutes", minutes_text, "a number of minutes > 0")
    memory = getattr(request.app.state, "rig_memory", None)
    if memory is None:
        raise ParameterError("minutes", minutes_text, "none on this server, which keeps no live samples: "
                             "upload a healthy recording (multipart field 'file')")
    samples = memory.healthy_samples(rig_id, minutes * 60.0)
    if samples is None:
        kept = memory.healthy_seconds(rig_id)
        keep_s = request.app.state.settings.commission_keep_s
        raise ParameterError("minutes", minutes_text, f"at most {kept / 60:.3g}: rig {rig_id}'s stream has run "
                             f"healthy (state normal, no fault) for the last {kept:.0f} s here, and at most "
                             f"{keep_s:g} s are kept (HYDROFDI_COMMISSION_KEEP_S)")
    stream = request.app.state.streams.streams[rig_id]
    return await asyncio.to_thread(commission, store, rig_id, samples, datetime.now(UTC), params=stream.params,
                                   source=f"live stream {rig_id}, its last {minutes:g} min")

