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

import csv
import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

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
    names, seen = [], {}
    for path in paths:
        stem = Path(path).name.removesuffix(".mcap") or "recording"
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return names


def result_json(result: dict) -> str:
    """The text ``hydrofdi analyze --json`` prints for ``result``."""
    return json.dumps(result, allow_nan=False, default=str)


def analyze_to_files(path: str, out_json: str | None, out_mcap: str | None,
                     options: dict | None = None, own_worker: bool = False) -> dict:
    """Analyse ``path`` (a task on a worker); write its files; return its summary row.

    ``own_worker``: the worker is one of the batch's own LocalCluster, whose memory may
    be kept the way ``analyze`` keeps it (``cli.keep_freed_memory``; Dask has its workers
    return freed memory at once, and a 2-minute recording took 1.1-1.3 s a file that way
    against 0.7-0.8 s). A worker of someone else's cluster is left as its owner set it.
    Never raises for a bad recording: the row's ``error`` says what is wrong."""
    from hydrofdi.analysis.analyze import analyze_file
    from hydrofdi.analysis.results import write_results_mcap
    from hydrofdi.io.threads import one_thread

    if own_worker:
        from hydrofdi.cli import keep_freed_memory

        keep_freed_memory()

    row = dict.fromkeys(SUMMARY_COLUMNS, "")
    row["file"] = path
    try:
        with one_thread():  # the worker's thread, as Dask keeps libraries to (io/threads.py)
            analysis = analyze_file(path, keep_traces=out_mcap is not None, **(options or {}))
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
              progress: Callable[[float], None] | None = None) -> list[dict]:
    """Analyse every recording of ``items`` on Dask; write the files; return the summary rows."""
    paths = recordings(items)
    if not paths:
        raise ParameterError("FILES_OR_DIRS", list(items), "MCAP files, or folders holding .mcap files")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = output_names(paths)
    with _client(scheduler, workers) as client:
        futures = [client.submit(analyze_to_files, path, str(out / f"{name}.json"),
                                 str(out / f"{name}.results.mcap"), options,
                                 own_worker=scheduler is None, pure=False, key=f"analyze-{i}-{name}")
                   for i, (path, name) in enumerate(zip(paths, names))]
        rows = _gather(futures, paths, progress)
    _write_summary(out / "summary.csv", rows)
    return rows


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
        self.cluster = self.client = None

    def __enter__(self):
        from distributed import Client, LocalCluster

        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as error:
                raise ParameterError("--scheduler", self.scheduler, "the address of a running Dask "
                                     f"scheduler, e.g. tcp://HOST:8786 ({error})") from None
            return self.client
        self.cluster = LocalCluster(n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1,
                                    processes=True, dashboard_address=None, silence_logs=40)
        self.client = Client(self.cluster)
        return self.client

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _write_summary(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
