"""REST: health, live streams, detectors and scenarios (docs/protocol.md).

Routes that touch a stream are ``async`` so they run in the event loop, between
two batches of the stream's monitor, never concurrently with one.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel, Field

from hydrofdi.errors import HydroFDIError, ParameterError, SpecError
from hydrofdi.live.manager import StreamManager
from hydrofdi.live.stream import Stream
from hydrofdi.model.params import preset
from hydrofdi.model.scenarios import list_scenarios
from hydrofdi.monitor.detectors import DETECTOR_NAMES, detector_options

router = APIRouter(prefix="/api")


class DetectorChoice(BaseModel):
    """Body of ``PUT /api/streams/{id}/detector``."""

    detector: str = Field(description="one of " + ", ".join(DETECTOR_NAMES))
    options: dict[str, Any] = Field(default_factory=dict, description="options; see GET /api/detectors")


class NewStream(BaseModel):
    """Body of ``POST /api/streams``."""

    scenario: str = Field(description="a scenario name; see GET /api/scenarios")
    speed: float = Field(1.0, gt=0, le=1000, description="× real time")


def _manager(request: Request) -> StreamManager:
    return request.app.state.streams


def _stream(request: Request, stream_id: str) -> Stream:
    stream = _manager(request).streams.get(stream_id)
    if stream is None:
        raise HTTPException(404, f"no stream {stream_id!r}; see GET /api/streams")
    return stream


@router.get("/health")
async def health() -> dict:
    """``{"status": "ok"}`` while the server runs."""
    return {"status": "ok"}


@router.get("/streams")
async def streams(request: Request) -> list[dict]:
    """Every live stream: ``{id, source, preset, sample_rate_hz, state}``."""
    return [s.info() for s in _manager(request).streams.values()]


@router.post("/streams", status_code=201)
async def start_stream(request: Request, body: NewStream) -> dict:
    """Start a looped simulated stream of a scenario."""
    try:
        stream = await _manager(request).add_simulation(body.scenario, body.speed)
    except (SpecError, ParameterError) as error:
        raise HTTPException(422, str(error)) from None
    return stream.info()


@router.delete("/streams/{stream_id}", status_code=204)
async def stop_stream(request: Request, stream_id: str) -> None:
    """Stop a stream; its viewers are closed with code 1001."""
    _stream(request, stream_id)
    await _manager(request).remove(stream_id)


@router.get("/streams/{stream_id}/state")
async def stream_state(request: Request, stream_id: str) -> dict:
    """The stream's fault state (``Monitor.state()``)."""
    return _stream(request, stream_id).monitor.state()


@router.put("/streams/{stream_id}/detector")
async def set_detector(request: Request, stream_id: str, body: DetectorChoice) -> dict:
    """Switch the stream's detector; 422 with the reason for a bad name or option."""
    monitor = _stream(request, stream_id).monitor
    try:
        monitor.set_detector(body.detector, body.options)
    except HydroFDIError as error:
        raise HTTPException(422, str(error)) from None
    return monitor.state()


@router.get("/detectors")
def detectors() -> dict:
    """Every detector with its options and their defaults (thesis values of ``thesis-sim``)."""
    params = preset("thesis-sim")
    return {name: detector_options(name, None, params) for name in DETECTOR_NAMES}


@router.get("/scenarios")
def scenarios() -> list[dict]:
    """Every scenario: ``{name, title, figure, preset, duration_s}``."""
    return [{"name": s.name, "title": s.title, "figure": s.figure, "preset": s.params.name,
             "duration_s": s.duration_s} for s in list_scenarios()]
