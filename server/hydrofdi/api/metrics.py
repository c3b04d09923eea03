"""``GET /metrics`` (and ``HEAD``): the live streams, MQTT, the analyses and the process for Prometheus.

Per live stream, labels ``stream``, ``source``, ``preset``:

==================================================  ==============================================
``hydrofdi_stream_fault``                           1 in state ``fault``, else 0
``hydrofdi_stream_state{state}``                    1 for the current state (calibrating, normal,
                                                    fault, stopped), 0 for the others
``hydrofdi_stream_samples_total``                   samples accepted
``hydrofdi_stream_dropped_total{reason}``           samples dropped, per reason of the contract
``hydrofdi_detections_total{channel}``              fault-detected events since this server started
``hydrofdi_detector_statistic``, ``..._threshold``  the active detector's (absent while unknown)
``hydrofdi_stream_lag_seconds``                     wall clock minus the last sample's ``t``, for
                                                    streams whose ``t`` is Unix time (> 1e9 s)
``hydrofdi_stream_viewers``                         WebSocket viewers
``hydrofdi_diagnosis_info{fault,sensor,parameter}`` 1 while a fault episode has a diagnosis
==================================================  ==============================================

Per rig of this server's live streams, labels ``rig``, ``parameter``, once it has health
points: ``hydrofdi_rig_health`` the last estimate (SI unit of the parameter) and
``hydrofdi_rig_forecast_days`` the days until the trend reaches the rig's limit (absent
when there is no trend or it never does; :mod:`hydrofdi.live.rig_memory`).

Besides: ``hydrofdi_mqtt_connected``, ``hydrofdi_mqtt_subscriptions_total`` (each reconnect
adds one), ``hydrofdi_mqtt_bad_payloads_total{stream}``, ``hydrofdi_mqtt_resends_total{stream}``,
``hydrofdi_mqtt_session_present``,
``hydrofdi_mqtt_lost_samples_total{stream}`` and ``hydrofdi_mqtt_last_loss_t_seconds{stream,edge}``
(the span of ``t`` that never came; all with ``HYDROFDI_MQTT_URL``),
``hydrofdi_analyses{status}`` (queued, running, done, failed),
``hydrofdi_event_loop_lag_seconds`` (a histogram of how late the server's
event loop woke, :mod:`hydrofdi.api.loop_lag`) and the process metrics of
``prometheus-client`` (``process_*``, ``python_*``).

Everything is read from the streams at scrape time, except the detections,
which are counted as their events pass (a stream keeps only its last 200).
``/metrics`` is a read like ``GET /api/streams``, which shows the same
facts: it needs no token (``api/access.py``); a Prometheus configured with
``authorization: {credentials: TOKEN}`` is let through all the same.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from datetime import datetime
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response
from prometheus_client import CollectorRegistry, GCCollector, PlatformCollector, ProcessCollector, generate_latest
from prometheus_client.core import (
    CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily, InfoMetricFamily, Metric,
)
from prometheus_client.exposition import CONTENT_TYPE_PLAIN_0_0_4

from hydrofdi.api.loop_lag import PERIOD_S, LoopLag
from hydrofdi.live.frames import PublishedFrame
from hydrofdi.live.manager import StreamManager
from hydrofdi.live.stream import Stream

router = APIRouter()
LABELS = ["stream", "source", "preset"]
STATES = ("calibrating", "normal", "fault", "stopped")
ANALYSIS_STATUSES = ("queued", "running", "done", "failed")
UNIX_TIME_S = 1e9  # a t beyond this (2001) is read as the rig's wall clock


class DetectionCounter:
    """Counts each stream's fault-detected events per channel, as they pass."""

    def __init__(self, manager: StreamManager) -> None:
        self.counts: dict[str, dict[str, int]] = {}
        for stream in manager.streams.values():
            self.watch(stream)
        manager.on_new_stream.append(self.watch)

    def watch(self, stream: Stream) -> None:
        self.counts[stream.id] = {}
        stream.listeners.append(self._on_frame)

    def _on_frame(self, stream: Stream, frame: PublishedFrame | None, samples: dict | None) -> None:
        if frame is None:
            self.counts.pop(stream.id, None)
            return
        counts = self.counts.setdefault(stream.id, {})
        for event in frame.events:
            if event["type"] == "fault-detected":
                channel = event.get("channel") or ""
                counts[channel] = counts.get(channel, 0) + 1


class HydrofdiCollector:
    """The hydrofdi metrics of one app, read at each scrape (see the module docstring)."""

    def __init__(self, app_state) -> None:
        self.state = app_state

    def collect(self) -> Iterator[Metric]:
        manager: StreamManager = self.state.streams
        counter: DetectionCounter = self.state.detections
        family = {
            "fault": GaugeMetricFamily("hydrofdi_stream_fault", "1 while the stream is in state fault",
                                       labels=LABELS),
            "state": GaugeMetricFamily("hydrofdi_stream_state", "1 for the stream's current state",
                                       labels=[*LABELS, "state"]),
            "samples": CounterMetricFamily("hydrofdi_stream_samples", "samples accepted", labels=LABELS),
            "dropped": CounterMetricFamily("hydrofdi_stream_dropped", "samples dropped, per reason",
                                           labels=[*LABELS, "reason"]),
            "detections": CounterMetricFamily("hydrofdi_detections", "fault-detected events since the "
                                              "server started, per residual channel", labels=[*LABELS, "channel"]),
            "statistic": GaugeMetricFamily("hydrofdi_detector_statistic", "the active detector's statistic",
                                           labels=LABELS),
            "threshold": GaugeMetricFamily("hydrofdi_detector_threshold", "the active detector's threshold",
                                           labels=LABELS),
            "lag": GaugeMetricFamily("hydrofdi_stream_lag_seconds", "wall clock minus the last sample's t "
                                     "(streams whose t is Unix time)", labels=LABELS),
            "viewers": GaugeMetricFamily("hydrofdi_stream_viewers", "WebSocket viewers", labels=LABELS),
            "diagnosis": InfoMetricFamily("hydrofdi_diagnosis", "the diagnosis of the fault episode under way",
                                          labels=LABELS),
        }
        now = time.time()
        for stream in list(manager.streams.values()):
            self._stream(family, stream, dict(counter.counts.get(stream.id, {})), now)
        yield from family.values()
        yield from self._mqtt()
        yield from self._rigs(now)
        yield from self._analyses()
        yield from self._loop_lag()

    @staticmethod
    def _stream(family: dict, stream: Stream, detections: dict[str, int], now: float) -> None:
        state = stream.state()
        labels = [stream.id, stream.source, stream.params.name]
        family["fault"].add_metric(labels, float(state["state"] == "fault"))
        for name in STATES:
            family["state"].add_metric([*labels, name], float(state["state"] == name))
        family["samples"].add_metric(labels, state["samples"])
        for reason, count in state["dropped"].items():
            family["dropped"].add_metric([*labels, reason], count)
        for channel, count in detections.items():
            family["detections"].add_metric([*labels, channel], count)
        for key in ("statistic", "threshold"):
            if state.get(key) is not None:
                family[key].add_metric(labels, state[key])
        last_t = state.get("last_t_s")
        if last_t is not None and last_t > UNIX_TIME_S:
            family["lag"].add_metric(labels, now - last_t)
        family["viewers"].add_metric(labels, len(stream.viewers))
        diagnosis = state.get("diagnosis")
        if isinstance(diagnosis, dict) and diagnosis.get("fault"):
            family["diagnosis"].add_metric(labels, {k: str(diagnosis.get(k) or "")
                                                    for k in ("fault", "sensor", "parameter")})

    def _mqtt(self) -> Iterator[Metric]:
        bridge = getattr(self.state, "mqtt", None)
        if bridge is None:
            return
        yield GaugeMetricFamily("hydrofdi_mqtt_connected", "1 while connected to the MQTT broker",
                                value=float(bridge.connected))
        yield CounterMetricFamily("hydrofdi_mqtt_subscriptions", "connections to the broker that got as far "
                                  "as subscribed: each reconnect adds one", value=bridge.subscriptions)
        for name, counts, text in (("hydrofdi_mqtt_bad_payloads", bridge.bad_payloads,
                                    "MQTT messages that could not be used, dropped"),
                                   ("hydrofdi_mqtt_resends", bridge.duplicates,
                                    "MQTT messages skipped as resends of samples already taken")):
            metric = CounterMetricFamily(name, text, labels=["stream"])
            for stream_id, count in dict(counts).items():
                metric.add_metric([stream_id], count)
            yield metric
        yield from _mqtt_losses(bridge)

    def _rigs(self, now: float) -> Iterator[Metric]:
        memory = getattr(self.state, "rig_memory", None)
        if memory is None:
            return
        health = GaugeMetricFamily("hydrofdi_rig_health", "a rig's last health estimate of the parameter, "
                                   "in its SI unit", labels=["rig", "parameter"])
        days = GaugeMetricFamily("hydrofdi_rig_forecast_days", "days until the parameter's trend reaches the "
                                 "rig's limit", labels=["rig", "parameter"])
        for rig_id, summary in list(memory.latest.items()):
            for parameter, entry in summary.items():
                if entry.get("estimate") is not None:
                    health.add_metric([rig_id, parameter], entry["estimate"])
                when = (entry.get("forecast") or {}).get("reaches_limit_at")
                if when:
                    days.add_metric([rig_id, parameter], (datetime.fromisoformat(when).timestamp() - now) / 86400)
        yield health
        yield days

    def _analyses(self) -> Iterator[Metric]:
        jobs = getattr(self.state, "jobs", None)
        if jobs is None:
            return
        by_status = dict.fromkeys(ANALYSIS_STATUSES, 0)
        for job in list(jobs.jobs.values()):  # not jobs.list(): that sizes every folder on disk
            by_status[job.status] = by_status.get(job.status, 0) + 1
        metric = GaugeMetricFamily("hydrofdi_analyses", "analyses kept, per status (queued = the queue)",
                                   labels=["status"])
        for status, count in by_status.items():
            metric.add_metric([status], count)
        yield metric

    def _loop_lag(self) -> Iterator[Metric]:
        lag: LoopLag | None = getattr(self.state, "loop_lag", None)
        if lag is None:
            return
        yield HistogramMetricFamily("hydrofdi_event_loop_lag_seconds", "how much later than asked the "
                                    f"server's event loop woke, every {PERIOD_S:g} s",
                                    buckets=lag.cumulative(), sum_value=lag.sum_s)


def install(app_state) -> None:
    """Count detections from now on and build the app's registry (call once the streams exist)."""
    app_state.detections = DetectionCounter(app_state.streams)
    registry = CollectorRegistry(auto_describe=False)
    ProcessCollector(registry=registry)
    PlatformCollector(registry=registry)
    GCCollector(registry=registry)
    registry.register(HydrofdiCollector(app_state))
    app_state.metrics = registry


@router.api_route("/metrics", methods=["GET", "HEAD"], include_in_schema=False)
def metrics(request: Request) -> Response:
    """The Prometheus text format (0.0.4) of :func:`install`'s registry (``HEAD``: the same
    status and headers, the server sends no body). A plain ``def``: it runs
    in a worker thread, not on the event loop, where one scrape at 100 streams (60-80 ms)
    held back every stream's tick and every viewer's frame (``bench_streams.py``). What it
    reads of the streams is taken whole (``list``, ``dict``) or swapped whole by the loop."""
    return Response(generate_latest(request.app.state.metrics), media_type=CONTENT_TYPE_PLAIN_0_0_4)


def _mqtt_losses(bridge: Any) -> Iterator[Metric]:  # noqa: ANN401 - the bridge (only app.py imports it)
    """Whether the broker kept the session, and the samples that never came over MQTT."""
    if bridge.session_present is not None:
        yield GaugeMetricFamily("hydrofdi_mqtt_session_present", "1 if the broker had kept this server's "
                                "session at the last connect", value=float(bridge.session_present))
    lost = CounterMetricFamily("hydrofdi_mqtt_lost_samples", "samples that never came over MQTT (a jump "
                               "in t after a reconnect)", labels=["stream"])
    span = GaugeMetricFamily("hydrofdi_mqtt_last_loss_t_seconds", "the open span of t of the latest loss: "
                             "edge=from the last t taken before, edge=to the first t after", labels=["stream", "edge"])
    for stream_id, loss in dict(bridge.losses.last_loss).items():
        lost.add_metric([stream_id], bridge.losses.lost_samples.get(stream_id, 0))
        span.add_metric([stream_id, "from"], loss.from_t_s)
        span.add_metric([stream_id, "to"], loss.to_t_s)
    yield lost
    yield span
