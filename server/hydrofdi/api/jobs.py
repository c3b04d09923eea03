"""Analysis jobs: one folder each under ``DATA_DIR/analyses/<id>/``, run one at a time.

A folder holds ``upload.mcap``, ``job.json`` (status, progress, error,
result, options), and once done ``results.mcap``, ``results.csv`` and
``traces.npz`` (per-sample arrays for the charts). Jobs run in a single
worker thread, off the event loop, through :func:`hydrofdi.analysis.analyze.analyze_file`
(what ``hydrofdi analyze`` runs). Jobs survive a restart; one that was queued
or running when the server stopped is marked failed.
"""

from __future__ import annotations

import logging
import os
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson

from hydrofdi.analysis import analyze_file, write_results_csv, write_results_mcap
from hydrofdi.errors import HydroFDIError

log = logging.getLogger("hydrofdi.api")
UPLOAD_NAME = "upload.mcap"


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

    def to_json(self) -> dict:
        """``{id, status, progress, error, result}`` as ``GET /api/analyses/{id}`` answers."""
        return {"id": self.id, "status": self.status, "progress": self.progress, "error": self.error,
                "result": self.result}

    def save(self) -> None:
        tmp = self.folder / "job.json.tmp"
        tmp.write_bytes(orjson.dumps({**self.to_json(), "filename": self.filename, "options": self.options},
                                     option=orjson.OPT_SERIALIZE_NUMPY))
        os.replace(tmp, self.folder / "job.json")

    def set_progress(self, fraction: float) -> None:
        self.progress = round(min(max(fraction, 0.0), 1.0), 4)


class JobStore:
    """Jobs by id, persisted in ``root``; see the module docstring."""

    def __init__(self, root: Path) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        self.jobs: dict[str, Job] = {}
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hydrofdi-analysis")
        self._load()

    def new_folder(self) -> tuple[str, Path]:
        """A fresh job id and its (created) folder, for the upload to land in."""
        job_id = uuid.uuid4().hex[:12]
        folder = self.root / job_id
        folder.mkdir()
        return job_id, folder

    def submit(self, job_id: str, filename: str, options: dict) -> Job:
        """Queue the analysis of ``<folder>/upload.mcap`` with ``options`` (preset, detector)."""
        job = Job(job_id, self.root / job_id, filename, options)
        job.save()
        self.jobs[job_id] = job
        self._worker.submit(self._run, job)
        return job

    def close(self) -> None:
        """Stop taking work; a running analysis finishes in the background."""
        self._worker.shutdown(wait=False, cancel_futures=True)

    def _run(self, job: Job) -> None:
        job.status = "running"
        job.save()
        upload = str(job.folder / UPLOAD_NAME)
        try:
            analysis = analyze_file(upload, preset=job.options.get("preset"),
                                    detector=job.options.get("detector"), progress=job.set_progress,
                                    keep_traces=True)
            np.savez(job.folder / "traces.npz", **analysis.traces)
            write_results_mcap(analysis, str(job.folder / "results.mcap"))
            write_results_csv(analysis, str(job.folder / "results.csv"))
        except HydroFDIError as error:
            job.status, job.error = "failed", str(error).replace(upload, job.filename)
        except Exception as error:  # noqa: BLE001 - a bug must fail the job, not the worker
            log.exception("analysis %s crashed", job.id)
            job.status, job.error = "failed", f"internal error while analysing: {error!r}"
        else:
            analysis.result["file"] = job.filename
            analysis.result["warnings"] = [w.replace(upload, job.filename) for w in analysis.result["warnings"]]
            job.result, job.status, job.progress = analysis.result, "done", 1.0
        job.save()

    def _load(self) -> None:
        for path in sorted(self.root.glob("*/job.json")):
            try:
                data = orjson.loads(path.read_bytes())
            except (OSError, orjson.JSONDecodeError) as error:
                log.warning("ignoring %s: %s", path, error)
                continue
            job = Job(path.parent.name, path.parent, data.get("filename", UPLOAD_NAME),
                      data.get("options", {}), data["status"], data.get("progress", 0.0),
                      data.get("error"), data.get("result"))
            if job.status in ("queued", "running"):
                job.status, job.error = "failed", "the server stopped before this analysis finished; upload again"
                job.save()
            self.jobs[job.id] = job
