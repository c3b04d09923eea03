"""Locate the messages of a chunk that has no Message Index, in one compiled pass.

A chunk without an index (the mcap library's writer with indexes off, a recorder that
stopped before writing them) is walked record by record. When every record of it is a
Message, :func:`locate_messages` gives the same :class:`~hydrofdi.io.scan.Located` an index
gives, so the reader decodes it in bulk as it does an indexed chunk: a few arrays of 8
bytes a message, not a Python object or two per message (6.5 million messages in a chunk
of 250 MiB took 1.6 GB walked one by one). Any other record, or a record cut, gives None:
the chunk is then walked by hand (``blocks.py``), which says what is wrong.

Example::

    located = locate_messages(chunk_records)  # None: walk it
"""

from __future__ import annotations

import numpy as np

from hydrofdi.io import records as rec
from hydrofdi.io.scan import Located
from hydrofdi.model.compiled import njit

_HEAD = 31  # opcode 1, length 8, channel 2, sequence 4, log time 8, publish time 8


@njit(cache=True, nogil=True)
def _u64(a, at):
    value = np.uint64(0)
    for k in range(8):
        value |= np.uint64(a[at + k]) << np.uint64(8 * k)
    return value


@njit(cache=True, nogil=True)
def _count(a):
    """Messages in ``a`` if it is made of whole Message records only, else -1."""
    n, pos, count = len(a), 0, 0
    while pos < n:
        if pos + _HEAD > n or a[pos] != 0x05:
            return -1
        length = _u64(a, pos + 1)
        if length < np.uint64(22) or length > np.uint64(n - pos - 9):
            return -1
        pos += 9 + np.int64(length)
        count += 1
    return count


@njit(cache=True, nogil=True)
def _fill(a, chans, starts, ends, logs):
    pos = 0
    for i in range(len(chans)):
        length = np.int64(_u64(a, pos + 1))
        chans[i] = np.int64(a[pos + 9]) | (np.int64(a[pos + 10]) << 8)
        logs[i] = _u64(a, pos + 15)
        starts[i] = pos + _HEAD
        ends[i] = pos + 9 + length
        pos = ends[i]


def locate_messages(buf: bytes) -> Located | None:
    """Where each message of ``buf`` (a chunk's records) is, if all its records are Messages."""
    a = np.frombuffer(buf, np.uint8)
    if not len(a) or a[0] != rec.MESSAGE:
        return None
    count = _count(a)
    if count < 1:
        return None
    chans, starts, ends = (np.empty(count, np.int64) for _ in range(3))
    logs = np.empty(count, np.uint64)
    _fill(a, chans, starts, ends, logs)
    return Located(chans, starts, ends, logs)
