"""Analyse many recordings on a Dask cluster: ``hydrofdi batch FILES_OR_DIRS... --out-dir DIR``.

Every recording is one task, :func:`analyze_to_files`, which runs exactly what
``hydrofdi analyze --json --out`` runs and writes ``DIR/<name>.json`` (the
``--json`` object, byte for byte) and ``DIR/<name>.results.mcap``. The tasks
go to the scheduler named by ``--scheduler tcp://HOST:8786`` (its workers
must see the files and ``DIR`` at the same paths: a shared disk), else to a
``LocalCluster`` of one single-threaded worker process per core. A file that
cannot be analysed (not MCAP, damaged, no usable channels) is a row of
``DIR/summary.csv`` with its error; the other files go on.

``summary.csv``: ``file, duration_s, detections, first_fault_s, diagnosis,
error``, one row per file in the order given.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path

from hydrofdi import runtime
from hydrofdi.errors import HydroFDIError, ParameterError

SUMMARY_COLUMNS = ("file", "duration_s", "detections", "first_fault_s", "diagnosis", "error")


def recordings(items: Iterable[str]) -> list[str]:
    """The ``.mcap`` files named or found (recursively, sorted) in the named folders."""
    found: list[str] = []
    for item in items:
        path = Path(item)
        if path.is_dir():
            found += sorted(str(p) for p in path.rglob("*.mcap") if p.is_file())
        else:
            found.append(item)
    return found


def output_names(paths: list[str]) -> list[str]:
    """A distinct file-name stem per recording: its own, then ``-2``, ``-3`` on a clash."""
    names: list[str] = []
    seen: dict[str, int] = {}  # stem -> recordings with it so far
    for path in paths:
        stem = Path(path).name.removesuffix(".mcap") or "recording"
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return names


def rig_of(path: str, rig_from: str) -> str:
    """The rig a recording is of: ``rig_from`` ``metadata`` reads the ``rig`` key of its
    ``hydrofdi.rig`` metadata; anything else is a regular expression searched in the file's
    name whose group ``rig`` (or first group, or whole match) is the rig's id.
    ParameterError saying which file and why when there is none."""
    from hydrofdi.io import open_recording
    from hydrofdi.stream_ids import check_stream_id

    name = Path(path).name
    if rig_from == "metadata":
        rig = open_recording(path).metadata.get("rig")
        if not rig:
            raise ParameterError("--rig-from", rig_from, f"recordings whose hydrofdi.rig metadata has a "
                                 f"'rig' key; {name} has none")
        return check_stream_id(rig)
    try:
        pattern = re.compile(rig_from)
    except re.error as error:
        raise ParameterError("--rig-from", rig_from, f"'metadata' or a regular expression ({error})") from None
    found = pattern.search(name)
    if found is None:
        raise ParameterError("--rig-from", rig_from, f"a pattern that matches every file's name; {name} "
                             "does not match it")
    groups = found.groupdict()
    return check_stream_id(groups.get("rig") or (found.group(1) if pattern.groups else found.group(0)))


def result_json(result: dict) -> str:
    """The text ``hydrofdi analyze --json`` prints for ``result``."""
    return json.dumps(result, allow_nan=False, default=str)


def analyze_to_files(path: str, out_json: str | None, out_mcap: str | None,
                     options: dict | None = None, own_worker: bool = False) -> dict:
    """Analyse ``path`` (a task on a worker); write its files; return its summary row.

    ``own_worker``: the worker is one of the batch's own LocalCluster, whose memory may
    be kept the way ``analyze`` keeps it (``runtime.keep_freed_memory``; Dask has its workers
    return freed memory at once, and a 2-minute recording took 1.1-1.3 s a file that way
    against 0.7-0.8 s). A worker of someone else's cluster is left as its owner set it.
    Never raises for a bad recording: the row's ``error`` says what is wrong."""
    from hydrofdi.analysis.analyze import analyze_file
    from hydrofdi.analysis.results import write_results_mcap

    if own_worker:
        runtime.keep_freed_memory()
        _quiet_the_closing_heartbeat()

    row: dict[str, str | int] = dict.fromkeys(SUMMARY_COLUMNS, "")  # a summary CSV row
    row["file"] = path
    options = dict(options or {})
    rig, database = options.pop("rig", None), options.pop("database", None)
    try:
        with runtime.one_thread():  # the worker's thread, as Dask keeps libraries to
            if rig is not None:
                analysis = _analyze_for_rig(path, rig, database, keep_traces=out_mcap is not None, **options)
            else:
                analysis = analyze_file(path, keep_traces=out_mcap is not None, **options)
            if out_mcap is not None:
                write_results_mcap(analysis, out_mcap)
        if out_json is not None:
            Path(out_json).write_text(result_json(analysis.result) + "\n")
    except HydroFDIError as error:
        row["error"] = str(error)
        return row
    except Exception as error:  # noqa: BLE001 - one broken file must not stop the batch
        row["error"] = f"internal error while analysing: {error!r}"
        return row
    result = analysis.result
    detections = result["detections"]
    row.update(duration_s=f"{result['duration_s']:.6g}", detections=len(detections),
               first_fault_s=f"{detections[0]['t_s']:.6g}" if detections else "",
               diagnosis=_diagnosis_text(result))
    return row


def _analyze_for_rig(path: str, rig: str, database: list[str], **options):
    """:func:`~hydrofdi.analysis.analyze.analyze_for_rig` with the rigs' database opened here."""
    from hydrofdi.analysis.analyze import analyze_for_rig
    from hydrofdi.rigs.store import RigStore

    store = RigStore.open(*database)
    try:
        return analyze_for_rig(store, rig, path, **options)
    finally:
        store.close()


class _ClosingHeartbeat(logging.Filter):
    """Drops Dask's report of a heartbeat cut off by its own worker's closing."""

    def __init__(self, worker) -> None:
        super().__init__()
        self.worker = worker

    def filter(self, record: logging.LogRecord) -> bool:
        from distributed.core import Status

        closing = self.worker.status in (Status.closing, Status.closing_gracefully, Status.closed)
        return not (closing and record.getMessage().startswith("Failed to communicate with scheduler "
                                                                "during heartbeat"))


def _quiet_the_closing_heartbeat() -> None:
    """Keep a clean batch's output clean: when the batch closes its cluster, a worker's
    heartbeat still on its way has its connection closed under it by the worker's own
    closing, and Dask logs that as an error with a traceback (in 1 of 6 batches of 8
    ten-minute recordings here). A heartbeat failing while the worker runs is still shown."""
    from distributed import get_worker

    worker_log = logging.getLogger("distributed.worker")
    if not any(isinstance(f, _ClosingHeartbeat) for f in worker_log.filters):
        worker_log.addFilter(_ClosingHeartbeat(get_worker()))


def _diagnosis_text(result: dict) -> str:
    """The first detection's diagnosis in words (its summary, else its fault), or ""."""
    candidates = [d.get("diagnosis") for d in result["detections"]]
    candidates.append((result.get("state") or {}).get("diagnosis"))
    for diagnosis in candidates:
        if isinstance(diagnosis, dict):
            return str(diagnosis.get("summary") or diagnosis.get("fault") or "")
        if diagnosis:
            return str(diagnosis)
    return ""


def run_batch(items: Iterable[str], out_dir: str | os.PathLike[str], *, scheduler: str | None = None,
              workers: int | None = None, options: dict | None = None,
              progress: Callable[[float], None] | None = None, rig_from: str | None = None,
              database: tuple[str | None, str] | None = None) -> list[dict]:
    """Analyse every recording of ``items`` on Dask; write the files; return the summary rows.

    With ``rig_from`` (:func:`rig_of`) each recording is analysed as its rig's, from the
    rig's baseline, and written to the rigs' ``database`` (URL or None, data folder): the
    workers must reach it (SQLite: the same path)."""
    paths = recordings(items)
    if not paths:
        raise ParameterError("FILES_OR_DIRS", list(items), "MCAP files, or folders holding .mcap files")
    each = [dict(options or {}) for _ in paths]
    if rig_from is not None:
        for path, file_options in zip(paths, each):
            file_options.update(rig=rig_of(path, rig_from), database=list(database or (None, "data")))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = output_names(paths)
    with _client(scheduler, workers) as client:
        futures = {i: client.submit(analyze_to_files, paths[i], str(out / f"{names[i]}.json"),
                                    str(out / f"{names[i]}.results.mcap"), each[i],
                                    own_worker=scheduler is None, pure=False, key=f"analyze-{i}-{names[i]}")
                   for i in _largest_first(paths)}
        rows = _gather([futures[i] for i in range(len(paths))], paths, progress)
    _write_summary(out / "summary.csv", rows)
    return rows


def _largest_first(paths: list[str]) -> list[int]:
    """The order in which to hand the recordings out: the largest first (Dask starts tasks
    in the order submitted). A file's analysis takes a time in proportion to its size, so
    the last files to finish are short ones and the workers end together: 7 two-minute
    recordings and one ten-minute one named last took 9.9 s on 2 workers in the order
    given, and 7.8 s largest first (whole commands, medians of 5 alternated). A file that
    cannot be read goes last; its task reports why."""

    def size_bytes(i: int) -> int:
        try:
            return os.path.getsize(paths[i])
        except OSError:
            return -1

    return sorted(range(len(paths)), key=size_bytes, reverse=True)


def _gather(futures: list, paths: list[str], progress) -> list[dict]:
    from distributed import as_completed

    rows: list[dict | None] = [None] * len(futures)
    index = {future.key: i for i, future in enumerate(futures)}
    for done, future in enumerate(as_completed(futures), 1):
        i = index[future.key]
        try:
            rows[i] = future.result()
        except Exception as error:  # noqa: BLE001 - a lost worker fails one file, not the batch
            rows[i] = {**dict.fromkeys(SUMMARY_COLUMNS, ""), "file": paths[i],
                       "error": f"the task failed on the cluster: {error!r}"}
        if progress:
            progress(done / len(futures))
    return [r for r in rows if r is not None]


class _client:
    """A ``distributed.Client`` on ``scheduler``, else on a LocalCluster of one process per core."""

    def __init__(self, scheduler: str | None, workers: int | None) -> None:
        self.scheduler, self.workers = scheduler, workers
        self.resources = contextlib.ExitStack()

    def __enter__(self):
        if self.scheduler:
            from distributed import Client

            try:
                return self.resources.enter_context(Client(self.scheduler, timeout="10s"))
            except (OSError, TimeoutError) as error:
                raise ParameterError("--scheduler", self.scheduler, "the address of a running Dask "
                                     f"scheduler, e.g. tcp://HOST:8786 ({error})") from None
        start_method = _start_worker_server()  # first: it imports while this process does
        import dask
        from distributed import Client, LocalCluster

        with contextlib.ExitStack() as resources:
            method = {"distributed.worker.multiprocessing-method": start_method}
            resources.enter_context(dask.config.set({**OWN_CLUSTER_CONFIG, **method}))
            cluster = resources.enter_context(LocalCluster(
                n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=40))
            client = resources.enter_context(Client(cluster))
            self.resources = resources.pop_all()
        return client

    def __exit__(self, *exc) -> None:
        self.resources.close()


# Dask's monitoring, eased for the batch's own cluster, which has no dashboard. On 8
# ten-minute recordings with 2 workers, the cluster's own process took 1.3 s of CPU during
# the run with Dask's defaults (0.25 s with these), and the workers' statistical profiler
# (100 stacks a second, for the dashboard's profile page) slowed every task: the tasks'
# sum was 36.0 s against 33.3 s. Memory limits still hold, checked every second.
OWN_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",  # Dask's 100 ms
    "distributed.admin.system-monitor.interval": "5s",  # the dashboard's CPU and I/O charts; 500 ms
    "distributed.admin.tick.interval": "500ms",  # the check for a blocked event loop; 20 ms
}

# What a worker process of the batch's own cluster imports before it is forked, and the
# environment it starts with: Dask's own for the processes it spawns
# (``distributed.nanny.pre-spawn-environ``: numeric libraries on one thread, one hash seed
# for all workers). A forked process does not get it from its nanny, which sets it in this
# process's environment all the same.
WORKER_PRELOAD = ("distributed", "hydrofdi.analysis.analyze", "hydrofdi.analysis.results",
                  "hydrofdi.analysis.batch")
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                      "PYTHONHASHSEED": "6640"}


def worker_environment() -> dict[str, str]:
    """What the own workers' environment adds to this process's: :data:`WORKER_ENVIRONMENT`
    and glibc malloc's huge pages in ``GLIBC_TUNABLES`` (``runtime.with_malloc_huge_pages``;
    read when a process starts, so it is given to the fork server, which passes it on)."""
    return {**WORKER_ENVIRONMENT,
            "GLIBC_TUNABLES": runtime.with_malloc_huge_pages(os.environ.get("GLIBC_TUNABLES"))}


def _start_worker_server() -> str:
    """Start multiprocessing's fork server, importing :data:`WORKER_PRELOAD`; the start
    method for the LocalCluster's workers ("forkserver", or "spawn" where there is none).

    Spawned, each worker imports ``distributed`` (0.8 s) once it starts and the analysis
    (1.1 s) with its first file, after this process has imported ``distributed`` itself:
    the three come one after another. The fork server imports them once, while this
    process imports ``distributed``, and forks every worker ready. A forked worker also ends
    without the interpreter's teardown (``os._exit``), which had taken 0.9 s of every
    batch's shutdown. Together with ``batch``'s own quick exit (cli.QUICK_EXIT_COMMANDS),
    8 two-minute recordings took 6.8 s against 8.4 s with 2 workers and 9.9 s against
    11.7 s with one (whole commands, medians of 3 alternated). The server ends with this
    process."""
    return runtime.start_fork_server(WORKER_PRELOAD, worker_environment())


def _write_summary(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
