"""Foxglove live: every live stream on Foxglove's WebSocket protocol (``foxglove-sdk``).

``HYDROFDI_FOXGLOVE_PORT`` (default 8765; 0 turns it off) serves, for every
live stream ``{id}``, the channels

``/{id}/rig/sample``       the accepted samples, schema ``hydrofdi.RigSample`` of
                           the recordings (``io.sample_schema``)
``/{id}/fdi/observer``, ``/{id}/fdi/residual``, ``/{id}/fdi/thesis_sprt``,
``/{id}/fdi/detector``, ``/{id}/fdi/detection``
                           the result topics of ``results.mcap``, with the same
                           JSON Schemas (:mod:`hydrofdi.monitor.topics`); a live
                           frame's ``/fdi/residual`` has the velocity residual ``v``
``/{id}/fdi/state``        the state object of ``GET /api/streams/{id}/state``
                           plus ``t``, once a frame

JSON-encoded, one message per sample. A stream's channels are advertised when
its first frame comes (``/rig/sample`` needs the rig's fields) and removed
when the stream stops. Log times are wall-clock ns: the first sample's is
when its source handed it to the stream (``Stream.clock_base_ns``, not when
its first frame came: a cold start compiles for seconds), later ones follow
by ``t``, as in the live recordings, so Foxglove's plots and a recording of
the same stream line up, and a sample's log time is when it came. Messages
are built only for channels a client subscribed to.

Clients connect through :class:`~hydrofdi.live.foxglove_gate.FoxgloveGate` on
``HOST:PORT``: it checks a page's ``Origin`` as the main server does and serves
both the SDK's subprotocol ``foxglove.sdk.v1`` and the classic
``foxglove.websocket.v1`` (``@foxglove/ws-protocol``, older Foxglove apps,
Lichtblick) from the SDK's server, which listens on the loopback only.

In the Foxglove app: Open connection -> Foxglove WebSocket -> ``ws://HOST:8765``;
``docs/foxglove-layout.json`` holds the four Fig. 8.x plots. A port already
in use is logged as a warning and Foxglove live is off for that run: the
server starts all the same.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import foxglove
import orjson

from hydrofdi.io import SAMPLE_SCHEMA, sample_schema
from hydrofdi.live.foxglove_gate import FoxgloveGate, OriginCheck
from hydrofdi.monitor.topics import (
    DETECTION_SCHEMA,
    DETECTION_TOPIC,
    FRAME_TOPICS,
    STATE_SCHEMA,
    STATE_TOPIC,
    detection_message,
    schema_name,
    topic_columns,
    topic_schema,
)

if TYPE_CHECKING:
    from hydrofdi.live.manager import StreamManager
    from hydrofdi.live.stream import Stream
    from hydrofdi.live.frames import PublishedFrame

log = logging.getLogger("hydrofdi.foxglove")
SAMPLE_TOPIC = "/rig/sample"


@dataclass
class _Channels:
    """One stream's channels, by topic suffix (``/rig/sample``, ``/fdi/...``)."""

    base_ns: int  # log time of t = 0 s
    by_topic: dict[str, foxglove.Channel] = field(default_factory=dict)

    def log_ns(self, t_s: float) -> int:
        return self.base_ns + round(t_s * 1e9)


class FoxgloveLive:
    """The Foxglove WebSocket server of one hydrofdi server; see the module docstring."""

    def __init__(self, manager: StreamManager, host: str, port: int,
                 origin_problem: OriginCheck = lambda headers: None) -> None:
        self.manager = manager
        self.host = host
        self.port = port
        self.origin_problem = origin_problem
        self._context = foxglove.Context()
        self._server: foxglove.WebSocketServer | None = None
        self._gate: FoxgloveGate | None = None
        self._streams: dict[str, _Channels] = {}

    def start(self) -> bool:
        """Listen and serve every stream (those to come as well); False, with a warning
        in the log, when the port cannot be had."""
        try:
            self._server = foxglove.start_server(name="hydrofdi", host="127.0.0.1", port=0,
                                                 context=self._context)
            self._gate = FoxgloveGate(self.host, self.port, self._server.port, self.origin_problem)
            self._gate.start()
        except (RuntimeError, OSError) as error:
            log.warning("Foxglove live is off: cannot listen on %s:%d (%s). Free the port or set "
                        "HYDROFDI_FOXGLOVE_PORT to another one (0 turns Foxglove live off)",
                        self.host, self.port, getattr(error, "strerror", None) or error)
            self.close()
            return False
        self.port = self._gate.port
        log.info("Foxglove live on ws://%s:%d", self.host, self.port)
        for stream in self.manager.streams.values():
            self.watch(stream)
        self.manager.on_new_stream.append(self.watch)
        return True

    def close(self) -> None:
        if self.watch in self.manager.on_new_stream:
            self.manager.on_new_stream.remove(self.watch)
        for stream_id in list(self._streams):
            self._remove(stream_id)
        if self._gate is not None:
            self._gate.stop()
            self._gate = None
        if self._server is not None:
            self._server.stop()
            self._server = None

    def watch(self, stream: Stream) -> None:
        """Serve ``stream`` from its next frame on."""
        stream.listeners.append(self._on_frame)

    # ---------------------------------------------------------------- per frame
    def _on_frame(self, stream: Stream, frame: PublishedFrame | None, samples: dict | None) -> None:
        if frame is None:
            self._remove(stream.id)
            return
        if not len(frame) or samples is None:
            return
        channels = self._streams.get(stream.id)
        if channels is None:
            base_ns = stream.clock_base_ns
            if base_ns is None:  # a stream that gave no sample to accept() (none does today)
                base_ns = time.time_ns() - round(float(frame.t_s[0]) * 1e9)
            channels = self._streams[stream.id] = self._advertise(stream.id, samples, base_ns)
        self._log_samples(channels, samples)
        wanted = [topic for topic in FRAME_TOPICS if channels.by_topic[topic].has_sinks()]
        if wanted:
            message = frame.to_json()  # the viewers' dict, only for a subscriber
            for topic in wanted:
                self._log_rows(channels.by_topic[topic], channels, topic_columns(message, topic))
        detection = channels.by_topic[DETECTION_TOPIC]
        for event in frame.events if detection.has_sinks() else ():
            if event["type"] == "fault-detected":
                detection.log(orjson.dumps(detection_message(event)), log_time=channels.log_ns(event["t_s"]))
        state_channel = channels.by_topic[STATE_TOPIC]
        if state_channel.has_sinks():
            t = float(frame.t_s[-1])
            state_channel.log(orjson.dumps({"t": t, **stream.state()}), log_time=channels.log_ns(t))

    def _advertise(self, stream_id: str, samples: dict, base_ns: int) -> _Channels:
        channels = _Channels(base_ns=base_ns)
        context = self._context

        def channel(topic: str, schema: dict, name: str | None = None) -> foxglove.Channel:
            named = foxglove.Schema(name=name or schema_name(topic), encoding="jsonschema",
                                    data=orjson.dumps(schema))
            return foxglove.Channel(f"/{stream_id}{topic}", schema=named, message_encoding="json",
                                    context=context)

        channels.by_topic[SAMPLE_TOPIC] = channel(SAMPLE_TOPIC, sample_schema(samples), SAMPLE_SCHEMA)
        for topic, fields in FRAME_TOPICS.items():
            channels.by_topic[topic] = channel(topic, topic_schema(topic, ["t", *fields]))
        channels.by_topic[DETECTION_TOPIC] = channel(DETECTION_TOPIC, DETECTION_SCHEMA)
        channels.by_topic[STATE_TOPIC] = channel(STATE_TOPIC, STATE_SCHEMA)
        return channels

    def _log_samples(self, channels: _Channels, samples: dict) -> None:
        sample = channels.by_topic[SAMPLE_TOPIC]
        if sample.has_sinks():
            self._log_rows(sample, channels, {k: v.tolist() for k, v in samples.items()})

    @staticmethod
    def _log_rows(channel: foxglove.Channel, channels: _Channels, columns: dict[str, list]) -> None:
        """One message per sample of parallel ``columns`` (with ``t``), if anyone listens."""
        if not channel.has_sinks():
            return
        names = list(columns)
        for row in zip(*columns.values()):
            message = dict(zip(names, row))
            channel.log(orjson.dumps(message), log_time=channels.log_ns(message["t"]))

    def _remove(self, stream_id: str) -> None:
        channels = self._streams.pop(stream_id, None)
        for channel in channels.by_topic.values() if channels else ():
            channel.close()
