"""REST: the live streams (docs/protocol.md).

Routes that touch a stream are ``async``: they run in the event loop, and a
stream's monitor is reached only through the stream (which keeps it to one
caller at a time, in a worker thread when busy).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

from hydrofdi.config import MAX_SPEED
from hydrofdi.errors import NotFoundError
from hydrofdi.live.manager import StreamManager
from hydrofdi.live.stream import Stream
from hydrofdi.api.schemas import AS_BUILT, StreamEvent, StreamInfo, StreamState
from hydrofdi.monitor.detectors import DETECTOR_NAMES

router = APIRouter(prefix="/api/streams")


class DetectorChoice(BaseModel):
    """Body of ``PUT /api/streams/{id}/detector``."""

    detector: str = Field(description="one of " + ", ".join(DETECTOR_NAMES))
    options: dict[str, Any] = Field(default_factory=dict, description="options; see GET /api/detectors")


class NewStream(BaseModel):
    """Body of ``POST /api/streams``."""

    scenario: str = Field(description="a scenario name; see GET /api/scenarios")
    speed: float = Field(1.0, gt=0, le=MAX_SPEED, description="× real time; all simulated and replayed "
                         "streams together play at most HYDROFDI_MAX_SIM_LOAD samples a second")


def _manager(request: Request) -> StreamManager:
    return request.app.state.streams


def _stream(request: Request, stream_id: str) -> Stream:
    stream = _manager(request).streams.get(stream_id)
    if stream is None:
        raise NotFoundError("stream", stream_id, "see GET /api/streams")
    return stream


@router.get("", response_model=list[StreamInfo], **AS_BUILT)
async def streams(request: Request) -> list[dict]:
    """Every live stream: ``{id, source, preset, sample_rate_hz, state, error, viewers}``."""
    return [s.info() for s in _manager(request).streams.values()]


@router.post("", status_code=201, response_model=StreamInfo, **AS_BUILT,
             responses={422: {"description": "unknown scenario or bad speed"},
                                             429: {"description": "HYDROFDI_MAX_STREAMS or HYDROFDI_MAX_SIM_LOAD "
                                                                  "reached"}})
async def start_stream(request: Request, body: NewStream) -> dict:
    """Start a looped simulated stream of a scenario."""
    stream = await _manager(request).add_simulation(body.scenario, body.speed)
    return stream.info()


@router.delete("/{stream_id}", status_code=204, responses={404: {"description": "no such stream"}})
async def stop_stream(request: Request, stream_id: str) -> None:
    """Stop a stream; its viewers are closed with code 1001."""
    _stream(request, stream_id)
    await _manager(request).remove(stream_id)


@router.get("/{stream_id}/state", response_model=StreamState, **AS_BUILT,
             responses={404: {"description": "no such stream"}})
async def stream_state(request: Request, stream_id: str) -> dict:
    """The stream's fault state (``Monitor.state()``) and ``error``, its last failure."""
    return _stream(request, stream_id).state()


@router.get("/{stream_id}/events", response_model=list[StreamEvent], **AS_BUILT,
             responses={404: {"description": "no such stream"}})
async def stream_events(request: Request, stream_id: str) -> list[dict]:
    """The stream's last 200 fault events, oldest first, each as the WebSocket ``event``
    message carries it (with ``diagnosis``: a fault's, see ``monitor/findings.py``; else ``null``)."""
    return _stream(request, stream_id).events()


@router.put("/{stream_id}/detector", response_model=StreamState, **AS_BUILT,
             responses={404: {"description": "no such stream"},
                                                422: {"description": "bad detector name or option"}})
async def set_detector(request: Request, stream_id: str, body: DetectorChoice) -> dict:
    """Switch the stream's detector; 422 with the reason for a bad name or option. The answer is
    the state with the new detector: ``statistic`` and ``threshold`` are ``null`` until it has judged."""
    return await _stream(request, stream_id).set_detector(body.detector, body.options)
