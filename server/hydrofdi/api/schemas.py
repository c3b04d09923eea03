"""The REST answers' shapes, so ``/docs`` documents them (FastAPI's ``response_model=``).

Each model names the fields the server sends, with their units, and allows
more (``extra="allow"``): a route's answer is validated against its model and
sent as it was built, never trimmed, and a field added by a later feature is
kept even before its model names it. Routes pass ``response_model_exclude_unset``
so a field the answer lacks is not added as ``null``.

Usage::

    @router.get("/{stream_id}/state", response_model=StreamState, response_model_exclude_unset=True)
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

#: What every route with a model passes along with it (the answer as built, nothing added).
AS_BUILT: dict[str, Any] = {"response_model_exclude_unset": True}


class Answer(BaseModel):
    """A REST answer: the named fields, and any others the server adds."""

    model_config = ConfigDict(extra="allow")


class Health(Answer):
    status: str = Field(description='"ok" while the server runs')


class Candidate(Answer):
    """One explanation the diagnosis weighed."""

    fault: str | None = Field(None, description="fault kind, e.g. supply-pressure, pressure-sensor")
    sensor: str | None = Field(None, description="the sensor, for a sensor fault (p_s, p_a, p_b, x, v)")
    parameter: str | None = Field(None, description="the parameter that moved (p_s, C_i, C_o, beta, f_d, gain, bias)")
    score: float | None = Field(None, description="0-1: how much of the evidence this explanation takes")


class Diagnosis(Answer):
    """What the balances say the fault is (``monitor/findings.py``)."""

    fault: str | None = Field(None, description="the fault kind found, null when none stands out")
    sensor: str | None = None
    parameter: str | None = None
    estimate: float | None = Field(None, description="the parameter's estimate, in `unit`")
    unit: str | None = Field(None, description="SI unit of `estimate` and `interval`")
    interval: list[float] | None = Field(None, description="[low, high] around the estimate")
    summary: str | None = Field(None, description="one sentence for the page")
    evidence: float | None = Field(None, description="how strongly the balances favour it (likelihood ratio)")
    window_s: list[float] | None = Field(None, description="[from, to] s of the samples it used")
    candidates: list[Candidate] = Field(default_factory=list, description="every explanation weighed, best first")
    others: list[Diagnosis] = Field(default_factory=list,
                                    description="further faults found at the same time, each shaped as this one")


class StreamInfo(Answer):
    """One stream as ``GET /api/streams`` lists it."""

    id: str
    source: str = Field(description="where its samples come from, e.g. simulator:demo")
    preset: str = Field(description="the rig's parameter set")
    sample_rate_hz: float
    state: str = Field(description="calibrating | normal | fault | stopped")
    error: str | None = Field(None, description="its last failure, if any")
    viewers: int = Field(description="open WebSocket viewers")


class StreamState(Answer):
    """A stream's fault state (``Monitor.state()``), with its last failure."""

    state: str = Field(description="calibrating | normal | fault | stopped")
    since_t_s: float | None = Field(None, description="stream time the state began (fault) or the last fault cleared")
    detector: str | None = Field(None, description="the active detector")
    statistic: float | None = Field(None, description="the detector's statistic; null until a new detector judged")
    threshold: float | None = None
    channel: str | None = Field(None, description="the residual or check that fired (v, p_a, balances, ...)")
    diagnosis: Diagnosis | None = Field(None, description="in the fault state: what the fault is")
    last_t_s: float | None = Field(None, description="stream time of the last sample, s")
    samples: int | None = Field(None, description="samples accepted")
    dropped: dict[str, int] = Field(default_factory=dict, description="samples dropped, per reason")
    error: str | None = None
    calibration_note: str | None = Field(None, description="what the stream calibrated on, when it matters")


class StreamEvent(Answer):
    """A fault event, as the WebSocket ``event`` message carries it."""

    type: str = Field(description="fault-detected | fault-cleared | observer-restarted | ...")
    t_s: float | None = Field(None, description="stream time, s")
    sample: int | None = Field(None, description="stream sample index")
    channel: str | None = None
    residual: float | None = Field(None, description="the residual at the detection, in its channel's unit")
    statistic: float | None = None
    threshold: float | None = None
    diagnosis: Diagnosis | None = Field(None, description="a detection's diagnosis so far; else null")


class ScenarioInfo(Answer):
    name: str
    title: str
    figure: str | None = Field(None, description="the thesis figure it reproduces (8.9), null for others")
    preset: str
    duration_s: float


class ThesisChartInfo(Answer):
    """How the thesis chart is drawn (``monitor/thesis_chart.py``)."""

    lead_s: float = Field(description="a rig's lead-in before each pass (the observer's start-up), not summed, s; "
                                      "none for a thesis run restarted from rest")
    pass_s: float = Field(description="a pass's length after its lead-in on a rig, s")
    reading: str = Field(description="what is summed, in words")


class Vocabulary(Answer):
    """The server's tables for the page."""

    detectors: dict[str, dict[str, Any]] = Field(description="name: default options (the first is the default)")
    presets: dict[str, dict[str, float]] = Field(description="name: {sample_rate_hz}")
    fault_kinds: dict[str, str] = Field(description="kind: what its value means")
    frame_keys: dict[str, str] = Field(description="per-sample key: unit, in frame order")
    residual_units: dict[str, str] = Field(description="residual channel: unit")
    thesis_chart: ThesisChartInfo


class NewAnalysis(Answer):
    id: str = Field(description="poll GET /api/analyses/{id}")


class AnalysisInfo(Answer):
    id: str
    status: str = Field(description="queued | running | done | failed")
    filename: str | None = Field(None, description="the uploaded file's name")
    size_bytes: int | None = None
    created: str | float | None = None


class AnalysisStatus(Answer):
    """An analysis job: ``result`` is ``hydrofdi analyze --json``'s object once done."""

    status: str = Field(description="queued | running | done | failed")
    progress: float | None = Field(None, description="0-1")
    error: str | None = None
    result: dict[str, Any] | None = None
