"""Encode columns of numbers as MCAP Message records in one pass, not one message at a time.

``orjson`` serialises the whole (rows x columns) float64 block at once (its
numbers are the shortest text that reads back to the same double; NaN and
infinity become ``null``), then a compiled pass cuts that text at its commas
and writes each row as a complete Message record: opcode, length, channel,
sequence, log and publish time, then the flat JSON object
``{"t":0.001,"u":0.3,...}``. The bytes are those a per-message
``orjson.dumps({...})`` gives.
"""

from __future__ import annotations

import numpy as np
import orjson
from numba import njit

MESSAGE = 0x05
HEAD_BYTES = 31  # opcode 1, length 8, channel 2, sequence 4, log time 8, publish time 8


@njit(cache=True, nogil=True)
def _token_ends(text, n_rows, n_cols):
    """End offset (exclusive) in ``text`` of every number of the ``[[a,b],[c,d]]`` block."""
    ends = np.empty(n_rows * n_cols, np.int64)
    k = 0
    for i in range(2, len(text)):
        c = text[i]
        if c == 44 or c == 93:  # ',' or ']'
            if text[i - 1] != 93:  # the ',' between rows follows a ']'
                ends[k] = i
                k += 1
    return ends


@njit(cache=True, nogil=True)
def _put(out, pos, value, size):
    for b in range(size):
        out[pos + b] = (value >> np.uint64(8 * b)) & np.uint64(0xFF)


@njit(cache=True, nogil=True)
def _records(text, ends, n_rows, n_cols, prefixes, prefix_starts, channel, seq, log, out, sizes):
    """Write the Message records into ``out`` and their sizes into ``sizes``."""
    pos = 0
    for r in range(n_rows):
        start = pos
        pos += HEAD_BYTES
        for c in range(n_cols):
            for b in range(prefix_starts[c], prefix_starts[c + 1]):
                out[pos] = prefixes[b]
                pos += 1
            k = r * n_cols + c
            first = ends[k - 1] + 1 if k else 2
            if c == 0 and r > 0:
                first += 2  # skip "[" after "],"
            for b in range(first, ends[k]):
                out[pos] = text[b]
                pos += 1
        out[pos] = 125  # '}'
        pos += 1
        out[start] = MESSAGE
        _put(out, start + 1, np.uint64(pos - start - 9), 8)
        _put(out, start + 9, np.uint64(channel), 2)
        _put(out, start + 11, np.uint64(seq[r]), 4)
        _put(out, start + 15, np.uint64(log[r]), 8)
        _put(out, start + 23, np.uint64(log[r]), 8)
        sizes[r] = pos - start
    return pos


def message_records(fields: list[str], cols: list[np.ndarray], channel_id: int,
                    seq: np.ndarray, log_ns: np.ndarray) -> tuple[memoryview, np.ndarray]:
    """(records, size of each record in bytes) for ``len(cols[0])`` rows of ``fields``."""
    n, k = len(cols[0]), len(fields)
    text = np.frombuffer(orjson.dumps(np.column_stack(cols) if k > 1 else cols[0].reshape(-1, 1),
                                      option=orjson.OPT_SERIALIZE_NUMPY), np.uint8)
    ends = _token_ends(text, n, k)
    raw = [(("{" if i == 0 else ",") + orjson.dumps(name).decode() + ":").encode()
           for i, name in enumerate(fields)]
    prefixes = np.frombuffer(b"".join(raw), np.uint8)
    prefix_starts = np.concatenate(([0], np.cumsum([len(p) for p in raw]))).astype(np.int64)
    out = np.empty(len(text) + n * (HEAD_BYTES + len(prefixes)), np.uint8)
    sizes = np.empty(n, np.int64)
    used = _records(text, ends, n, k, prefixes, prefix_starts, channel_id,
                    np.asarray(seq, np.int64), np.asarray(log_ns, np.int64), out, sizes)
    return memoryview(out)[:used], sizes
