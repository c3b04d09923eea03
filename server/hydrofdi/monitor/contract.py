"""Samples that break the data contract are counted and dropped, never reordered.

``../shared/rig-data.md``: ``t`` strictly increasing, ``u`` required, at least
one of ``x``/``v``; fields that are absent are absent. A sample with NaN or
infinity in any field it carries, with a ``t`` not above the last accepted
one, or without a required field is dropped and counted under ``"nan"``,
``"non_increasing_t"`` or ``"missing_field"``.
"""

from __future__ import annotations

import numpy as np

FIELDS = ("t", "u", "x", "v", "p_a", "p_b", "p_s")
DROP_REASONS = ("nan", "non_increasing_t", "missing_field")


def as_arrays(batch: dict) -> tuple[dict[str, np.ndarray], int]:
    """Parallel float arrays from a batch (lists, arrays or one sample of scalars).

    A field whose list has the wrong length, or holds ``None``, marks those
    samples as missing (NaN in the array, dropped later as missing fields).
    Returns the arrays and the batch length.
    """
    lengths = {len(np.atleast_1d(v)) for k, v in batch.items() if k in FIELDS and v is not None}
    n = max(lengths) if lengths else 0
    arrays: dict[str, np.ndarray] = {}
    for name in FIELDS:
        if name not in batch or batch[name] is None:
            continue
        arrays[name] = _column(batch[name], n)
    return arrays, n


def _column(values: object, n: int) -> np.ndarray:
    try:
        column = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):  # None or text among the values: element by element
        items = np.atleast_1d(np.asarray(values, dtype=object))
        column = np.full(len(items), np.nan)
        for i, value in enumerate(items):
            try:
                column[i] = float(value)
            except (TypeError, ValueError):
                pass
    if column.ndim != 1:
        return np.full(n, np.nan)
    if len(column) != n:
        column = np.concatenate((column[:n], np.full(max(0, n - len(column)), np.nan)))
    return column


def clean(arrays: dict[str, np.ndarray], n: int, last_t_s: float,
          channels: tuple[str, ...] | None = None) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """Drop bad samples; returns the kept arrays and the drop counts.

    ``channels`` fixes the stream's fields (the first batch's); later batches
    missing one of them lose those samples as ``missing_field``.
    """
    counts = dict.fromkeys(DROP_REASONS, 0)
    present = channels or tuple(k for k in FIELDS if k in arrays)
    keep = np.ones(n, bool)
    missing = np.zeros(n, bool)
    for name in ("t", "u"):
        if name not in arrays:
            missing[:] = True
    if not ({"x", "v"} & set(present)):
        missing[:] = True
    for name in present:
        if name not in arrays:
            missing[:] = True
    counts["missing_field"] = int(missing.sum())
    keep &= ~missing
    bad = np.zeros(n, bool)
    for name in present:
        if name in arrays:
            bad |= ~np.isfinite(arrays[name])
    bad &= keep
    counts["nan"] = int(bad.sum())
    keep &= ~bad
    if keep.any():
        t = arrays["t"]
        idx = np.flatnonzero(keep)
        running_max = np.maximum.accumulate(np.concatenate(([last_t_s], t[idx])))[:-1]
        late = t[idx] <= running_max
        counts["non_increasing_t"] = int(late.sum())
        keep[idx[late]] = False
    kept = {name: arrays[name][keep] for name in present if name in arrays}
    return kept, counts
