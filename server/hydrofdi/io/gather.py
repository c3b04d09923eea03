"""Compiled byte work of the ordered writer (``writer.py``): gathering Message records into
their merged order, and finding the Message records of a chunk's records.

Both are plain loops over ``uint8`` arrays, compiled once (numba, cached) and free of the
GIL: a results file of 300 000 samples moves about 1.8 million records between its topics'
buffers and its chunks, which Python slices or NumPy index arrays (8 bytes of index per
byte moved) take seconds for.
"""

from __future__ import annotations

import numpy as np

from hydrofdi.io.moves import load_u64
from hydrofdi.model.compiled import njit

MESSAGE_OPCODE = 0x05
MIN_MESSAGE_RECORD = 9 + 22  # opcode, length, channel, sequence, log time, publish time


@njit(cache=True, nogil=True)
def _gather_kernel(data, starts, sizes, out):  # pragma: no cover - compiled
    at = 0
    for i in range(len(starts)):
        n = sizes[i]
        out[at:at + n] = data[starts[i]:starts[i] + n]
        at += n


def gathered(data: np.ndarray, starts: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The byte ranges ``data[starts[i]:starts[i] + sizes[i]]`` (uint8) one after another."""
    out = np.empty(int(sizes.sum()), np.uint8)
    if len(starts):
        _gather_kernel(data, starts.astype(np.int64), sizes.astype(np.int64), out)
    return out


@njit(cache=True, nogil=True)
def _messages_kernel(content, starts, sizes, channels, logs):  # pragma: no cover - compiled
    at, n = 0, 0
    while at + 9 <= len(content):
        length = np.int64(load_u64(content, at + 1))
        if length < 0 or at + 9 + length > len(content):
            return -1 - at
        if content[at] == MESSAGE_OPCODE and length >= 22:
            starts[n] = at
            sizes[n] = 9 + length
            channels[n] = np.int64(content[at + 9]) | (np.int64(content[at + 10]) << 8)
            logs[n] = np.int64(load_u64(content, at + 15))
            n += 1
        at += 9 + length
    return n


def message_records(content: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(starts, sizes, channel ids, log times) of the Message records in a chunk's records
    ``content`` (uint8, decompressed); ``ValueError`` when a record runs past the end."""
    most = len(content) // MIN_MESSAGE_RECORD + 1
    starts, sizes, channels, logs = (np.empty(most, np.int64) for _ in range(4))
    n = _messages_kernel(content, starts, sizes, channels, logs)
    if n < 0:
        raise ValueError(f"the chunk's record at {-1 - n} runs past the end of its records")
    return starts[:n], sizes[:n], channels[:n], logs[:n]
