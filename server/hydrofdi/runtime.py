"""Threads, processes and their tuning: the one place where hydrofdi enters either.

Every thread pool, worker thread, child process, process pool and fork server of the
package is made here, and every setting that tunes a process (its scheduling class,
its collector, its C library's malloc) is made here too, so that what runs where can
be read in one module (starlette keeps its ``concurrency.py`` for the same reason).
It imports nothing of hydrofdi: any layer may use it, the numerical core need not.

Threads:

- :func:`thread_pool` (a pool of named worker threads), :func:`start_thread` (one
  daemon thread), :func:`run_in_thread` (await a blocking call from the event loop).
- :func:`available` and :func:`one_thread`: how many threads a recording's reading
  and writing may keep busy. By default one per core; a task on a Dask worker has one
  of the worker's threads, and Dask keeps libraries to it (its workers start with
  ``OMP_NUM_THREADS=1``), so code that runs a Dask task does it ``with one_thread():``
  and the reader, the collector of a run's arrays and the results writer then work
  on the caller's thread, byte for byte as with threads.

Processes:

- :func:`spawn_process` (a child with a pipe to it) and :func:`spawned_process_pool`:
  always spawned, never forked, for the server's threads must not be forked;
  :func:`pool_processes` names the processes of such a pool (to end them at once).
- :func:`start_fork_server`: multiprocessing's fork server with modules imported
  ahead, for a batch's own Dask workers.

Tuning (each called once, in the process it tunes):

- :func:`run_when_idle` and :func:`lower_priority`: who yields the cores when the
  machine is short of them.
- :func:`leave_with_parent`: a child that exits when the process that started it is gone.
- :func:`keep_out_of_full_collections`: what a process holds once started is left out
  of the cyclic collector's full passes.
- :func:`keep_freed_memory` and :func:`with_malloc_huge_pages`: glibc malloc's options
  for an analysis that reads and writes in blocks of several MB.

Example::

    pool = thread_pool(4, "hydrofdi-read")
    frame = await run_in_thread(monitor.process, batch, executor=pool)
"""

from __future__ import annotations

import contextlib
import contextvars
import gc
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import Executor, ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:  # multiprocessing itself is imported where a process is made: not every command makes one
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing.connection import Connection
    from multiprocessing.process import BaseProcess

T = TypeVar("T")
PARENT_CHECK_S = 1.0  # how often a child looks whether its parent is still there

# ---------------------------------------------------------------- threads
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


def thread_pool(workers: int, name: str) -> ThreadPoolExecutor:
    """A pool of ``workers`` threads named ``name_0``, ``name_1``, ..."""
    return ThreadPoolExecutor(workers, thread_name_prefix=name)


def start_thread(target: Callable[..., Any], name: str, *args: Any) -> threading.Thread:
    """``target(*args)`` on a daemon thread of its own, started (it does not hold up an exit)."""
    thread = threading.Thread(target=target, args=args, name=name, daemon=True)
    thread.start()
    return thread


async def run_in_thread(fn: Callable[..., T], *args: Any, executor: Executor | None = None) -> T:
    """``fn(*args)`` in a thread of ``executor`` (the event loop's default one when None),
    awaited: the event loop goes on meanwhile."""
    import asyncio  # here: the commands that run no event loop do not import it

    return await asyncio.get_running_loop().run_in_executor(executor, fn, *args)


# ---------------------------------------------------------------- processes
def _spawning() -> Any:
    """multiprocessing's "spawn" context: a child starts a fresh interpreter. A forked child
    would copy the server's threads' locks in whatever state they were."""
    import multiprocessing

    return multiprocessing.get_context("spawn")


def spawn_process(target: Callable[..., Any], name: str, *args: Any) -> tuple[BaseProcess, Connection]:
    """A daemon child process running ``target(connection, *args)``, started, and this side's
    end of the pipe whose other end is ``connection``."""
    context = _spawning()
    ours, theirs = context.Pipe()
    process = context.Process(target=target, args=(theirs, *args), daemon=True, name=name)
    process.start()
    theirs.close()
    return process, ours


def spawned_process_pool(workers: int, initializer: Callable[..., Any] | None = None,
                         initargs: tuple = ()) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, each running ``initializer(*initargs)`` first."""
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(workers, mp_context=_spawning(), initializer=initializer, initargs=initargs)


def pool_processes(pool: ProcessPoolExecutor) -> list[BaseProcess]:
    """The processes ``pool`` runs now (to end them at once: ``shutdown`` waits for their
    work). The standard library has no public way to name them before Python 3.14."""
    return list((getattr(pool, "_processes", None) or {}).values())


def start_fork_server(preload: Iterable[str], environment: Mapping[str, str]) -> str:
    """Start multiprocessing's fork server, importing ``preload`` and with ``environment``
    added to this process's environment (the server copies it as it starts); the start
    method for child processes: "forkserver", or "spawn" where there is none. The server
    ends with this process."""
    import multiprocessing
    import multiprocessing.forkserver

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return "spawn"
    multiprocessing.get_context("forkserver").set_forkserver_preload(list(preload))
    os.environ.update(environment)
    multiprocessing.forkserver.ensure_running()
    return "forkserver"


# ---------------------------------------------------------------- tuning
def run_when_idle() -> None:
    """Run the calling process only on cores nothing else wants (Linux ``SCHED_IDLE``, below
    even nice 19; nice 19 elsewhere): the server's local analysis worker, so an upload
    yields to the live streams, those of the monitor processes too."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.nice(19 - os.nice(0))


def lower_priority(niceness: int) -> None:
    """Raise the calling process's niceness by ``niceness`` (19 at most): it yields the cores
    to the processes at the usual priority when both want them."""
    os.nice(niceness)


def keep_out_of_full_collections() -> None:
    """Run once a process has started: what is alive now (modules, the first monitors) is
    left out of the cyclic collector's full passes, which scanned it every time: 70-110 ms
    each, a pause of the event loop or of a monitor process's every stream."""
    gc.collect()
    gc.freeze()


def leave_with_parent(parent_pid: int) -> None:
    """Run in a child process as it starts: exit when the process ``parent_pid`` that started
    it is gone. A server killed outright (SIGKILL, out of memory) cannot stop its children,
    and an analysis worker (120-280 MB) would otherwise stay behind for good."""
    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(0)

    start_thread(watch, "hydrofdi-parent-watch")


# glibc's malloc options (malloc.h): one arena for all threads; blocks up to 64 MiB from the
# heap, not mmap; 1 GiB free before the heap is trimmed, 64 MiB more taken each time it grows.
_M_ARENA_MAX, _M_MMAP_THRESHOLD, _M_TRIM_THRESHOLD, _M_TOP_PAD = -8, -3, -1, -2
_KEEP_FREED_MEMORY = ((_M_ARENA_MAX, 1), (_M_MMAP_THRESHOLD, 64 << 20), (_M_TRIM_THRESHOLD, 1 << 30),
                      (_M_TOP_PAD, 64 << 20))


def keep_freed_memory() -> bool:
    """Have glibc's malloc hand the memory a block of work freed to the next block, instead
    of returning it to the system and taking fresh pages that the kernel must zero.

    An analysis reads, decodes and writes a recording in blocks of several MB each, on
    several threads. By default glibc maps each such block afresh (above its mmap
    threshold) and gives each thread an arena of its own that it trims, and the kernel
    zeroes new pages for every block: about a quarter of the CPU time of a 10-minute
    file's outputs, half that with this. For processes that end when their work does
    (``hydrofdi analyze``, a batch's own workers). False where the C library has no
    ``mallopt`` (not glibc): nothing changes there."""
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return all([mallopt(option, value) == 1 for option, value in _KEEP_FREED_MEMORY])  # noqa: C419 - each one set


# glibc's malloc asks the kernel for transparent huge pages (2 MB) where the system gives
# them on request (``/sys/kernel/mm/transparent_hugepage/enabled`` "madvise", Debian's
# default). Read when a process starts: it goes into a child's environment. A batch
# worker's first ten-minute recording touched 70 000 fresh 4 kB pages, 7 000 with it.
MALLOC_HUGE_PAGES = "glibc.malloc.hugetlb=1"


def with_malloc_huge_pages(tunables: str | None) -> str:
    """``GLIBC_TUNABLES`` with :data:`MALLOC_HUGE_PAGES` added, unless it sets hugetlb itself."""
    if not tunables:
        return MALLOC_HUGE_PAGES
    if "glibc.malloc.hugetlb=" in tunables:
        return tunables
    return f"{tunables}:{MALLOC_HUGE_PAGES}"


__all__ = ["MALLOC_HUGE_PAGES", "available", "keep_freed_memory", "keep_out_of_full_collections",
           "leave_with_parent", "lower_priority", "one_thread", "pool_processes", "run_in_thread",
           "run_when_idle", "spawn_process", "spawned_process_pool", "start_fork_server", "start_thread",
           "thread_pool", "with_malloc_huge_pages"]
