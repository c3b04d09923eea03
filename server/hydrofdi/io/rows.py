"""Encode columns of numbers as rows of text in one pass, not one row at a time:
MCAP Message records (:func:`message_records`) and CSV lines (:func:`csv_lines`).

``orjson`` serialises the whole (rows x columns) float64 block at once (its
numbers are the shortest text that reads back to the same double; NaN and
infinity become ``null``), then one compiled pass over that text writes each
row as a complete Message record: opcode, length, channel,
sequence, log and publish time, then the flat JSON object
``{"t":0.001,"u":0.3,...}``. The bytes are those a per-message
``orjson.dumps({...})`` gives. A CSV line is the same numbers joined by commas
(``null`` written ``nan``), then an optional text column, then CRLF.
"""

from __future__ import annotations

import numpy as np
import orjson
from hydrofdi.model.compiled import njit

MESSAGE = 0x05
HEAD_BYTES = 31  # opcode 1, length 8, channel 2, sequence 4, log time 8, publish time 8


@njit(cache=True, nogil=True)
def _put(out, pos, value, size):
    for b in range(size):
        out[pos + b] = (value >> np.uint64(8 * b)) & np.uint64(0xFF)


@njit(cache=True, nogil=True)
def _records(text, n_rows, n_cols, prefixes, prefix_starts, channel, seq, log, out, sizes):
    """Rewrite the ``[[a,b],[c,d]]`` block as Message records into ``out`` and their sizes
    into ``sizes``; return the bytes used."""
    pos, i = 0, 2
    for r in range(n_rows):
        start = pos
        pos += HEAD_BYTES
        for c in range(n_cols):
            for b in range(prefix_starts[c], prefix_starts[c + 1]):
                out[pos] = prefixes[b]
                pos += 1
            byte = text[i]
            while byte != 44 and byte != 93:  # a number runs to the next ',' or ']'
                out[pos] = byte
                pos += 1
                i += 1
                byte = text[i]
            i += 1
        i += 2  # skip ",[" between rows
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
    raw = [(("{" if i == 0 else ",") + orjson.dumps(name).decode() + ":").encode()
           for i, name in enumerate(fields)]
    prefixes = np.frombuffer(b"".join(raw), np.uint8)
    prefix_starts = np.concatenate(([0], np.cumsum([len(p) for p in raw]))).astype(np.int64)
    out = np.empty(len(text) + n * (HEAD_BYTES + len(prefixes)), np.uint8)
    sizes = np.empty(n, np.int64)
    used = _records(text, n, k, prefixes, prefix_starts, channel_id,
                    np.asarray(seq, np.int64), np.asarray(log_ns, np.int64), out, sizes)
    return memoryview(out)[:used], sizes


@njit(cache=True, nogil=True)
def _csv(text, labels, label_starts, label_of_row, out):
    """Rewrite the ``[[a,b],[c,d]]`` block as CSV lines into ``out``; return the bytes used."""
    pos, row, i = 0, 0, 2
    while i < len(text):
        c = text[i]
        if c == 93:  # ']' ends a row: its label, CRLF, and skip "],["
            if len(label_of_row):
                out[pos] = 44
                pos += 1
                label = label_of_row[row]
                for b in range(label_starts[label], label_starts[label + 1]):
                    out[pos] = labels[b]
                    pos += 1
            out[pos], out[pos + 1] = 13, 10
            pos += 2
            row += 1
            i += 3
        elif c == 110:  # "null": NaN or infinity
            out[pos], out[pos + 1], out[pos + 2] = 110, 97, 110  # "nan"
            pos += 3
            i += 4
        else:
            out[pos] = c
            pos += 1
            i += 1
    return pos


def csv_lines(cols: list[np.ndarray], labels: np.ndarray | None = None) -> memoryview:
    """CSV lines of ``len(cols[0])`` rows: each row's numbers as the shortest text that
    reads back to the same double (NaN and infinity as ``nan``), then, given ``labels``
    (one str per row), that row's label as the last column."""
    n, k = len(cols[0]), len(cols)
    block = np.column_stack([np.asarray(c, np.float64) for c in cols])
    text = np.frombuffer(orjson.dumps(block, option=orjson.OPT_SERIALIZE_NUMPY), np.uint8)
    if labels is None:
        names, label_of_row = [], np.empty(0, np.int64)
    else:
        names, label_of_row = np.unique(np.asarray(labels, str), return_inverse=True)
    raw = [str(name).encode() for name in names]
    label_bytes = np.frombuffer(b"".join(raw) or b" ", np.uint8)
    label_starts = np.concatenate(([0], np.cumsum([len(r) for r in raw]))).astype(np.int64)
    widest = max((len(r) for r in raw), default=0)
    out = np.empty(len(text) + n * (k + widest + 4), np.uint8)
    used = _csv(text, label_bytes, label_starts, label_of_row.astype(np.int64), out)
    return memoryview(out)[:used]
