"""Analysis jobs: one folder each under ``DATA_DIR/analyses/<id>/``, run one at a time.

A folder holds ``upload.mcap``, ``job.json`` (status, progress, error,
result, options), and once done ``results.mcap``, ``results.csv`` and
``traces.npz`` (per-sample arrays for the charts). Jobs run through
:func:`analyze_upload` (:func:`hydrofdi.analysis.analyze.analyze_file`, what
``hydrofdi analyze`` runs) outside the server's process, so a large upload
never takes the interpreter from the live streams: on the Dask cluster of
``scheduler`` (``HYDROFDI_DASK_SCHEDULER``, ``tcp://HOST:8786``; its workers must see
``DATA_DIR`` at the same path), else in one local worker process, one
analysis at a time. The worker reports progress through a ``progress`` file
in the folder. Jobs survive a restart; one that was queued or running when
the server stopped is marked failed.

Retention: the folders together take at most ``max_bytes``
(``HYDROFDI_ANALYSES_MAX_GB``); after every analysis and at start, the oldest
finished (done or failed) ones are deleted until they fit, never the newest
one nor one that is queued or running. Analyses waiting or running and
uploads still arriving are bounded too: an upload that would take them past
``max_bytes`` is refused (:class:`~hydrofdi.api.errors.AnalysesFull`, 507),
at once when they are there already, else as soon as its bytes pass it.
:meth:`JobStore.delete` removes one on request: a queued one is cancelled, a
running one stopped (the local worker process is ended and started again for
the next analysis; on Dask its task is cancelled).
"""

from __future__ import annotations

import builtins
import logging
import os
import re
import shutil
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import orjson

from hydrofdi.api.errors import AnalysesFull, AnalysisBusy
from hydrofdi.errors import HydroFDIError, NotFoundError
from hydrofdi.runtime import (
    leave_with_parent, pool_processes, run_when_idle, spawned_process_pool, thread_pool,
)

if TYPE_CHECKING:
    from distributed import Client

log = logging.getLogger("hydrofdi.api")
UPLOAD_NAME = "upload.mcap"
PROGRESS_NAME = "progress"
FINISHED = ("done", "failed")
POLL_S = 0.2  # how often a job's thread looks at its worker's progress


def start_analysis_worker(parent_pid: int) -> None:
    """Run in the local analysis worker as it starts: it exits with the server, and it runs
    only on cores the live streams leave (``run_when_idle``), so a large upload never slows one."""
    leave_with_parent(parent_pid)
    run_when_idle()


def analyze_upload(folder: str, options: dict) -> tuple[str, dict | str]:
    """Run in a worker process: analyse ``folder/upload.mcap``, write its result files.

    Returns ("done", result), ("failed", message for the user) or ("crashed", repr)."""
    from hydrofdi.analysis import analyze_file, write_results

    root = Path(folder)
    last = [0.0]

    def progress(fraction: float) -> None:
        if time.monotonic() - last[0] >= POLL_S or fraction >= 1.0:
            last[0] = time.monotonic()
            (root / PROGRESS_NAME).write_text(f"{fraction:.4f}")

    try:
        path = str(root / UPLOAD_NAME)
        run = {"preset": options.get("preset"), "detector": options.get("detector"), "progress": progress,
               "keep_traces": True}
        analysis = _for_rig(path, options, run) if options.get("rig") else analyze_file(path, **run)
        np.savez(root / "traces.npz", **analysis.traces)
        write_results(analysis, str(root / "results.mcap"), str(root / "results.csv"))
    except HydroFDIError as error:
        return "failed", str(error)
    except Exception as error:  # noqa: BLE001 - a bug must fail the job, not the worker
        return "crashed", repr(error)
    return "done", analysis.result


def _for_rig(path: str, options: dict, run: dict):
    """The analysis of an upload given a ``rig``: against its baseline, into its history."""
    from datetime import datetime

    from hydrofdi.analysis.analyze import analyze_for_rig
    from hydrofdi.rigs.store import RigStore

    url, data_dir = options["database"]
    at = datetime.fromisoformat(options["recorded_at"]) if options.get("recorded_at") else None
    store = RigStore.open(url, data_dir)
    try:
        return analyze_for_rig(store, options["rig"], path, at, **run)
    finally:
        store.close()


def warm_up() -> None:
    """Import what an analysis needs, so the first upload does not wait for it."""
    import hydrofdi.analysis.analyze  # noqa: F401
    import hydrofdi.analysis.results  # noqa: F401


class Engine:
    """Where analyses run: a Dask cluster (``scheduler``) or one local worker process,
    started (and warmed up) at once, and started again if it dies."""

    def __init__(self, scheduler: str | None) -> None:
        self.scheduler = scheduler
        self._pool: ProcessPoolExecutor | None = None
        self._client: Client | None = None
        self._lock = threading.Lock()
        if not scheduler:
            with self._lock:
                self._local().submit(warm_up)

    def _local(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = spawned_process_pool(1, start_analysis_worker, (os.getpid(),))
        return self._pool

    @property
    def slots(self) -> int:
        """Analyses in flight at once: the cluster queues many, the local process one."""
        return 8 if self.scheduler else 1

    def submit(self, folder: Path, options: dict):
        with self._lock:
            if self.scheduler:
                if self._client is None:
                    from distributed import Client

                    self._client = Client(self.scheduler, timeout="10s")
                return self._client.submit(analyze_upload, str(folder), options, pure=False)
            try:
                return self._local().submit(analyze_upload, str(folder), options)
            except BrokenProcessPool:  # the worker died (killed, out of memory): a new one
                self._pool = None
                return self._local().submit(analyze_upload, str(folder), options)

    def cancel(self, future) -> None:
        """Stop the analysis of ``future`` where it runs: its Dask task is cancelled; the local
        worker process is ended (the next :meth:`submit` starts a new one)."""
        with self._lock:
            if self.scheduler:
                future.cancel()
                return
            if self._pool is not None:
                for process in pool_processes(self._pool):
                    process.terminate()
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None

    def close(self) -> None:
        """Stop the local worker at once (an analysis still running is abandoned: the server
        is stopping) and let go of its pool. uvicorn ends the process with the signal that
        stopped it, so no exit handler runs after this: a pool still referenced here left
        its 5 semaphores to multiprocessing's resource tracker, which warned of them on
        every stop."""
        with self._lock:
            if self._pool is not None:
                for process in pool_processes(self._pool):
                    process.terminate()
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
            if self._client is not None:
                self._client.close()


@dataclass
class Job:
    """One analysis; ``status`` is queued, running, done or failed."""

    id: str
    folder: Path
    filename: str  # as uploaded; stands for the server's path in messages and the result
    options: dict = field(default_factory=dict)  # preset, detector
    status: str = "queued"
    progress: float = 0.0
    error: str | None = None
    result: dict | None = None
    created: float = field(default_factory=time.time)  # Unix time of the upload, s
    upload_bytes: int = 0  # the uploaded file's size, counted while the job waits or runs
    cancelled: bool = False  # deleted while it ran: its thread cleans up and saves nothing

    def to_json(self) -> dict:
        """``{id, status, progress, error, result}`` as ``GET /api/analyses/{id}`` answers."""
        return {"id": self.id, "status": self.status, "progress": self.progress, "error": self.error,
                "result": self.result}

    def summary(self) -> dict:
        """``{id, status, filename, size_bytes, created}`` as ``GET /api/analyses`` lists it."""
        return {"id": self.id, "status": self.status, "filename": self.filename, "size_bytes": self.size_bytes(),
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.created))}

    def size_bytes(self) -> int:
        """Bytes of the files in its folder."""
        total = 0
        for path in self.folder.glob("*"):
            try:
                total += path.stat().st_size if path.is_file() else 0
            except OSError:
                continue
        return total

    def save(self) -> None:
        tmp = self.folder / "job.json.tmp"
        tmp.write_bytes(orjson.dumps({**self.to_json(), "filename": self.filename, "options": self.options,
                                      "created": self.created}, option=orjson.OPT_SERIALIZE_NUMPY))
        os.replace(tmp, self.folder / "job.json")

    def set_progress(self, fraction: float) -> None:
        self.progress = round(min(max(fraction, 0.0), 1.0), 4)


class JobStore:
    """Jobs by id, persisted in ``root``, at most ``max_bytes`` of them; see the module docstring."""

    def __init__(self, root: Path, max_bytes: int | None = None, scheduler: str | None = None) -> None:
        self.root = root
        self.engine = Engine(scheduler)
        self.max_bytes = max_bytes
        root.mkdir(parents=True, exist_ok=True)
        self.jobs: dict[str, Job] = {}
        self._futures: dict[str, Future] = {}
        self._running: dict[str, object] = {}  # job id -> the engine's future of its analysis
        self._receiving: dict[str, int] = {}  # job id -> bytes of its upload received so far
        self._lock = threading.Lock()  # the jobs dict and deletions: the loop, request threads, the worker
        self._worker = thread_pool(self.engine.slots, "hydrofdi-analysis")
        self._load()
        self.enforce_retention()

    def list(self) -> list[dict]:
        """Every analysis, oldest first (:meth:`Job.summary`)."""
        with self._lock:
            jobs = sorted(self.jobs.values(), key=lambda j: j.created)
        return [job.summary() for job in jobs]

    def delete(self, job_id: str) -> None:
        """Delete analysis ``job_id`` and its files, cancelling it when queued and stopping it
        when running: NotFoundError if unknown, AnalysisBusy if it cannot be stopped (only in
        the instant between its thread taking it and its worker starting)."""
        with self._lock:
            job = self.jobs.get(job_id)
            if job is None:
                raise NotFoundError("analysis", job_id, "see GET /api/analyses")
            future = self._futures.get(job_id)
            if job.status not in FINISHED and not (future is not None and future.cancel()):
                running = self._running.get(job_id)
                if running is None:
                    raise AnalysisBusy(job_id)
                job.cancelled = True
                self.engine.cancel(running)
            self._drop(job)

    def upload_budget(self, job_id: str) -> Callable[[int], None]:
        """The ``charge`` of the upload into ``job_id``'s folder (``receive_upload``): it counts
        the upload's bytes and raises AnalysesFull once analyses waiting or running and uploads
        arriving would pass ``max_bytes``; raised at once when they already do. End with
        :meth:`end_upload`."""
        if self.max_bytes is None:
            return lambda n_bytes: None
        self.enforce_retention()
        max_bytes = self.max_bytes
        with self._lock:
            self._receiving[job_id] = 0
            waiting = self._waiting_bytes()
        if waiting >= max_bytes:
            self.end_upload(job_id)
            raise AnalysesFull(max_bytes, self._waiting_count())

        def charge(n_bytes: int) -> None:
            with self._lock:
                self._receiving[job_id] = self._receiving.get(job_id, 0) + n_bytes
                waiting = self._waiting_bytes()
            if waiting > max_bytes:
                raise AnalysesFull(max_bytes, self._waiting_count())
        return charge

    def end_upload(self, job_id: str) -> None:
        """The upload into ``job_id`` is over (submitted or refused): stop counting it as arriving."""
        with self._lock:
            self._receiving.pop(job_id, None)

    def _waiting_bytes(self) -> int:
        """Bytes of analyses waiting or running and of uploads arriving (the lock held)."""
        waiting = sum(job.upload_bytes for job in self.jobs.values() if job.status not in FINISHED)
        return waiting + sum(self._receiving.values())

    def _waiting_count(self) -> int:
        with self._lock:
            return sum(job.status not in FINISHED for job in self.jobs.values()) + len(self._receiving)

    def enforce_retention(self) -> builtins.list[str]:  # in this class, list is the method
        """Delete the oldest finished analyses until all fit in ``max_bytes``; their ids."""
        if self.max_bytes is None:
            return []
        with self._lock:
            jobs = sorted(self.jobs.values(), key=lambda j: j.created)
            sizes = {job.id: job.size_bytes() for job in jobs}
            total, removed = sum(sizes.values()), []
            for job in jobs[:-1]:  # never the newest
                if total <= self.max_bytes:
                    break
                if job.status in FINISHED:
                    total -= sizes[job.id]
                    self._drop(job)
                    removed.append(job.id)
        if removed:
            log.warning("deleted %d old analyses (%s): over HYDROFDI_ANALYSES_MAX_GB = %.3g GiB",
                        len(removed), ", ".join(removed), self.max_bytes / 1024**3)
        return removed

    def _drop(self, job: Job) -> None:
        """Forget ``job`` and delete its folder (the lock held)."""
        self.jobs.pop(job.id, None)
        self._futures.pop(job.id, None)
        shutil.rmtree(job.folder, ignore_errors=True)

    def new_folder(self) -> tuple[str, Path]:
        """A fresh job id and its (created) folder, for the upload to land in."""
        job_id = uuid.uuid4().hex[:12]
        folder = self.root / job_id
        folder.mkdir()
        return job_id, folder

    def submit(self, job_id: str, filename: str, options: dict) -> Job:
        """Queue the analysis of ``<folder>/upload.mcap`` with ``options`` (preset, detector)."""
        job = Job(job_id, self.root / job_id, filename, options)
        job.upload_bytes = (job.folder / UPLOAD_NAME).stat().st_size
        job.save()
        with self._lock:
            self.jobs[job_id] = job
            self._futures[job_id] = self._worker.submit(self._run, job)
        return job

    def close(self) -> None:
        """Stop taking work; a running analysis finishes in the background."""
        self._worker.shutdown(wait=False, cancel_futures=True)
        self.engine.close()

    def _run(self, job: Job) -> None:
        job.status = "running"
        job.save()
        upload = str(job.folder / UPLOAD_NAME)
        try:
            running = self.engine.submit(job.folder, job.options)
            with self._lock:
                self._running[job.id] = running
            status, value = self._wait(job, running)
        except Exception as error:  # noqa: BLE001 - a lost worker or cluster fails the job only
            if not job.cancelled:
                log.exception("analysis %s could not run", job.id)
            status, value = "crashed", repr(error)
        # Until its final status is saved the job stays in _running (under the lock), so a
        # DELETE in between stops it rather than finding it neither running nor finished.
        with self._lock:
            self._running.pop(job.id, None)
            if not job.cancelled:
                self._finish(job, status, value, upload)
        if job.cancelled:  # deleted while it ran: what its worker left goes too
            shutil.rmtree(job.folder, ignore_errors=True)
            log.info("analysis %s was deleted while it ran: stopped", job.id)
            return
        self.enforce_retention()

    def _finish(self, job: Job, status: str, value: dict | str, upload: str) -> None:
        """Record the worker's answer in ``job`` and save it (the lock held)."""
        if status == "done":
            assert isinstance(value, dict), "a finished analysis answers its result"
            result = dict(value)
            result["file"] = job.filename
            result["warnings"] = [w.replace(upload, job.filename) for w in result["warnings"]]
            job.result, job.status, job.progress = result, "done", 1.0
        elif status == "failed":
            job.status, job.error = "failed", str(value).replace(upload, job.filename)
        else:
            log.error("analysis %s crashed: %s", job.id, value)
            job.status, job.error = "failed", f"internal error while analysing: {value}"
        (job.folder / PROGRESS_NAME).unlink(missing_ok=True)
        job.save()
        self._futures.pop(job.id, None)

    @staticmethod
    def _wait(job: Job, future) -> tuple[str, dict | str]:
        """The worker's answer; meanwhile its progress file sets ``job.progress``."""
        progress = job.folder / PROGRESS_NAME
        while not future.done():
            time.sleep(POLL_S)
            try:
                job.set_progress(float(progress.read_text() or 0.0))
            except (OSError, ValueError):
                continue
        return future.result()

    def _load(self) -> None:
        for folder in self.root.iterdir():  # an upload cut short by a crash: no job.json
            if folder.is_dir() and re.fullmatch(r"[0-9a-f]{12}", folder.name) and not (folder / "job.json").exists():
                shutil.rmtree(folder, ignore_errors=True)
        for path in sorted(self.root.glob("*/job.json")):
            try:
                data = orjson.loads(path.read_bytes())
            except (OSError, orjson.JSONDecodeError) as error:
                log.warning("ignoring %s: %s", path, error)
                continue
            created = data.get("created")
            if not isinstance(created, (int, float)):
                created = path.stat().st_mtime  # an analysis from before "created" was kept
            job = Job(path.parent.name, path.parent, data.get("filename", UPLOAD_NAME),
                      data.get("options", {}), data["status"], data.get("progress", 0.0),
                      data.get("error"), data.get("result"), float(created))
            if job.status in ("queued", "running"):
                job.status, job.error = "failed", "the server stopped before this analysis finished; upload again"
                job.save()
            self.jobs[job.id] = job
