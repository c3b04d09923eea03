"""REST: upload a recording, follow its analysis, fetch charts and result files."""

from __future__ import annotations

import re
import shutil
from pathlib import PurePath

import numpy as np
import orjson
from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import FileResponse

from hydrofdi.api.schemas import AS_BUILT, AnalysisInfo, AnalysisStatus, NewAnalysis
from hydrofdi.analysis.traces import chart
from hydrofdi.api.errors import NotReadyError
from hydrofdi.api.jobs import UPLOAD_NAME, Job, JobStore
from hydrofdi.api.uploads import receive_upload
from hydrofdi.errors import NotFoundError, ParameterError
from hydrofdi.model.params import PRESETS
from hydrofdi.monitor.detectors import DETECTOR_NAMES
from hydrofdi.rigs.commissioning import parse_time
from hydrofdi.stream_ids import check_stream_id

router = APIRouter(prefix="/api/analyses")
RESULT_FILES = {"results.mcap": "application/octet-stream", "results.csv": "text/csv"}


def _jobs(request: Request) -> JobStore:
    return request.app.state.jobs


def _job(request: Request, job_id: str) -> Job:
    job = _jobs(request).jobs.get(job_id)
    if job is None:
        raise NotFoundError("analysis", job_id)
    return job


def _done(request: Request, job_id: str) -> Job:
    job = _job(request, job_id)
    if job.status != "done":
        raise NotReadyError("analysis", job_id, job.status, job.error)
    return job


@router.post("", status_code=202, response_model=NewAnalysis, **AS_BUILT,
             responses={400: {"description": "not MCAP or not multipart"},
                                             413: {"description": "over HYDROFDI_MAX_UPLOAD_MB"},
                                             507: {"description": "analyses waiting take "
                                                                  "HYDROFDI_ANALYSES_MAX_GB"},
                                             422: {"description": "unknown preset or detector"}})
async def upload(request: Request) -> dict:
    """Upload an MCAP recording (multipart field ``file``; optional ``preset``, ``detector``,
    ``rig``: analysed as that rig's, from its baseline when commissioned, and written to its
    history and health; ``recorded_at``: ISO 8601, else the recording's own first log time).

    The body is streamed to disk; the analysis runs in the background. Poll
    ``GET /api/analyses/{id}``.
    """
    jobs = _jobs(request)
    job_id, folder = jobs.new_folder()
    try:
        charge = jobs.upload_budget(job_id)
        filename, fields = await receive_upload(request, folder / UPLOAD_NAME,
                                                request.app.state.settings.max_upload_bytes, charge)
        options = {k: fields[k] for k in ("preset", "detector") if fields.get(k)}
        if options.get("preset", "thesis-sim") not in PRESETS:
            raise ParameterError("preset", options["preset"], f"one of {', '.join(PRESETS)}")
        if options.get("detector", "monitor") not in DETECTOR_NAMES:
            raise ParameterError("detector", options["detector"], f"one of {', '.join(DETECTOR_NAMES)}")
        if fields.get("rig"):
            options.update(_rig_options(request, fields))
    except BaseException:
        jobs.end_upload(job_id)
        shutil.rmtree(folder, ignore_errors=True)
        raise
    jobs.submit(job_id, filename, options)
    jobs.end_upload(job_id)
    return {"id": job_id}


def _rig_options(request: Request, fields: dict[str, str]) -> dict:
    """The options of an upload analysed as a rig's: its id, its time and where its history is."""
    settings = request.app.state.settings
    options = {"rig": check_stream_id(fields["rig"]),
               "database": [settings.database_url, str(settings.data_dir)]}
    if fields.get("recorded_at"):
        options["recorded_at"] = parse_time(fields["recorded_at"]).isoformat()
    return options


@router.get("", response_model=list[AnalysisInfo], **AS_BUILT)
def list_analyses(request: Request) -> list[dict]:
    """Every analysis kept, oldest first: ``{id, status, filename, size_bytes, created}``."""
    return _jobs(request).list()


@router.delete("/{job_id}", status_code=204, responses={404: {"description": "no such analysis"},
                                                      409: {"description": "it is starting: try again"}})
def delete_analysis(request: Request, job_id: str) -> None:
    """Delete an analysis and its files; a queued one is cancelled, a running one stopped."""
    _jobs(request).delete(job_id)


@router.get("/{job_id}", response_model=AnalysisStatus, **AS_BUILT)
def status(request: Request, job_id: str) -> dict:
    """``{status, progress, error, result}``; ``result`` is ``hydrofdi analyze --json``'s object."""
    return _job(request, job_id).to_json()


@router.get("/{job_id}/traces")
def traces(request: Request, job_id: str,
           max_points: int = Query(4000, ge=100, le=1_000_000, description="points to draw at most")) -> Response:
    """Chart data of the whole recording, decimated (min/max per bucket, detections kept)."""
    job = _done(request, job_id)
    with np.load(job.folder / "traces.npz") as data:
        arrays = {k: data[k] for k in data.files}
    body = orjson.dumps(chart(arrays, job.result or {}, max_points), option=orjson.OPT_SERIALIZE_NUMPY)
    return Response(body, media_type="application/json")


@router.get("/{job_id}/{name}")
def result_file(request: Request, job_id: str, name: str) -> FileResponse:
    """``results.mcap`` (``/fdi/...`` topics) or ``results.csv``, named after the upload
    (``pump-test.mcap`` gives ``pump-test-results.mcap``)."""
    if name not in RESULT_FILES:
        raise NotFoundError("file", name, f"there are {', '.join(RESULT_FILES)}")
    job = _done(request, job_id)
    return FileResponse(job.folder / name, media_type=RESULT_FILES[name], filename=download_name(job, name))


def download_name(job: Job, name: str) -> str:
    """``<upload stem>-<name>``: the uploaded file's name without its suffix (the id without one)."""
    stem = re.sub(r"[^\w.-]+", "_", PurePath(job.filename or "").stem).strip("._") or job.id
    return f"{stem}-{name}"
