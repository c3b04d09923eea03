"""Analysis results as files: MCAP ``/fdi/...`` topics (Foxglove) and CSV.

MCAP topics (JSON, one JSON Schema each from :mod:`hydrofdi.monitor.topics`,
log time = recording start + t):

``/fdi/observer``     ``{t, v, p_a, p_b, x_sp}`` observed state (s, m/s, Pa, Pa, m)
``/fdi/residual``     ``{t, v, p_a, p_b, p_s, xv}`` residuals, measured − observed
                      (m/s, Pa, Pa, Pa, m; only the channels the recording had)
``/fdi/thesis_sprt``  ``{t, sum, lower, upper}`` the thesis's cumulative velocity
                      residual and the lines of eqs. 7.25/7.26 (m/s summed)
``/fdi/detector``     ``{t, statistic, threshold, alarm}`` the active detector
``/fdi/detection``    ``{t, sample, channel, residual, statistic, threshold}`` one
                      message per detected fault episode

The CSV has one row per sample with the same quantities as columns.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from hydrofdi.io import RecordingWriter
from hydrofdi.monitor.frame import FRAME_KEYS
from hydrofdi.monitor.topics import DETECTION_SCHEMA, DETECTION_TOPIC, schema_name, topic_schema

_SLICE = 8192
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


def _start_time_ns(traces: dict[str, np.ndarray]) -> int:
    """A log-time base that keeps every log time >= 0, so a recording whose t starts
    below 0 writes its results too (MCAP log times are unsigned)."""
    t = traces.get("t")
    first = float(t[0]) if t is not None and len(t) else 0.0
    return int(np.ceil(-first * 1e9)) if first < 0 else 0


def write_results_mcap(analysis, path: str | Path) -> None:
    """Write ``analysis`` (from ``analyze_file(..., keep_traces=True)``) as /fdi topics."""
    result, traces = analysis.result, analysis.traces
    meta = {"preset": result["preset"], "sample_rate_hz": f"{result['sample_rate_hz']:g}",
            "generator": "hydrofdi analyze", "source": str(result.get("file", "")),
            "detector": result["detector"]["name"]}
    topics = _topics(traces) if traces else {}
    with RecordingWriter(path, meta, start_time_ns=_start_time_ns(traces)) as writer:
        ids = {topic: writer.add_topic(topic, schema_name(topic), topic_schema(topic, list(cols)))
               for topic, cols in topics.items()}
        n = len(traces.get("t", ()))
        for lo in range(0, n, _SLICE):
            for topic, cols in topics.items():
                writer.write_rows(ids[topic], {k: v[lo:lo + _SLICE] for k, v in cols.items()})
        detection = writer.add_topic(DETECTION_TOPIC, schema_name(DETECTION_TOPIC), DETECTION_SCHEMA)
        for d in result["detections"]:
            writer.write_message(detection, d["t_s"], {"t": d["t_s"], "sample": d["sample"],
                                                       "channel": d["channel"], "residual": d["residual"],
                                                       "statistic": d["statistic"],
                                                       "threshold": d["threshold"]})


def write_results_csv(analysis, path: str | Path) -> None:
    """One row per sample: time, measured/observed states, residuals, lines, detector, state."""
    traces = analysis.traces
    head = _CSV_KEYS[:_CSV_KEYS.index("residual")]
    tail = _CSV_KEYS[_CSV_KEYS.index("residual_sum"):] + ["alarm", "state"]
    columns = [k for k in head if k in traces] + sorted(k for k in traces if k.startswith("r_"))
    columns += [c for c in tail if c in traces]
    with open(path, "w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(columns)
        n = len(traces.get("t", ()))
        for lo in range(0, n, _SLICE):
            block = [traces[c][lo:lo + _SLICE] for c in columns]
            block = [b.astype(int) if b.dtype == bool else b for b in block]
            out.writerows(zip(*(b.tolist() for b in block)))
