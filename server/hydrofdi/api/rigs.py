"""REST: the rigs the server knows, their history, health and limits (docs/protocol.md).

The answers are built by :mod:`hydrofdi.rigs.reports` (the CLI's ``--json``
prints the same objects). The store's calls block, so these routes are plain
``def``: FastAPI runs them in its thread pool, off the event loop.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Query, Request

from hydrofdi.api.schemas import AS_BUILT, RigDetail, RigHistory, RigInfo, RigLimits, HealthReport
from hydrofdi.rigs import reports
from hydrofdi.rigs.commissioning import commission_request
from hydrofdi.rigs.store import MAX_PER_PAGE, RigStore

router = APIRouter(prefix="/api/rigs")


def _store(request: Request) -> RigStore:
    return request.app.state.rigs


@router.get("", response_model=list[RigInfo], **AS_BUILT)
def list_rigs(request: Request) -> list[dict]:
    """Every rig: ``id, preset, commissioned_at, last_seen, state`` (ISO 8601 UTC times)."""
    return reports.rigs_report(_store(request))


@router.get("/{rig_id}", response_model=RigDetail, **AS_BUILT)
def get_rig(request: Request, rig_id: str) -> dict:
    """One rig with a summary of its baseline and its limits (the defaults, with those set)."""
    return reports.rig_report(_store(request), rig_id)


@router.get("/{rig_id}/history", response_model=RigHistory, **AS_BUILT)
def get_history(request: Request, rig_id: str,
                since: Annotated[str | None, Query(description="ISO 8601, e.g. 2026-03-01T00:00:00Z")] = None,
                until: Annotated[str | None, Query(description="ISO 8601")] = None,
                page: Annotated[int, Query(ge=1)] = 1,
                per_page: Annotated[int, Query(ge=1, le=MAX_PER_PAGE)] = 100) -> dict:
    """Episodes, events, analyses and commissionings of the rig, newest first, one page."""
    return reports.history_report(_store(request), rig_id, reports.parse_time(since, "since"),
                                  reports.parse_time(until, "until"), page, per_page)


@router.get("/{rig_id}/health", response_model=dict[str, HealthReport], **AS_BUILT)
def get_health(request: Request, rig_id: str,
               parameter: Annotated[str | None, Query(description=reports.PARAMETER_NAMES)] = None,
               since: Annotated[str | None, Query(description="ISO 8601")] = None,
               span_days: Annotated[float | None, Query(gt=0, description="the trend's span, days")] = None) -> dict:
    """Per parameter: ``{unit, limit, points: [{t, estimate, interval}], trend, forecast}``."""
    return reports.health_reports(_store(request), rig_id, parameter, reports.parse_time(since, "since"),
                                  span_days)


@router.put("/{rig_id}/limits", response_model=RigLimits, **AS_BUILT)
def put_limits(request: Request, rig_id: str, body: Annotated[Any, Body()]) -> dict:
    """Set limits ``{parameter: value}`` (SI units); answers the rig's limits after."""
    store = _store(request)
    store.set_limits(rig_id, reports.checked_limits(body))
    return {"limits": reports.effective_limits(store, rig_id), "limits_set": store.limits(rig_id)}


@router.post("/{rig_id}/commission")
async def commission(request: Request, rig_id: str) -> dict:
    """Commission the rig from an uploaded recording (form field ``file``, optional ``recorded_at``)
    or from the last healthy minutes of its live stream (``?minutes=N``)."""
    return await commission_request(request, _store(request), rig_id)
