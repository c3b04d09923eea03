"""Analysis results as files: MCAP ``/fdi/...`` topics (Foxglove) and CSV.

The MCAP file keeps the source recording's time base: each result has the log
time of the sample it was computed from, and the input samples are in it as
``/rig/sample`` (with their own log times), so Foxglove shows inputs and
results of one file aligned, at the time the recording was made. Topics
(JSON, one JSON Schema each from :mod:`hydrofdi.monitor.topics`):

``/rig/sample``       the samples as read (rig-data.md), the input of the analysis:
                      the recording's own messages, copied as they are (with its
                      ``/rig/fault``), when the samples read are exactly its messages
``/fdi/observer``     ``{t, v, p_a, p_b, x_sp}`` observed state (s, m/s, Pa, Pa, m)
``/fdi/residual``     ``{t, v, p_a, p_b, p_s, xv}`` residuals, measured − observed
                      (m/s, Pa, Pa, Pa, m; only the channels the recording had)
``/fdi/thesis_sprt``  ``{t, sum, lower, upper}`` the thesis's cumulative velocity
                      residual and the lines of eqs. 7.25/7.26 (m/s summed)
``/fdi/detector``     ``{t, statistic, threshold, alarm}`` the active detector
``/fdi/detection``    ``{t, sample, channel, residual, statistic, threshold, diagnosis}``
                      one message per detected fault episode, with the episode's diagnosis

Every message is in log-time order in the file, across topics and chunks (``mcap doctor
--strict-message-order`` finds nothing; a reader streaming in order need not sort): the
writer is ``ordered`` and each slice of results is released once all its topics are written.

The CSV has one row per sample with the same quantities as columns. Both are
written in blocks of samples: each number of a block is encoded as text once, for
every topic and the CSV that has it (``io/rows.py``), not once per message.
"""

from __future__ import annotations

import contextlib
from concurrent.futures import Future
from pathlib import Path

import numpy as np

from hydrofdi import runtime
from hydrofdi.io import FIELDS, RecordingWriter
from hydrofdi.io.chunk_copy import SourceChunks
from hydrofdi.io.replacing import replacing
from hydrofdi.io.rows import EncodedRows, NumberText
from hydrofdi.monitor.frame import FRAME_KEYS
from hydrofdi.monitor.topics import (
    DETECTION_SCHEMA,
    DETECTION_TOPIC,
    detection_message,
    schema_name,
    topic_schema,
)

_SLICE = 8192  # samples per block of the MCAP file: its topics interleave in time
_BLOCK = _SLICE  # samples encoded as text at once, for the MCAP file and the CSV (8 slices: slower)
# CSV columns: the frame's per-sample keys a file analysis keeps, then its residuals and state.
_CSV_KEYS = [k for k in FRAME_KEYS if k not in ("alarm", "thesis_restart", "channel", "decision")]


def _topics(traces: dict[str, np.ndarray]) -> dict[str, dict[str, str]]:
    """Each /fdi topic's message keys and the trace each key's numbers come from."""
    residuals = {name[2:]: name for name in traces if name.startswith("r_")}
    return {
        "/fdi/observer": {"t": "t", "v": "v_observed", "p_a": "p_a_observed", "p_b": "p_b_observed"},
        "/fdi/residual": {"t": "t", **residuals},
        "/fdi/thesis_sprt": {"t": "t", "sum": "residual_sum", "lower": "line_lower", "upper": "line_upper"},
        "/fdi/detector": {"t": "t", "statistic": "statistic", "threshold": "threshold", "alarm": "alarm"},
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


def write_results(analysis, mcap_path: str | Path | None, csv_path: str | Path | None) -> None:
    """Write ``analysis`` (from ``analyze_file(..., keep_traces=True)``) as a results MCAP
    file and/or a CSV, from one text encoding of each block of results.

    The MCAP file has the input samples on ``/rig/sample`` and the results on the /fdi
    topics, in the source's time base, merged by log time. When the inputs are exactly the
    recording's own messages (``analysis.source_chunks``), its messages are copied as they
    are (``io/chunk_copy.py``), with its ``/rig/fault``; otherwise the samples as read are
    encoded again. The CSV has one row per sample (:func:`write_results_csv`). Both files
    are opened before anything is written, so a path that cannot be written fails first.
    Each is written as a new file that replaces the one at its path when it is complete
    (``io/replacing.py``); a write that fails leaves no part of it."""
    traces = analysis.traces
    with contextlib.ExitStack() as stack:
        # Each file is written under a new name and renamed into place when whole (io/replacing.py).
        csv_file = stack.enter_context(replacing(csv_path)) if csv_path else None
        mcap_file = stack.enter_context(replacing(mcap_path)) if mcap_path else None
        csv = _CsvRows(traces, stack.enter_context(open(csv_file, "wb"))) if csv_file else None
        mcap = _McapRows(analysis, mcap_file, stack) if mcap_file else None
        columns = list(dict.fromkeys((csv.numeric if csv else []) + (mcap.columns if mcap else [])))
        n = len(traces.get("t", ()))

        def encoded(lo: int, hi: int) -> tuple[NumberText, memoryview | None, list]:
            """Block lo..hi encoded: its CSV lines and its MCAP records made."""
            numbers = NumberText({name: traces[name][lo:hi] for name in columns})
            lines = csv.lines(numbers, lo, hi) if csv else None
            return numbers, lines, (mcap.encoded(numbers, lo, hi) if mcap else [])

        def written(block_lo: int, done) -> None:
            numbers, lines, records = done.result()
            if csv:
                csv.handle.write(lines)
            if mcap:
                mcap.write(numbers, records, block_lo, n)

        # A thread encodes each block while this one writes the block before to the files:
        # the compiled passes, the files' writes and zstd release the GIL. The encoding is
        # the longest of these, so the writes are not on its thread.
        pool = (stack.enter_context(runtime.thread_pool(1, "hydrofdi-encode"))
                if runtime.available(2) > 1 else _OnThisThread())
        before = None
        for lo in range(0, n, _BLOCK):
            block = (lo, pool.submit(encoded, lo, min(lo + _BLOCK, n)))
            if before:
                written(*before)
            before = block
        if before:
            written(*before)
        if mcap:
            mcap.finish()


def write_results_mcap(analysis, path: str | Path) -> None:
    """The results MCAP file alone (:func:`write_results`)."""
    write_results(analysis, path, None)


def write_results_csv(analysis, path: str | Path) -> None:
    """One row per sample: time, measured/observed states, residuals, lines, detector, state.

    Numbers as the shortest text that reads back to the same double; NaN as ``nan``."""
    write_results(analysis, None, path)


class _OnThisThread:
    """``submit`` runs the work at once, on the caller's thread (``runtime.one_thread``)."""

    def submit(self, work, *args) -> Future:
        done: Future = Future()
        done.set_result(work(*args))
        return done


class _CsvRows:
    """The CSV of the results, written block by block."""

    def __init__(self, traces: dict[str, np.ndarray], handle) -> None:
        head = _CSV_KEYS[:_CSV_KEYS.index("residual")]
        tail = _CSV_KEYS[_CSV_KEYS.index("residual_sum"):] + ["alarm", "state"]
        columns = [k for k in head if k in traces] + sorted(k for k in traces if k.startswith("r_"))
        columns += [c for c in tail if c in traces]
        self.numeric = [c for c in columns if c != "state"]
        self.states = traces["state"] if "state" in columns else None
        self.handle = handle
        handle.write(",".join(columns).encode() + b"\r\n")

    def lines(self, numbers: NumberText, lo: int, hi: int) -> memoryview:
        """The CSV lines of rows lo..hi, whose numbers are ``numbers``."""
        labels = self.states[lo:hi] if self.states is not None else None
        return numbers.csv(self.numeric, labels)


class _McapRows:
    """The results MCAP file, written block by block with the source's chunks between."""

    def __init__(self, analysis, path: str | Path, stack: contextlib.ExitStack) -> None:
        result, traces, inputs = analysis.result, analysis.traces, getattr(analysis, "inputs", {}) or {}
        meta = {"preset": result["preset"], "sample_rate_hz": f"{result['sample_rate_hz']:g}",
                "generator": "hydrofdi analyze", "source": str(result.get("file", "")),
                "detector": result["detector"]["name"]}
        self.result, self.traces, self.inputs = result, traces, inputs
        self.topics = _topics(traces) if traces else {}
        self.columns = list(dict.fromkeys(c for fields in self.topics.values() for c in fields.values()))
        self.logs = logs = traces.get("log_time_ns") if traces else None
        source = getattr(analysis, "source_chunks", None) if logs is not None else None
        self.fields = [f for f in FIELDS if f in inputs] if logs is not None and not source else []
        self.writer = stack.enter_context(RecordingWriter(
            path, meta, start_time_ns=_start_time_ns(traces), fields=self.fields or None,
            compress_ahead=4 if runtime.available(2) > 1 else 0, ordered=True))
        self.copier = _ChunkCopier(self.writer, source, stack) if source else None
        self.ids = {topic: self.writer.add_topic(topic, schema_name(topic), topic_schema(topic, list(fields)))
                    for topic, fields in self.topics.items()}
        self.inputs_done = 0
        # Held by the writer until the slice of their sample is released.
        _write_detections(self.writer, result, traces)

    def _slices(self, block_lo: int, block_hi: int) -> list[tuple[int, int]]:
        return [(lo, min(lo + _SLICE, block_hi)) for lo in range(block_lo, block_hi, _SLICE)]

    def encoded(self, numbers: NumberText, block_lo: int, block_hi: int) -> list[dict[str, EncodedRows]]:
        """Each slice's records of each topic, made ahead (any thread). Each topic has one
        message per row, so a row's index is its sequence number. Without the source's log
        times there is nothing to make ahead: the writer takes them from t as it writes."""
        if self.logs is None:
            return [{} for _ in self._slices(block_lo, block_hi)]
        return [{topic: numbers.rows(lo - block_lo, hi - block_lo).encoded(fields, self.ids[topic], lo,
                                                                              self.logs[lo:hi])
                 for topic, fields in self.topics.items()} for lo, hi in self._slices(block_lo, block_hi)]

    def write(self, numbers: NumberText, records: list[dict[str, EncodedRows]], block_lo: int, n: int) -> None:
        """The results of the rows from block_lo (of ``n``), with the inputs up to them."""
        writer, logs, inputs = self.writer, self.logs, self.inputs
        for (lo, hi), made in zip(self._slices(block_lo, block_lo + len(numbers)), records):
            if self.copier:  # the source's chunks that start before this block's last result
                assert logs is not None, "the source's chunks are copied only along its log times"
                self.copier.copy_until(int(logs[hi - 1]) if hi < n else None)
            elif self.fields:  # the inputs up to this block's last result, then the block's results
                assert logs is not None, "the inputs are copied only along the source's log times"
                done = self.inputs_done
                upto = len(inputs["t"]) if hi == n else int(np.searchsorted(
                    inputs["log_time_ns"], logs[hi - 1], side="right"))
                writer.write_batch({f: inputs[f][done:upto] for f in self.fields},
                                   log_time_ns=inputs["log_time_ns"][done:upto])
                self.inputs_done = upto
            for topic, fields in self.topics.items():
                if topic in made:
                    writer.write_encoded(made[topic])
                else:
                    writer.write_text_rows(self.ids[topic], numbers.rows(lo - block_lo, hi - block_lo), fields)
            # Every topic is written up to this slice's last result: merge them into the file.
            if hi < n:
                writer.release(int(logs[hi - 1]) if logs is not None
                               else writer.start_time_ns + round(float(self.traces["t"][hi - 1]) * 1e9))

    def finish(self) -> None:
        if self.copier:
            self.copier.copy_until(None)
        self.writer.release()


class _ChunkCopier:
    """Copies the messages of the source's chunks into ``writer``, merged with the results."""

    def __init__(self, writer: RecordingWriter, source: SourceChunks, stack: contextlib.ExitStack):
        for channel in source.channels:
            writer.adopt_channel(channel, source.schemas.get(channel.schema_id))
        self.writer, self.chunks, self.next = writer, source.chunks, 0
        self.file = stack.enter_context(open(source.path, "rb"))

    def copy_until(self, log_ns: int | None) -> None:
        """Copy the chunks that start at or before ``log_ns`` (all that are left: None)."""
        while self.next < len(self.chunks) and (log_ns is None or self.chunks[self.next].start_ns <= log_ns):
            chunk = self.chunks[self.next]
            self.writer.copy_messages(chunk.read(self.file)[0])
            self.next += 1


def _write_detections(writer: RecordingWriter, result: dict, traces: dict[str, np.ndarray]) -> None:
    detection = writer.add_topic(DETECTION_TOPIC, schema_name(DETECTION_TOPIC), DETECTION_SCHEMA)
    logs, t = traces.get("log_time_ns"), traces.get("t")
    for d in result["detections"]:
        log = None
        if logs is not None and t is not None and len(t):
            log = int(logs[min(int(np.searchsorted(t, d["t_s"])), len(t) - 1)])
        writer.write_message(detection, d["t_s"], detection_message(d), log_time_ns=log)
