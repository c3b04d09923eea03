"""Errors to HTTP answers, in one place.

Routes raise :class:`~hydrofdi.errors.HydroFDIError` subclasses and never
build an HTTP answer for an error themselves; :func:`install` maps each to
its status code (:data:`STATUS`, the first match wins) with the error's own
message as ``{"detail": "..."}`` (docs/protocol.md). The few errors only the
HTTP layer has (an upload too large, an analysis not finished, a missing
asset) are defined here, built from their fields like the rest of the tree.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from hydrofdi.errors import HydroFDIError, NotFoundError, ParameterError, RecordingError, SampleError, SpecError
from hydrofdi.live.limits import LimitReached


class UploadRefused(HydroFDIError):
    """The upload is not a multipart form with one MCAP ``file`` in it."""

    def __init__(self, problem: str) -> None:
        self.problem = problem
        super().__init__(problem)


class UploadTooLarge(HydroFDIError):
    """``what`` (the file, the upload) is over the limit of ``limit_bytes``."""

    def __init__(self, what: str, limit_bytes: int) -> None:
        self.what = what
        self.limit_bytes = limit_bytes
        super().__init__(f"{what} is larger than the limit of {mib(limit_bytes)} (HYDROFDI_MAX_UPLOAD_MB)")


class NotReadyError(HydroFDIError):
    """``kind`` ``name`` exists but is not done (``status``; ``error`` when it failed)."""

    def __init__(self, kind: str, name: str, status: str, error: str | None = None) -> None:
        self.kind, self.name, self.status, self.error = kind, name, status, error
        super().__init__(f"{kind} {name} is {status}" + (f": {error}" if error else ""))


class AnalysisBusy(HydroFDIError):
    """Analysis ``name`` is between its thread taking it and its worker starting."""

    def __init__(self, name: str) -> None:
        self.name = name
        super().__init__(f"analysis {name} is starting and cannot be stopped this instant; "
                         "send the DELETE again in a second")


class AnalysesFull(HydroFDIError):
    """The analyses waiting or running already take the disk kept for analyses."""

    def __init__(self, limit_bytes: int, waiting: int) -> None:
        self.limit_bytes, self.waiting = limit_bytes, waiting
        super().__init__(f"no room for this upload: analyses waiting, running or being uploaded ({waiting}) "
                         f"take the {limit_bytes / 1024**3:.3g} GiB kept for analyses "
                         "(HYDROFDI_ANALYSES_MAX_GB); upload again when they have finished, or delete "
                         "queued ones (DELETE /api/analyses/{id})")


class MissingAsset(HydroFDIError):
    """A file the server serves is not installed; ``remedy`` says how to get it."""

    def __init__(self, name: str, remedy: str) -> None:
        self.name, self.remedy = name, remedy
        super().__init__(f"{name} not found: {remedy}")


STATUS: tuple[tuple[type[HydroFDIError], int], ...] = (
    (NotFoundError, 404),
    (MissingAsset, 404),
    (NotReadyError, 409),
    (AnalysisBusy, 409),
    (LimitReached, 429),
    (UploadTooLarge, 413),
    (AnalysesFull, 507),
    (UploadRefused, 400),
    (ParameterError, 422),
    (SpecError, 422),
    (SampleError, 422),
    (RecordingError, 400),
)
DEFAULT_STATUS = 400  # any other HydroFDIError: the request asked for something that cannot be


def status_of(error: HydroFDIError) -> int:
    """The HTTP status code of ``error`` (see :data:`STATUS`)."""
    return next((code for kind, code in STATUS if isinstance(error, kind)), DEFAULT_STATUS)


def mib(n: int) -> str:
    """``n`` bytes in MiB, as the upload messages say it."""
    return f"{n / 1048576:.3g} MiB"


async def _hydrofdi_error(request: Request, error: Exception) -> JSONResponse:
    assert isinstance(error, HydroFDIError)
    return JSONResponse({"detail": str(error)}, status_code=status_of(error))


async def _validation_error(request: Request, error: Exception) -> JSONResponse:
    """422 with one readable ``detail`` string, as docs/protocol.md promises."""
    assert isinstance(error, RequestValidationError)
    parts = [f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in error.errors()]
    return JSONResponse({"detail": "; ".join(parts)}, status_code=422)


def install(app: FastAPI) -> None:
    """Answer every HydroFDIError and every request validation error as above."""
    app.add_exception_handler(HydroFDIError, _hydrofdi_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
