"""Decimate an analysis's per-sample arrays for drawing, so that peaks survive.

The samples are cut into buckets; in each bucket the samples holding the
minimum and the maximum of every drawn signal are kept, plus the first and
last sample, every detection and every change of the fault state. The bucket
count is lowered until the union fits in ``max_points``.
"""

from __future__ import annotations

import numpy as np

from hydrofdi.monitor.frame import MEASURED as MEASURED_CHANNELS, NUMERIC_KEYS

# Per-sample arrays of the analysis that are sent (frame keys of docs/protocol.md).
DRAWN = NUMERIC_KEYS
MEASURED = tuple(f"{name}_measured" for name in MEASURED_CHANNELS)


def keep_indices(traces: dict[str, np.ndarray], max_points: int, must_keep: np.ndarray) -> np.ndarray:
    """Sorted sample indices to draw: ≤ ``max_points`` plus ``must_keep`` and state changes."""
    n = len(traces["t"])
    if n <= max_points:
        return np.arange(n)
    fixed = [np.array([0, n - 1]), must_keep[(must_keep >= 0) & (must_keep < n)]]
    if "state" in traces:
        state = traces["state"]
        fixed.append(np.flatnonzero(state[1:] != state[:-1]) + 1)
    fixed_idx = np.unique(np.concatenate(fixed).astype(np.int64))
    signals = [traces[k].astype(np.float64) for k in DRAWN if k in traces]
    buckets = max(1, (max_points - len(fixed_idx)) // 2)
    while True:
        idx = np.union1d(_extrema(signals, n, buckets), fixed_idx)
        if len(idx) <= max(max_points, len(fixed_idx) + 2) or buckets == 1:
            return idx
        buckets = max(1, int(buckets * (max_points - len(fixed_idx)) / (len(idx) - len(fixed_idx)) * 0.95))


def _extrema(signals: list[np.ndarray], n: int, buckets: int) -> np.ndarray:
    size = -(-n // buckets)
    rows = np.arange(buckets)[:, None] * size
    out = []
    for x in signals:
        padded = np.full(buckets * size, np.nan)
        padded[:n] = x
        grid = padded.reshape(buckets, size)
        nan = np.isnan(grid)
        out.append(rows + np.where(nan, np.inf, grid).argmin(axis=1)[:, None])
        out.append(rows + np.where(nan, -np.inf, grid).argmax(axis=1)[:, None])
    idx = np.unique(np.concatenate(out).ravel())
    return idx[idx < n]


def chart(traces: dict[str, np.ndarray], result: dict, max_points: int) -> dict:
    """The chart data of ``GET /api/analyses/{id}/traces``: frame keys as arrays, plus
    ``detections`` and ``cleared`` (from the result) and ``samples`` (before decimation)."""
    detections = result.get("detections", [])
    if not traces:
        return {"t": [], "samples": 0, "detections": detections, "cleared": result.get("cleared", [])}
    marks = np.array([d["sample"] for d in detections], np.int64)
    idx = keep_indices(traces, max_points, marks)
    out: dict = {"t": traces["t"][idx]}
    for key in DRAWN:
        if key in traces:
            out[key] = traces[key][idx]
        elif key in MEASURED:
            out[key] = None
    out["alarm"] = traces["alarm"][idx].astype(bool)
    out["decision"] = traces["state"][idx].tolist() if "state" in traces else None
    out.update(samples=len(traces["t"]), detections=detections, cleared=result.get("cleared", []))
    return out
