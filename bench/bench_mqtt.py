"""MQTT ingest against WebSocket ingest: samples a second one server takes in, side by side.

Run: ``python bench/bench_mqtt.py [--seconds 60] [--batch 500]``. Starts a
Mosquitto broker (``mosquitto -p PORT``) and one server (no default streams,
Foxglove off) and pushes the same simulated 1 kHz run, ``--seconds`` long, as
fast as each transport takes it, in batches of ``--batch`` samples: once to
``/ws/ingest/ws-rig`` (one ack per message; a batch refused because the
stream is behind is resent a frame tick later, as the MQTT bridge does) and once to
``hydrofdi/rigs/mqtt-rig/samples`` (QoS 1, one PUBACK per message). The time
runs from the first message to the REST state counting every sample. Prints
samples a second for each and their ratio.
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import aiomqtt
import httpx
import orjson
from websockets.asyncio.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_latency import start_server  # noqa: E402

from hydrofdi.model.commands import parse_command  # noqa: E402
from hydrofdi.model.params import preset  # noqa: E402
from hydrofdi.model.simulate import simulate  # noqa: E402


def run_batches(seconds: float, size: int) -> list[bytes]:
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    run = simulate(params, parse_command("square:0.3:2.1577:0.4635"), [], seconds, seed=1).samples()
    n = len(run["t"])
    return [orjson.dumps({k: v[lo:lo + size].tolist() for k, v in run.items()}) for lo in range(0, n, size)]


async def wait_for(url: str, stream: str, samples: int) -> None:
    async with httpx.AsyncClient(base_url=f"http://{url}") as client:
        while True:
            answer = await client.get(f"/api/streams/{stream}/state")
            if answer.status_code == 200 and answer.json()["samples"] >= samples:
                return
            await asyncio.sleep(0.01)


async def via_ws(url: str, batches: list[bytes], samples: int) -> float:
    start = time.perf_counter()
    async with connect(f"ws://{url}/ws/ingest/ws-rig", max_size=None) as ws:
        await ws.send(orjson.dumps({"type": "hello", "preset": "thesis-sim", "sample_rate_hz": 1000}).decode())
        await ws.recv()
        for batch in batches:
            while True:  # a stream that is behind refuses: wait a frame tick and resend, as the bridge does
                await ws.send(batch.decode())
                ack = orjson.loads(await ws.recv())
                if "is behind" not in ack.get("error", ""):
                    break
                await asyncio.sleep(0.04)
            assert not ack.get("error"), ack
    await wait_for(url, "ws-rig", samples)
    return time.perf_counter() - start


async def via_mqtt(port: int, url: str, batches: list[bytes], samples: int) -> float:
    start = time.perf_counter()
    async with aiomqtt.Client("127.0.0.1", port) as client:
        topic = "hydrofdi/rigs/mqtt-rig/samples"
        await client.publish(topic, orjson.dumps({"type": "hello", "preset": "thesis-sim",
                                                  "sample_rate_hz": 1000}), qos=1)
        for batch in batches:
            await client.publish(topic, batch, qos=1)
    await wait_for(url, "mqtt-rig", samples)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--batch", type=int, default=500)
    args = parser.parse_args()
    mosquitto = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    broker = subprocess.Popen([mosquitto, "-p", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    batches = run_batches(args.seconds, args.batch)
    samples = int(round(args.seconds * 1000)) + 1
    with tempfile.TemporaryDirectory() as tmp:
        server, url = start_server(Path(tmp), {"HYDROFDI_MQTT_URL": f"mqtt://127.0.0.1:{port}",
                                               "HYDROFDI_FOXGLOVE_PORT": "0"})
        try:
            while "hydrofdi_mqtt_connected 1.0" not in httpx.get(f"http://{url}/metrics").text:
                time.sleep(0.05)  # until the bridge has subscribed
            ws_s = asyncio.run(via_ws(url, batches, samples))
            mqtt_s = asyncio.run(via_mqtt(port, url, batches, samples))
        finally:
            server.terminate()
            server.wait()
            broker.terminate()
            broker.wait()
    print(f"{samples} samples (1 kHz, {args.seconds:g} s) in batches of {args.batch}:")
    print(f"  WebSocket ingest  {ws_s:6.2f} s  {samples / ws_s:9.0f} samples/s")
    print(f"  MQTT (QoS 1)      {mqtt_s:6.2f} s  {samples / mqtt_s:9.0f} samples/s")
    print(f"  MQTT / WebSocket  {ws_s / mqtt_s:6.2f} x the throughput")


if __name__ == "__main__":
    main()
