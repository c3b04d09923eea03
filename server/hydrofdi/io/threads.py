"""How many threads a recording's reading and writing may keep busy.

By default as many as the machine has cores: ``hydrofdi analyze`` reads a file's chunks
on both cores and writes its results on a few threads. A task on a Dask worker has one
of the worker's threads, and Dask keeps libraries to it (its workers start with
``OMP_NUM_THREADS=1``). On a 2-core machine a ``hydrofdi batch`` worker whose analysis
took 1.4 cores left the second worker 0.6 (``bench/bench_batch.py``, 2 workers against
1: 1.43x for 8 recordings of 10 minutes, 1.13x for 8 of 2 minutes; on one thread each:
1.48x and 1.41x, two workers' command 8.2 s against 9.0 s). Code that runs a Dask task
does it ``with one_thread():``, and the reader, the collector of the run's arrays and
the results writer then do their work on the caller's thread, byte for byte as before.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from collections.abc import Iterator

_LIMIT: contextvars.ContextVar[int | None] = contextvars.ContextVar("hydrofdi_threads", default=None)


def available(wanted: int | None = None) -> int:
    """Threads to use for work that could use ``wanted`` (default: one per core)."""
    cores = os.cpu_count() or 1
    limit = _LIMIT.get()
    return max(1, min(wanted if wanted is not None else cores, limit if limit is not None else cores))


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Within the block (this thread and context), the reading and writing use one thread."""
    token = _LIMIT.set(1)
    try:
        yield
    finally:
        _LIMIT.reset(token)
