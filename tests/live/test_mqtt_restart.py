"""MQTT across broker restarts, with the real clients: a Mosquitto process, a real server, and rigs
on paho-mqtt and aiomqtt counting the broker's PUBACKs.

With the shipped broker config (persistence on) every sample the broker acknowledged is
processed exactly once across a clean restart, and after a ``kill -9`` everything the broker's
file kept; what it did not keep is reported with the span of ``t`` that never came, and so is a
broker without persistence.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import aiomqtt
import httpx
import paho.mqtt.client as paho
import pytest
from mqtt_support import Broker, kill_broker, persistent_broker_config, start_broker, stop_broker
from prometheus_client.parser import text_string_to_metric_families
from server_process import Server, free_port, start_server, stop_server
from waiting import wait_until

from hydrofdi.monitor.contract import DROP_REASONS

BATCH = 100  # samples a message, at 1 kHz: one message every 0.1 s is real time
RATE_HZ = 1000.0
TOPIC = "hydrofdi/rigs/{}/samples"


def _batch(k: int) -> dict[str, list[float]]:
    """The ``k``-th batch of a rig: ``t`` from ``k * 0.1`` s, a small command, a slow piston."""
    first = k * BATCH
    return {"t": [(first + i) / RATE_HZ for i in range(BATCH)], "u": [0.1] * BATCH,
            "x": [0.3 + 1e-6 * ((first + i) % 1000) for i in range(BATCH)]}


def _server(tmp: Path, broker: Broker) -> Server:
    return start_server(tmp, {"HYDROFDI_STREAMS": "", "HYDROFDI_MQTT_URL": broker.url, "HYDROFDI_FOXGLOVE_PORT": "0"})


def _state(server: Server, stream_id: str) -> dict:
    with httpx.Client(base_url=server.url) as c:
        answer = c.get(f"/api/streams/{stream_id}/state")
        return answer.json() if answer.status_code == 200 else {"samples": -1}


def _events(server: Server, stream_id: str) -> list[dict]:
    with httpx.Client(base_url=server.url) as c:
        return c.get(f"/api/streams/{stream_id}/events").json()


def _metrics(server: Server) -> dict[tuple, float]:
    with httpx.Client(base_url=server.url) as c:
        text = c.get("/metrics").text
    return {(s.name, *sorted(s.labels.items())): s.value
            for family in text_string_to_metric_families(text) for s in family.samples}


async def _publish(broker: Broker, topic: str, payloads: list[dict]) -> None:
    """Publish at QoS 1 with aiomqtt, each message once the broker acknowledged the one before."""
    async with aiomqtt.Client("127.0.0.1", broker.port) as client:
        for payload in payloads:
            await client.publish(topic, json.dumps(payload), qos=1)


class PahoRig:
    """A rig as a lab writes one: paho-mqtt, a fixed client id, clean session off, QoS 1, a
    100-sample batch every 0.1 s from a thread, held and resent by paho while the broker is away.
    ``acked`` are the batches the broker sent a PUBACK for."""

    def __init__(self, port: int, stream_id: str) -> None:
        self.client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id=f"rig-{stream_id}",
                                  clean_session=False)
        self.client.max_queued_messages_set(0)
        self.client.reconnect_delay_set(0.1, 0.5)
        self.client.on_publish = self._on_publish
        self.topic = TOPIC.format(stream_id)
        self.published: dict[int, int] = {}  # mid -> batch number
        self.acked_mids: set[int] = set()
        self.lock = threading.Lock()
        self.running = threading.Event()
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _on_publish(self, client: object, userdata: object, mid: int, reason: object, properties: object) -> None:
        with self.lock:
            self.acked_mids.add(mid)

    def _run(self) -> None:
        k, start = 0, time.monotonic()
        while self.running.is_set():
            info = self.client.publish(self.topic, json.dumps(_batch(k)), qos=1)
            with self.lock:
                self.published[info.mid] = k
            k += 1
            time.sleep(max(0.0, start + 0.1 * k - time.monotonic()))

    def start(self) -> None:
        self.running.set()
        self.thread.start()

    def stop(self) -> None:
        self.running.clear()
        self.thread.join()

    def acked(self) -> set[int]:
        with self.lock:
            return {self.published[mid] for mid in self.acked_mids if mid in self.published}

    def close(self) -> None:
        self.client.disconnect()
        self.client.loop_stop()


def _subscriptions(server: Server) -> int:
    return int(_metrics(server).get(("hydrofdi_mqtt_subscriptions_total",), 0))


def _resubscribed_after_s(server: Server, before: int) -> float:
    """Seconds from now (the broker listens again) until the server has subscribed again: more
    subscriptions than ``before`` (``connected`` alone may still be the old connection's, not yet
    seen to be gone)."""
    start = time.monotonic()
    wait_until(lambda: _subscriptions(server) > before and _metrics(server).get(("hydrofdi_mqtt_connected",)) == 1,
               "the server subscribed again", timeout_s=30, poll_s=0.01)
    return time.monotonic() - start


@pytest.fixture
def persistent(tmp_path: Path) -> Iterator[tuple[Broker, Path]]:
    port = free_port()
    config = persistent_broker_config(tmp_path, port)
    broker = start_broker(tmp_path, port, config)
    yield broker, config
    stop_broker(broker)


def test_a_5_s_broker_restart_loses_no_acknowledged_sample(tmp_path: Path, persistent: tuple[Broker, Path]) -> None:
    broker, config = persistent
    server = _server(tmp_path, broker)
    rig = PahoRig(broker.port, "press1")
    try:
        rig.start()
        wait_until(lambda: _state(server, "press1")["samples"] >= 10 * BATCH, "the stream under way", timeout_s=60)
        before = _subscriptions(server)
        stop_broker(broker)  # a clean stop: mosquitto saves its sessions
        time.sleep(5.0)
        broker = start_broker(tmp_path, broker.port, config)
        back_s = _resubscribed_after_s(server, before)
        time.sleep(2.0)
        rig.stop()
        published = len(rig.published)
        wait_until(lambda: len(rig.acked()) == published, "a PUBACK for every batch", timeout_s=30)
        wait_until(lambda: _state(server, "press1")["samples"] >= published * BATCH, "every batch processed",
                   timeout_s=30)
        time.sleep(0.5)  # a duplicate, were one coming, would be counted by now
        state, metrics, lost = _state(server, "press1"), _metrics(server), _lost_events(server, "press1")
    finally:
        rig.close()
        stop_broker(broker)
        stop_server(server)
    print(f"broker back -> server subscribed: {back_s:.3f} s; {published} batches, "
          f"{state['samples']} samples processed, resends skipped: "
          f"{metrics.get(('hydrofdi_mqtt_resends_total', ('stream', 'press1')), 0)}")
    assert published >= 80 and rig.acked() == set(range(published))
    assert state["samples"] == published * BATCH, "every acknowledged sample, once"
    assert state["dropped"] == dict.fromkeys(DROP_REASONS, 0), "no sample twice (t must increase)"
    assert not lost, "nothing lost"
    assert metrics[("hydrofdi_mqtt_session_present",)] == 1
    assert back_s < 1.0, f"subscribed again {back_s:.2f} s after the broker's return"
    assert "Traceback" not in server.log(), server.log()


def _lost_events(server: Server, stream_id: str) -> list[dict]:
    return [e for e in _events(server, stream_id) if e["type"] == "samples-lost"]


def _outage(tmp: Path, broker: Broker, server: Server, stream_id: str, restart) -> tuple[Broker, dict]:
    """Batches 0-9 processed; the server frozen (SIGSTOP) while the broker takes 10-19, waits 2.5 s
    (its autosave), takes 20-24; ``restart(broker)`` gives the broker back; the server goes on
    (SIGCONT), and 25-34 are published. Returns the broker and the stream's state once batch 34
    is in."""
    topic = TOPIC.format(stream_id)
    asyncio.run(_publish(broker, topic, [_batch(k) for k in range(10)]))
    wait_until(lambda: _state(server, stream_id)["samples"] == 10 * BATCH, "batches 0-9", timeout_s=60)
    before = _subscriptions(server)
    os.kill(server.process.pid, signal.SIGSTOP)
    try:
        asyncio.run(_publish(broker, topic, [_batch(k) for k in range(10, 20)]))  # each awaits its PUBACK
        time.sleep(2.5)  # mosquitto saves when more than autosave_interval (1 s) whole seconds passed
        asyncio.run(_publish(broker, topic, [_batch(k) for k in range(20, 25)]))
        broker = restart(broker)
    finally:
        os.kill(server.process.pid, signal.SIGCONT)
    _resubscribed_after_s(server, before)
    asyncio.run(_publish(broker, topic, [_batch(k) for k in range(25, 35)]))
    wait_until(lambda: _state(server, stream_id)["last_t_s"] == _batch(34)["t"][-1], "batch 34", timeout_s=30)
    return broker, _state(server, stream_id)


def test_after_a_kill_9_what_the_broker_kept_is_processed_and_the_rest_reported(
        tmp_path: Path, persistent: tuple[Broker, Path]) -> None:
    broker, config = persistent
    server = _server(tmp_path, broker)

    def kill_and_start(old: Broker) -> Broker:
        kill_broker(old)
        return start_broker(tmp_path, old.port, config)

    try:
        broker, state = _outage(tmp_path, broker, server, "press2", kill_and_start)
        lost, metrics = _lost_events(server, "press2"), _metrics(server)
    finally:
        stop_broker(broker)
        stop_server(server)
    print(f"after kill -9: {state['samples']} of 3500 processed, lost: {lost}")
    assert metrics[("hydrofdi_mqtt_session_present",)] == 1, "the file kept the session"
    # 10-19 were in the file (saved during the 2.5 s), and 20-24 as far as an autosave came before the kill
    _assert_the_rest_reported(state, lost, metrics, "press2", kept_at_least=19)
    assert "Traceback" not in server.log(), server.log()


def _assert_the_rest_reported(state: dict, lost: list[dict], metrics: dict, stream_id: str,
                              kept_at_least: int) -> None:
    """Batches 0 to some k >= ``kept_at_least`` and 25-34 processed once each; 25 - k - 1 batches
    between reported lost, with the span of t between k's last and 25's first (none if k is 24)."""
    assert state["dropped"] == dict.fromkeys(DROP_REASONS, 0), "no sample twice"
    kept = state["samples"] // BATCH - 10 - 1  # the last batch before 25 processed
    assert state["samples"] % BATCH == 0 and kept_at_least <= kept <= 24, state["samples"]
    reported = [(e["from_t_s"], e["to_t_s"], e["samples"]) for e in lost]
    if kept == 24:
        assert reported == []
        return
    assert reported == [(_batch(kept)["t"][-1], _batch(25)["t"][0], (24 - kept) * BATCH)]
    assert metrics[("hydrofdi_mqtt_lost_samples_total", ("stream", stream_id))] == (24 - kept) * BATCH
    assert metrics[("hydrofdi_mqtt_last_loss_t_seconds", ("edge", "from"), ("stream", stream_id))] == (
        _batch(kept)["t"][-1])
    assert metrics[("hydrofdi_mqtt_last_loss_t_seconds", ("edge", "to"), ("stream", stream_id))] == 2.5


def test_a_broker_without_persistence_is_reported_and_the_span_lost_named(tmp_path: Path) -> None:
    broker = start_broker(tmp_path)  # mosquitto -p PORT: sessions in memory only
    server = _server(tmp_path, broker)

    published: list[dict] = []  # what a subscriber to the stream's events topic hears after the restart

    def restart(old: Broker) -> Broker:
        stop_broker(old)
        new = start_broker(tmp_path, old.port)
        watcher.on_message = lambda client, userdata, message: published.append(json.loads(message.payload))
        watcher.connect("127.0.0.1", new.port)
        watcher.subscribe("hydrofdi/rigs/press3/events", qos=1)
        watcher.loop_start()
        return new

    watcher = paho.Client(paho.CallbackAPIVersion.VERSION2)
    try:
        broker, state = _outage(tmp_path, broker, server, "press3", restart)
        lost, metrics = _lost_events(server, "press3"), _metrics(server)
        wait_until(lambda: published, "the samples-lost event on MQTT")
    finally:
        watcher.loop_stop()
        stop_broker(broker)
        stop_server(server)
    assert published == lost
    print(f"without persistence: {state['samples']} of 3500 processed, lost: {lost}")
    # 10-24 were in the broker's memory only; a few of 10-19 may have reached the server's socket
    _assert_the_rest_reported(state, lost, metrics, "press3", kept_at_least=9)
    assert state["samples"] < 35 * BATCH and lost[0]["session_present"] is False
    assert metrics[("hydrofdi_mqtt_session_present",)] == 0
    assert "did not keep this server's session" in server.log() and "Traceback" not in server.log()
