"""The analysis store without a server: deleting queued and running analyses, retention order."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import orjson
import pytest

from hydrofdi.api.errors import AnalysisBusy
from hydrofdi.api.jobs import UPLOAD_NAME, Job, JobStore
from hydrofdi.errors import NotFoundError


def _job(store: JobStore, status: str, size: int, created: float) -> Job:
    job_id, folder = store.new_folder()
    (folder / UPLOAD_NAME).write_bytes(b"x" * size)
    job = Job(job_id, folder, f"{job_id}.mcap", status=status, created=created)
    job.save()
    store.jobs[job_id] = job
    return job


def test_retention_removes_the_oldest_finished_first(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    try:
        old_running = _job(store, "running", 5000, 1.0)
        oldest = _job(store, "done", 5000, 2.0)
        failed = _job(store, "failed", 5000, 3.0)
        kept = _job(store, "done", 5000, 4.0)
        newest = _job(store, "done", 5000, 5.0)
        store.max_bytes = 3 * 5000 + 3 * 1000  # three of them, with their job.json
        assert store.enforce_retention() == [oldest.id, failed.id]
        assert [a["id"] for a in store.list()] == [old_running.id, kept.id, newest.id]
        assert not oldest.folder.exists() and kept.folder.exists()
        store.max_bytes = 1
        assert store.enforce_retention() == [kept.id], "never the newest, never a running one"
    finally:
        store.close()


def test_delete_cancels_a_queued_analysis_and_refuses_one_not_yet_started(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    release = threading.Event()
    try:
        store._worker.submit(release.wait)  # the one worker is busy: what is submitted now waits
        job_id, folder = store.new_folder()
        (folder / UPLOAD_NAME).write_bytes(b"\x89MCAP0\r\n")
        store.submit(job_id, "queued.mcap", {})
        assert store.jobs[job_id].status == "queued"
        store.delete(job_id)
        assert job_id not in store.jobs and not folder.exists()
        running = _job(store, "running", 10, time.time())  # taken, its worker not started
        with pytest.raises(AnalysisBusy, match="starting"):
            store.delete(running.id)
        with pytest.raises(NotFoundError):
            store.delete("nope")
    finally:
        release.set()
        store.close()


def test_old_analyses_without_a_created_time_and_cut_uploads(tmp_path: Path) -> None:
    first = JobStore(tmp_path)
    job = _job(first, "done", 10, 1.0)
    first.close()
    (tmp_path / "0123456789ab").mkdir()  # an upload the server never finished receiving
    saved = job.folder / "job.json"
    data = orjson.loads(saved.read_bytes())
    del data["created"]  # as written before analyses were listed
    saved.write_bytes(orjson.dumps(data))
    os.utime(saved, (1000.0, 1000.0))
    again = JobStore(tmp_path)
    try:
        assert [a["id"] for a in again.list()] == [job.id]
        assert again.jobs[job.id].created == 1000.0
        assert again.list()[0]["created"] == "1970-01-01T00:16:40Z"
        assert not (tmp_path / "0123456789ab").exists()
    finally:
        again.close()
