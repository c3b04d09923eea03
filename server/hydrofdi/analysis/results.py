"""Analysis results as files: MCAP ``/fdi/...`` topics (Foxglove) and CSV.

The MCAP file keeps the source recording's time base: each result has the log
time of the sample it was computed from, and the input samples are in it as
``/rig/sample`` (with their own log times), so Foxglove shows inputs and
results of one file aligned, at the time the recording was made. Topics
(JSON, one JSON Schema each from :mod:`hydrofdi.monitor.topics`):

``/rig/sample``       the samples as read (rig-data.md), the input of the analysis:
                      the recording's own chunks, copied as they are (with its
                      ``/rig/fault``), when the samples read are exactly its messages
``/fdi/observer``     ``{t, v, p_a, p_b, x_sp}`` observed state (s, m/s, Pa, Pa, m)
``/fdi/residual``     ``{t, v, p_a, p_b, p_s, xv}`` residuals, measured − observed
                      (m/s, Pa, Pa, Pa, m; only the channels the recording had)
``/fdi/thesis_sprt``  ``{t, sum, lower, upper}`` the thesis's cumulative velocity
                      residual and the lines of eqs. 7.25/7.26 (m/s summed)
``/fdi/detector``     ``{t, statistic, threshold, alarm}`` the active detector
``/fdi/detection``    ``{t, sample, channel, residual, statistic, threshold}`` one
                      message per detected fault episode

The CSV has one row per sample with the same quantities as columns. Both are
written in blocks of samples, one encode per block and topic, not per message
(``io/rows.py``).
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np

from hydrofdi.io import FIELDS, RecordingWriter
from hydrofdi.io.chunk_copy import SourceChunks
from hydrofdi.io.rows import csv_lines
from hydrofdi.monitor.frame import FRAME_KEYS
from hydrofdi.monitor.topics import DETECTION_SCHEMA, DETECTION_TOPIC, schema_name, topic_schema

_SLICE = 8192  # samples per block of the MCAP file: its topics interleave in time
_CSV_SLICE = 65536
# CSV columns: the frame's per-sample keys a file analysis keeps, then its residuals and state.
_CSV_KEYS = [k for k in FRAME_KEYS if k not in ("alarm", "thesis_restart", "channel", "decision")]


def _topics(traces: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    residuals = {name[2:]: traces[name] for name in traces if name.startswith("r_")}
    return {
        "/fdi/observer": {"t": traces["t"], "v": traces["v_observed"], "p_a": traces["p_a_observed"],
                          "p_b": traces["p_b_observed"]},
        "/fdi/residual": {"t": traces["t"], **residuals},
        "/fdi/thesis_sprt": {"t": traces["t"], "sum": traces["residual_sum"],
                             "lower": traces["line_lower"], "upper": traces["line_upper"]},
        "/fdi/detector": {"t": traces["t"], "statistic": traces["statistic"],
                          "threshold": traces["threshold"], "alarm": traces["alarm"].astype(float)},
    }


def with_log_times(traces: dict[str, np.ndarray], batches: list[dict[str, np.ndarray]] | None
                   ) -> dict[str, np.ndarray]:
    """The input samples as one dict of arrays; adds ``traces["log_time_ns"]``, the log time
    of each result's sample (results are per accepted sample, a subset of the input)."""
    batches = [b for b in batches or [] if len(b.get("t", ()))]
    if not batches:
        return {}
    inputs = {k: np.concatenate([b[k] for b in batches]) for k in batches[0]}
    if traces and len(traces.get("t", ())):
        at = np.minimum(np.searchsorted(inputs["t"], traces["t"]), len(inputs["t"]) - 1)
        if np.array_equal(inputs["t"][at], traces["t"]):
            traces["log_time_ns"] = inputs["log_time_ns"][at]
    return inputs


def _start_time_ns(traces: dict[str, np.ndarray]) -> int:
    """Without the source's log times: a base that keeps every log time >= 0, so a
    recording whose t starts below 0 writes its results too (MCAP log times are unsigned)."""
    t = traces.get("t")
    first = float(t[0]) if t is not None and len(t) else 0.0
    return int(np.ceil(-first * 1e9)) if first < 0 else 0


def write_results_mcap(analysis, path: str | Path) -> None:
    """Write ``analysis`` (from ``analyze_file(..., keep_traces=True)``): its input samples
    on ``/rig/sample`` and its results on the /fdi topics, in the source's time base.

    When the inputs are exactly the recording's own messages (``analysis.source_chunks``),
    its chunks are copied as they are (``io/chunk_copy.py``), with its ``/rig/fault``;
    otherwise the samples as read are encoded again."""
    result, traces, inputs = analysis.result, analysis.traces, getattr(analysis, "inputs", {}) or {}
    meta = {"preset": result["preset"], "sample_rate_hz": f"{result['sample_rate_hz']:g}",
            "generator": "hydrofdi analyze", "source": str(result.get("file", "")),
            "detector": result["detector"]["name"]}
    topics = _topics(traces) if traces else {}
    logs = traces.get("log_time_ns") if traces else None
    source = getattr(analysis, "source_chunks", None) if logs is not None else None
    fields = [f for f in FIELDS if f in inputs] if logs is not None and not source else []
    with contextlib.ExitStack() as stack:
        writer = stack.enter_context(RecordingWriter(path, meta, start_time_ns=_start_time_ns(traces),
                                                     fields=fields or None, compress_ahead=2))
        copier = _ChunkCopier(writer, source, stack) if source else None
        ids = {topic: writer.add_topic(topic, schema_name(topic), topic_schema(topic, list(cols)))
               for topic, cols in topics.items()}
        n, done = len(traces.get("t", ())), 0
        for lo in range(0, n, _SLICE):
            hi = min(lo + _SLICE, n)
            if copier:  # the source's chunks that start before this block's last result
                copier.copy_until(int(logs[hi - 1]) if hi < n else None)
            elif fields:  # the inputs up to this block's last result, then the block's results
                upto = len(inputs["t"]) if hi == n else int(np.searchsorted(
                    inputs["log_time_ns"], logs[hi - 1], side="right"))
                writer.write_batch({f: inputs[f][done:upto] for f in fields},
                                   log_time_ns=inputs["log_time_ns"][done:upto])
                done = upto
            for topic, cols in topics.items():
                writer.write_rows(ids[topic], {k: v[lo:hi] for k, v in cols.items()},
                                  log_time_ns=None if logs is None else logs[lo:hi])
        _write_detections(writer, result, traces)


class _ChunkCopier:
    """Copies the source's chunks into ``writer`` in time order, interleaved with the results."""

    def __init__(self, writer: RecordingWriter, source: SourceChunks, stack: contextlib.ExitStack):
        for channel in source.channels:
            writer.adopt_channel(channel, source.schemas.get(channel.schema_id))
        self.writer, self.chunks, self.next = writer, source.chunks, 0
        self.file = stack.enter_context(open(source.path, "rb"))

    def copy_until(self, log_ns: int | None) -> None:
        """Copy the chunks that start at or before ``log_ns`` (all that are left: None)."""
        while self.next < len(self.chunks) and (log_ns is None or self.chunks[self.next].start_ns <= log_ns):
            chunk = self.chunks[self.next]
            self.writer.copy_chunk(chunk, *chunk.read(self.file))
            self.next += 1


def _write_detections(writer: RecordingWriter, result: dict, traces: dict[str, np.ndarray]) -> None:
    detection = writer.add_topic(DETECTION_TOPIC, schema_name(DETECTION_TOPIC), DETECTION_SCHEMA)
    logs, t = traces.get("log_time_ns"), traces.get("t")
    for d in result["detections"]:
        log = None
        if logs is not None and len(t):
            log = int(logs[min(int(np.searchsorted(t, d["t_s"])), len(t) - 1)])
        writer.write_message(detection, d["t_s"], {"t": d["t_s"], "sample": d["sample"],
                                                   "channel": d["channel"], "residual": d["residual"],
                                                   "statistic": d["statistic"],
                                                   "threshold": d["threshold"]}, log_time_ns=log)


def write_results(analysis, mcap_path: str | Path | None, csv_path: str | Path | None) -> None:
    """Write the results MCAP and/or CSV. Asked for both, the CSV is written by a forked
    child process while this one writes the MCAP, so both cores work (issue 13 goal 2);
    the CSV file is opened here first, so a path that cannot be written fails as usual."""
    if not (mcap_path and csv_path and hasattr(os, "fork")):
        if mcap_path:
            write_results_mcap(analysis, mcap_path)
        if csv_path:
            write_results_csv(analysis, csv_path)
        return
    with open(csv_path, "wb") as handle:
        pid = os.fork()
        if pid == 0:  # the child: write the CSV, never return into the caller's code
            code = 0
            try:
                _write_csv(analysis, handle)
                handle.flush()
            except BaseException as error:  # noqa: BLE001 - reported through the exit code
                print(f"hydrofdi: writing {csv_path} failed: {error}", file=sys.stderr)
                code = 1
            os._exit(code)
        try:
            write_results_mcap(analysis, mcap_path)
        finally:
            _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise OSError(f"writing {csv_path} failed (the reason is printed above)")


def write_results_csv(analysis, path: str | Path) -> None:
    """One row per sample: time, measured/observed states, residuals, lines, detector, state.

    Numbers as the shortest text that reads back to the same double; NaN as ``nan``."""
    with open(path, "wb") as handle:
        _write_csv(analysis, handle)


def _write_csv(analysis, handle) -> None:
    traces = analysis.traces
    head = _CSV_KEYS[:_CSV_KEYS.index("residual")]
    tail = _CSV_KEYS[_CSV_KEYS.index("residual_sum"):] + ["alarm", "state"]
    columns = [k for k in head if k in traces] + sorted(k for k in traces if k.startswith("r_"))
    columns += [c for c in tail if c in traces]
    numeric = [c for c in columns if c != "state"]
    handle.write(",".join(columns).encode() + b"\r\n")
    n = len(traces.get("t", ()))
    for lo in range(0, n, _CSV_SLICE):
        labels = traces["state"][lo:lo + _CSV_SLICE] if "state" in columns else None
        handle.write(csv_lines([traces[c][lo:lo + _CSV_SLICE] for c in numeric], labels))
