"""The live memory on a real stream manager, simulated stream, store (SQLite and PostgreSQL) and
Mosquitto: episodes and events stored as they pass, health points taken on their period and
shown by Prometheus and the retained MQTT health topic."""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path
from types import SimpleNamespace

import aiomqtt
from mqtt_support import start_broker, stop_broker
from prometheus_client import generate_latest
from server_process import write_short_scenario

from hydrofdi.api import metrics
from hydrofdi.api.app import publish_rig_health
from hydrofdi.config import Settings
from hydrofdi.live.manager import StreamManager
from hydrofdi.live.mqtt_bridge import Broker, MqttBridge
from hydrofdi.live.rig_memory import RigMemory
from hydrofdi.live.stream import Stream
from hydrofdi.rigs.health import HealthPoint
from hydrofdi.rigs.store import RigStore

TIMEOUT_S = 90.0
LEAK_M3_S_PA = 2.5e-12




class Health:
    """Health points of a stream as rigs.health would give them: here C_i, numbered by call."""

    def __init__(self) -> None:
        self.calls = 0
        self.lock = threading.Lock()

    def __call__(self, stream: Stream) -> list:
        with self.lock:
            self.calls += 1
            n = self.calls
        return [HealthPoint("C_i", "m^3/(s*Pa)", LEAK_M3_S_PA * n, LEAK_M3_S_PA * (n - 0.5), LEAK_M3_S_PA * (n + 0.5))]


async def _until(check, what: str):
    loop = asyncio.get_running_loop()
    deadline = loop.time() + TIMEOUT_S
    while True:
        value = await asyncio.to_thread(check)
        if value:
            return value
        if loop.time() > deadline:
            raise AssertionError(f"timed out waiting for {what} (last: {value!r})")
        await asyncio.sleep(0.2)


async def _retained(port: int, topic: str) -> tuple[bool, dict]:
    async with aiomqtt.Client("127.0.0.1", port) as client:
        await client.subscribe(topic, qos=1)
        async with asyncio.timeout(10):
            async for message in client.messages:
                return message.retain, json.loads(message.payload)
    raise AssertionError("no message")


def test_a_live_stream_is_remembered(database_url, tmp_path: Path):
    write_short_scenario(tmp_path)
    broker = start_broker(tmp_path)
    store = RigStore.open(database_url, None)
    health = Health()

    async def run() -> None:
        settings = Settings(data_dir=tmp_path / "data", scenario_dir=tmp_path, streams=(), monitor_processes=0)
        manager = StreamManager(settings)
        memory = RigMemory(store, manager, health_every_s=0.5, sample_health=health)
        bridge = MqttBridge(manager, Broker.from_url(broker.url), ("hydrofdi/rigs/+/samples",))
        await bridge.start()
        publish_rig_health(memory, bridge)
        state = SimpleNamespace(streams=manager, rig_memory=memory)
        metrics.install(state)
        try:
            await manager.add_simulation("short", speed=8.0)
            await _until(store.rigs, "the stream's rig in the store")
            history = await _until(lambda: [i for i in store.history("short")["items"]
                                            if i["kind"] == "episode" and i["end"] is not None],
                                   "a closed episode in the store")
            assert history[0]["diagnosis"]["fault"] == "supply-pressure" and history[0]["start"] < history[0]["end"]
            await _until(lambda: len(store.health("short").get("C_i", [])) >= 2, "two health points stored")
            assert await asyncio.to_thread(memory.flushed)
            stored = store.health("short")["C_i"]
            assert [p.estimate for _, p in stored] == [LEAK_M3_S_PA * (k + 1) for k in range(len(stored))]
            latest = memory.latest["short"]["C_i"]
            assert latest["estimate"] == stored[-1][1].estimate and latest["t"] == stored[-1][0].isoformat()
            retain, payload = await _retained(broker.port, "hydrofdi/rigs/short/health")
            assert retain and payload["C_i"]["unit"] == "m^3/(s*Pa)"
            assert payload["C_i"]["estimate"] >= stored[0][1].estimate
            scraped = generate_latest(state.metrics).decode()
            lines = [line for line in scraped.splitlines() if line.startswith("hydrofdi_rig_health{")]
            assert len(lines) == 1 and 'rig="short"' in lines[0] and 'parameter="C_i"' in lines[0]
            assert float(lines[0].rsplit(" ", 1)[1]) >= stored[-1][1].estimate
            events = {i["type"] for i in store.history("short")["items"] if i["kind"] == "event"}
            assert {"fault-detected", "fault-cleared"} <= events
            assert store.rigs()[0]["state"] in ("normal", "fault")
        finally:
            await bridge.close()
            await manager.close()
            memory.close()
        assert store.rigs()[0]["state"] is None  # the stream ended: no live state

    try:
        asyncio.run(run())
    finally:
        store.close()
        stop_broker(broker)
