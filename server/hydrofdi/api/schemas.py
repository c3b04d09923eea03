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


class RigInfo(Answer):
    """A rig the server knows (``GET /api/rigs``); times ISO 8601 UTC."""

    id: str = Field(description="the rig's id: the stream id of its ingest or MQTT stream")
    preset: str | None = Field(None, description="its parameter set (thesis-sim, thesis-rig)")
    commissioned_at: str | None = Field(None, description="when its current baseline was recorded; null: never")
    last_seen: str | None = Field(None, description="its last sample or analysis")
    state: str | None = Field(None, description="its stream's last state (calibrating, normal, fault, stopped)")


class RigBaseline(Answer):
    recorded_at: str | None = None
    source: str | None = Field(None, description="the recording it was learned on")
    preset: str | None = None
    version: int | None = None
    size_bytes: int | None = None


class RigDetail(RigInfo):
    """One rig (``GET /api/rigs/{id}``): its baseline in brief and its limits."""

    baseline: RigBaseline | None = Field(None, description="null when never commissioned")
    limits: dict[str, float] = Field(default_factory=dict, description="per parameter, SI units: the "
                                     "preset's defaults with those set for the rig")
    limits_set: dict[str, float] = Field(default_factory=dict, description="the limits set for the rig")


class HistoryItem(Answer):
    kind: str = Field(description="episode, event, analysis or commissioning")
    at: str = Field(description="when, ISO 8601 UTC (an episode's start)")


class RigHistory(Answer):
    """A page of a rig's history, newest first (``GET /api/rigs/{id}/history``)."""

    rig: str
    page: int
    per_page: int
    total: int
    items: list[HistoryItem]


class HealthSample(Answer):
    t: str = Field(description="ISO 8601 UTC")
    estimate: float | None = None
    interval: list[float | None] | None = Field(None, description="[low, high], 95 %")


class HealthTrend(Answer):
    per_day: float | None = Field(None, description="the parameter's change a day; null: no trend")
    interval: list[float | None] | None = None
    state: str | None = Field(None, description='"rising", "falling" or "no trend"')
    summary: str | None = None


class HealthForecast(Answer):
    reaches_limit_at: str | None = Field(None, description="ISO 8601 UTC, at this rate")
    interval: list[str] | None = Field(None, description="[earliest, latest], ISO 8601 UTC")
    limit: float | None = Field(None, description="the limit it reaches (a gain's or bias's side)")
    summary: str | None = None


class HealthReport(Answer):
    """One parameter's health (``GET /api/rigs/{id}/health``): points, trend and forecast."""

    unit: str
    limit: float | None = None
    points: list[HealthSample]
    trend: HealthTrend | None = None
    forecast: HealthForecast | None = Field(None, description="null when the trend is flat or away from the limit")


class RigLimits(Answer):
    limits: dict[str, float]
    limits_set: dict[str, float]
