"""The MQTT bridge: rigs on a broker in, fault states and events out (``HYDROFDI_MQTT_URL``).

In: the server subscribes (QoS 1) to ``HYDROFDI_MQTT_TOPICS`` (default
``hydrofdi/rigs/+/samples``). A rig's first message starts its stream, whose
source is :class:`~hydrofdi.live.sources.mqtt.MqttSource` (the stream id is
the topic level after ``rigs/``); the payloads are exactly the WebSocket
ingest's (one sample, a batch of parallel arrays, or a
``{"type": "hello", "preset", "sample_rate_hz"}``), read by the same two
functions (:func:`~hydrofdi.live.sources.ingest.decode_payload`,
:func:`~hydrofdi.live.sources.ingest.hello_problem`). A payload that cannot
be used (not JSON, a bad hello, nested lists, a topic without a rig id, a
stream of another source) is counted in :attr:`MqttBridge.bad_payloads` and
dropped; samples that break the contract are counted by the stream as on the
WebSocket. Nothing stops the subscription.

Out, for every live stream of this server: ``hydrofdi/rigs/{id}/state``
(retained, QoS 1) the state object of ``GET /api/streams/{id}/state``, at once
when its ``state``, ``since_t_s``, ``detector``, ``channel``, ``error`` or
diagnosed fault (``diagnosis.fault``) changes, and at least once a second;
``hydrofdi/rigs/{id}/events`` (QoS 1) each ``fault-detected``, ``fault-cleared``,
``operating-change`` and ``samples-lost`` event as ``GET /api/streams/{id}/events`` lists it
(with ``diagnosis``); ``hydrofdi/rigs/{id}/health`` (retained, QoS 1) the rig's last health
estimates with their trend and forecast, once a minute (:meth:`MqttBridge.publish_health`).

The connection runs in the server's event loop (aiomqtt, on paho-mqtt) and
comes back after the broker went away: every 0.1 s, 0.2 s, then 0.25 s
while the broker's host refuses the connection (a broker restarting: the
server is subscribed again well within a second of its return), growing to
30 s only while the host does not answer at all.

No sample the broker acknowledged to a rig is lost or processed twice, with a
broker that keeps sessions (persistence on). The session is persistent (a
fixed client id, clean session off, QoS 1), so the broker keeps what the rigs
published while the server was away. A message is acknowledged (PUBACK) only
once its stream took it, so the broker resends what was under way when the
connection broke. A message whose samples all lie at or before the latest
``t`` of the messages its stream took is such a resend: it is skipped and counted in
:attr:`MqttBridge.duplicates`, never processed twice (``t`` must increase
anyway). What the broker did not keep (persistence off, or a ``kill -9``
after its last save) is reported: the CONNACK's session-present flag says
whether it kept the session (:attr:`MqttBridge.session_present`, a warning in
the log when it did not), and a batch that jumps in ``t`` in the minute
after a connect makes a ``samples-lost`` event naming the span of ``t``
that never came (:mod:`~hydrofdi.live.mqtt_losses`), in the
stream's events, on ``.../events`` and counted for ``/metrics``. While the
broker is away, events wait (the last :data:`MAX_QUEUED_EVENTS`) and each
stream's latest state replaces the older.

The bridge works on any :class:`StreamRegistry`, the few things it needs of
the set of live streams (:class:`~hydrofdi.live.manager.StreamManager` has
them); only the server's start imports this module, and only this module
imports aiomqtt. In the server's event loop::

    bridge = MqttBridge(streams, Broker.from_url(url, username, password), topics)
    await bridge.start()   # publishes the streams' states, connects, subscribes
    ...                    # .connected, .session_present, .bad_payloads, .duplicates, .losses: metrics
    await bridge.close()   # before the streams close
"""

from __future__ import annotations

import asyncio
import hashlib
import logging
import math
import socket
import ssl
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable
from urllib.parse import unquote, urlsplit

import aiomqtt
import orjson

from hydrofdi.errors import HydroFDIError, ParameterError
from hydrofdi.live.mqtt_losses import EVENT_TYPE as SAMPLES_LOST
from hydrofdi.live.mqtt_losses import LossTracker
from hydrofdi.live.sources.ingest import check_same, decode_payload, hello_problem
from hydrofdi.live.sources.mqtt import MqttSource, stream_id_of
from hydrofdi.live.sources.pacing import TICK_S

if TYPE_CHECKING:
    from hydrofdi.live.frames import PublishedFrame
    from hydrofdi.live.sources.base import Source
    from hydrofdi.live.stream import Stream

log = logging.getLogger("hydrofdi.mqtt")
DEFAULT_PORTS = {"mqtt": 1883, "mqtts": 8883}
OUT_PREFIX = "hydrofdi/rigs"
STATE_PERIOD_S = 1.0  # every stream's state is published at least this often
BACKOFF_MIN_S = 0.1  # the first wait after a lost connection
REFUSED_BACKOFF_MAX_S = 0.25  # the longest wait while the broker's host refuses (the broker restarts)
BACKOFF_MAX_S = 30.0  # the longest wait while the host does not answer
MAX_QUEUED_EVENTS = 10_000
BEHIND_WAIT_S = 30.0  # a stream refusing a batch for being behind is retried this long (unacknowledged)
EVENT_TYPES = ("fault-detected", "fault-cleared", "operating-change", SAMPLES_LOST)
NO_RIG = "?"  # bad_payloads key of messages whose topic names no rig
URL_RULE = "mqtt://[user:password@]host[:port] or mqtts://... for TLS"


@runtime_checkable
class StreamRegistry(Protocol):
    """What the bridge needs of the set of live streams: look a stream up, start one from a
    source, remove one, and hear of each new one. Of a stream it reads ``state()``, hands it
    batches (``accept``), and listens to its frames (``listeners``)."""

    @property
    def streams(self) -> Mapping[str, Stream]:
        """The live streams by id."""
        ...

    @property
    def sources(self) -> Mapping[str, object]:
        """The source of each stream, by stream id."""
        ...

    @property
    def on_new_stream(self) -> list[Callable[[Stream], None]]:
        """Called with every stream as it starts."""
        ...

    async def add(self, source: Source) -> Stream:
        """Open ``source``, start its stream and return it."""
        ...

    async def remove(self, stream_id: str) -> None:
        """Stop the stream ``stream_id`` and forget it."""
        ...


@dataclass(frozen=True)
class Broker:
    """Where the broker is and how to log in (``password`` is never logged)."""

    host: str
    port: int
    tls: bool = False
    username: str | None = None
    password: str | None = None

    @classmethod
    def from_url(cls, url: str, username: str | None = None, password: str | None = None) -> Broker:
        """``mqtt://host:1883``, ``mqtts://user:pass@host``; ``username``/``password`` for those
        not in the URL (ParameterError saying the form otherwise)."""
        try:
            parts = urlsplit(url.strip())
            port = parts.port
        except ValueError:
            raise ParameterError("HYDROFDI_MQTT_URL", url, URL_RULE) from None
        if parts.scheme not in DEFAULT_PORTS or not parts.hostname:
            raise ParameterError("HYDROFDI_MQTT_URL", url, URL_RULE)
        user = unquote(parts.username) if parts.username else username
        secret = unquote(parts.password) if parts.password else password
        return cls(parts.hostname, port or DEFAULT_PORTS[parts.scheme], parts.scheme == "mqtts", user, secret)

    def __str__(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://{self.host}:{self.port}"


class _AckingClient(aiomqtt.Client):
    """aiomqtt's client that acknowledges a QoS 1 message only when told (:meth:`ack`) and
    keeps the CONNACK's session-present flag. aiomqtt 2 has neither; the paho-mqtt client under
    it has both (``manual_ack_set``, ``ack``, ``ConnectFlags.session_present``)."""

    session_present = False

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._client.manual_ack_set(True)

    def _on_connect(self, client: object, userdata: object, flags: object, reason_code: object,
                    properties: object = None) -> None:
        self.session_present = bool(getattr(flags, "session_present", False))
        super()._on_connect(client, userdata, flags, reason_code, properties)  # type: ignore[arg-type]

    def ack(self, message: aiomqtt.Message) -> None:
        """The PUBACK of ``message``: the broker forgets it (nothing for QoS 0)."""
        if message.qos:
            self._client.ack(message.mid, message.qos)


def _times(batch: dict) -> list[float]:
    """The finite numbers among the ``t`` of a sample or a batch."""
    t = batch.get("t")
    values = t if isinstance(t, list) else [t]
    return [float(x) for x in values
            if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)]


def redelivered(batch: dict, last_t: float | None) -> bool:
    """Whether every ``t`` of ``batch`` lies at or before ``last_t`` (a resend after a reconnect)."""
    numbers = _times(batch)
    return last_t is not None and bool(numbers) and max(numbers) <= last_t


class MqttBridge:
    """The broker connection of one server: see the module docstring."""

    def __init__(self, registry: StreamRegistry, broker: Broker, topics: tuple[str, ...],
                 identifier: str | None = None) -> None:
        self.registry = registry
        self.broker = broker
        self.topics = topics
        digest = hashlib.sha1(",".join(sorted(topics)).encode()).hexdigest()[:8]
        self.identifier = identifier or f"hydrofdi-{socket.gethostname()}-{digest}"
        self.connected = False
        self.subscriptions = 0  # connections that got as far as subscribed (a reconnect adds one)
        self.session_present: bool | None = None  # whether the broker had kept the session, last connect
        self.losses = LossTracker()
        self.bad_payloads: dict[str, int] = {}
        self.duplicates: dict[str, int] = {}
        self._seen_t: dict[str, float] = {}  # stream id -> the latest t of the batches its stream took
        self._hellos: dict[str, tuple[object, object]] = {}  # stream id -> (preset, rate) its rig said
        self._events: deque[tuple[str, bytes]] = deque(maxlen=MAX_QUEUED_EVENTS)
        self._states: dict[str, bytes] = {}  # stream id -> its latest state, to publish
        self._said: dict[str, tuple] = {}  # stream id -> the state keys last published
        self._healths: dict[str, bytes] = {}  # rig id -> its latest health summary, to publish (retained)
        self._wake = asyncio.Event()
        self._tasks: list[asyncio.Task] = []

    async def start(self) -> None:
        """Publish the states of every stream (those to come as well) and connect."""
        for stream in self.registry.streams.values():
            self.watch(stream)
        self.registry.on_new_stream.append(self.watch)
        self._tasks = [asyncio.create_task(self._connect(), name="mqtt connection"),
                       asyncio.create_task(self._every_second(), name="mqtt states")]

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self.watch in self.registry.on_new_stream:
            self.registry.on_new_stream.remove(self.watch)

    # ---------------------------------------------------------------- in
    async def handle(self, topic: str, payload: bytes) -> None:
        """One message from the broker: into its stream, or counted as bad."""
        stream_id = stream_id_of(topic)
        try:
            problem = await self._handle(stream_id, topic, payload) if stream_id else (
                f"the topic {topic!r} names no rig: publish to .../rigs/<stream id>/...")
        except HydroFDIError as error:
            problem = str(error)
        except Exception as error:  # noqa: BLE001 - a bad message must never end the subscription
            log.error("MQTT: a message on %s could not be handled", topic, exc_info=error)
            problem = f"{type(error).__name__}: {error}"
        if problem:
            key = stream_id or NO_RIG
            count = self.bad_payloads[key] = self.bad_payloads.get(key, 0) + 1
            if count & (count - 1) == 0:  # the 1st, 2nd, 4th, 8th ... of a rig: logs stay readable
                log.warning("MQTT: message on %s dropped (%d so far from this rig): %s", topic, count, problem)

    async def _handle(self, stream_id: str, topic: str, payload: bytes) -> str | None:
        """Why the message was dropped, or None."""
        data = decode_payload(payload)
        if isinstance(data, str):
            return data
        if data.get("type") == "hello":
            problem = hello_problem(data)
            if problem:
                return problem
            hello = (data.get("preset"), data.get("sample_rate_hz"))
            await self._stream(stream_id, topic, hello)  # ParameterError for a preset or rate not allowed
            self._hellos[stream_id] = hello
            return None
        stream = await self._stream(stream_id, topic)
        last_t = self._seen_t.get(stream_id)
        if redelivered(data, last_t):
            self.duplicates[stream_id] = self.duplicates.get(stream_id, 0) + 1
            return None
        loss = self.losses.check(stream_id, data, last_t, stream.params.sample_rate_hz)
        if loss is not None:
            event = loss.event()
            log.warning("MQTT: stream %s: %s", stream_id, event["detail"])
            stream.add_event(event)
            self._events.append((f"{OUT_PREFIX}/{stream_id}/events", orjson.dumps(event)))
            self._wake.set()
        outcome = await stream.accept(data)
        waited = 0.0
        while outcome.error and "is behind" in outcome.error and waited < BEHIND_WAIT_S:
            await asyncio.sleep(TICK_S)  # the stream catches up; the broker holds the rest meanwhile
            waited += TICK_S
            outcome = await stream.accept(data)
        taken = max([last_t if last_t is not None else -math.inf, *_times(data)])
        if outcome.error is None and taken > -math.inf:
            self._seen_t[stream_id] = taken
        return outcome.error

    async def _stream(self, stream_id: str, topic: str, hello: tuple[object, object] | None = None) -> Stream:
        """The MQTT stream ``stream_id``, started (again, if stopped) with its rig's ``hello``
        (the last good one when None); ParameterError if the hello disagrees with the stream."""
        registry = self.registry
        preset_name, rate = hello or self._hellos.get(stream_id, (None, None))
        stream = registry.streams.get(stream_id)
        source = registry.sources.get(stream_id)
        if stream is not None and stream.stopped and isinstance(source, MqttSource):
            await registry.remove(stream_id)
            stream = None
        if stream is None:
            self._seen_t.pop(stream_id, None)
            return await registry.add(MqttSource(stream_id, topic, preset_name, rate))
        if not isinstance(source, MqttSource):
            raise ParameterError("stream", stream_id, f"an MQTT stream (this one is {stream.source})")
        check_same(stream.params, preset_name, rate)
        return stream

    # ---------------------------------------------------------------- out
    def watch(self, stream: Stream) -> None:
        """Publish ``stream``'s states and events from now on."""
        stream.listeners.append(self._on_frame)
        self._queue_state(stream)

    def _on_frame(self, stream: Stream, frame: PublishedFrame | None, samples: dict | None) -> None:
        if frame is None:  # the stream is gone: its retained state says so
            self._queue_state(stream, {**stream.state(), "state": "stopped",
                                       "error": stream.error or "the stream was removed from this server"})
            return
        for event in frame.events:
            if event["type"] in EVENT_TYPES:
                self._events.append((f"{OUT_PREFIX}/{stream.id}/events", orjson.dumps(event)))
                self._wake.set()
        state = stream.state()
        if _said(state) != self._said.get(stream.id):
            self._queue_state(stream, state)

    def _queue_state(self, stream: Stream, state: dict | None = None) -> None:
        state = stream.state() if state is None else state
        self._said[stream.id] = _said(state)
        self._states[stream.id] = orjson.dumps(state)
        self._wake.set()

    def publish_health(self, rig_id: str, payload: bytes) -> None:
        """Publish ``payload`` retained on ``hydrofdi/rigs/{rig_id}/health`` (on the event loop)."""
        self._healths[rig_id] = payload
        self._wake.set()

    async def _every_second(self) -> None:
        while True:
            await asyncio.sleep(STATE_PERIOD_S)
            for stream in list(self.registry.streams.values()):
                self._queue_state(stream)

    async def _send(self, client: aiomqtt.Client) -> None:
        """Publish queued events, then the latest states, as they come."""
        while True:
            await self._wake.wait()
            self._wake.clear()
            while self._events:
                topic, payload = self._events[0]
                await client.publish(topic, payload, qos=1)
                self._events.popleft()
            while self._states:
                stream_id, payload = next(iter(self._states.items()))
                await client.publish(f"{OUT_PREFIX}/{stream_id}/state", payload, qos=1, retain=True)
                if self._states.get(stream_id) is payload:
                    del self._states[stream_id]
            while self._healths:  # rig health (rig_memory), retained
                rig_id, payload = next(iter(self._healths.items()))
                await client.publish(f"{OUT_PREFIX}/{rig_id}/health", payload, qos=1, retain=True)
                if self._healths.get(rig_id) is payload:
                    del self._healths[rig_id]

    # ---------------------------------------------------------------- connection
    async def _connect(self) -> None:
        """Connect, subscribe, receive and send; after a loss, again with growing waits (module
        docstring). A message is acknowledged once handled, never before."""
        delay, tries = BACKOFF_MIN_S, 0
        while True:
            refused = False
            try:
                async with _AckingClient(
                        self.broker.host, self.broker.port, username=self.broker.username,
                        password=self.broker.password, identifier=self.identifier, clean_session=False,
                        tls_context=ssl.create_default_context() if self.broker.tls else None) as client:
                    await self._subscribe(client)
                    delay, tries = BACKOFF_MIN_S, 0
                    sender = asyncio.create_task(self._send(client))
                    self._wake.set()
                    try:
                        async for message in client.messages:
                            await self.handle(str(message.topic), bytes(message.payload))
                            client.ack(message)
                    finally:
                        sender.cancel()
                        await asyncio.gather(sender, return_exceptions=True)
            except aiomqtt.MqttError as error:
                refused = isinstance(error.__context__, ConnectionRefusedError)  # aiomqtt raises "from None"
                tries += 1
                if tries & (tries - 1) == 0:  # the 1st, 2nd, 4th ... try: the log stays readable
                    log.warning("MQTT: no connection to %s (%s); trying again in %g s (try %d)",
                                self.broker, error, delay, tries)
            finally:
                self.connected = False
            await asyncio.sleep(delay)
            delay = min(2 * delay, REFUSED_BACKOFF_MAX_S if refused else BACKOFF_MAX_S)

    async def _subscribe(self, client: _AckingClient) -> None:
        """Subscribe (QoS 1) and say whether the broker kept the session (CONNACK's flag)."""
        present, before = client.session_present, self.session_present
        for topic in self.topics:
            await client.subscribe(topic, qos=1)
        self.session_present, self.connected = present, True
        self.subscriptions += 1
        self.losses.reconnected(present)
        kept = ("the broker kept this server's session: what the rigs published meanwhile comes now"
                if present else "a new session")
        log.info("MQTT: connected to %s as %s, subscribed to %s; %s", self.broker, self.identifier,
                 ", ".join(self.topics), kept)
        if before is not None and not present:
            log.warning("MQTT: the broker %s did not keep this server's session across the reconnect "
                        "(it runs without persistence, or the session expired): what the rigs published "
                        "while the server was away is lost, and each stream's next batch reports the span "
                        "of t lost (event samples-lost). Run the broker with persistence on "
                        "(deploy/mosquitto.conf).", self.broker)


def _said(state: dict) -> tuple:
    """What of a state is published at once when it changes: the fault state, detector, channel,
    error and the diagnosed fault (counters, statistics and the diagnosis's estimate wait for the
    second: they change with every frame)."""
    diagnosis = state.get("diagnosis")
    fault = diagnosis.get("fault") if isinstance(diagnosis, dict) else None
    return (*(orjson.dumps(state.get(k)) for k in ("state", "since_t_s", "detector", "channel", "error")), fault)
