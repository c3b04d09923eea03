"""MQTT across a broker restart: samples the broker acknowledged against samples the stream took.

Run: ``python bench/bench_mqtt_restart.py [--runs 3] [--down-s 5] [--no-persistence]``. Starts
Mosquitto with the shipped ``deploy/mosquitto.conf`` (persistence on; ``--no-persistence``:
``mosquitto -p PORT``) and one server, and a rig on paho-mqtt (a fixed client id, clean
session off, QoS 1, unacknowledged messages held and resent) publishing a 100-sample batch every
0.1 s. Each run stops the broker (SIGTERM) for ``--down-s`` and starts it again. Prints, per run,
the samples acknowledged (PUBACKs), taken by the stream, resends skipped, reported lost
(``samples-lost``) and how long after the broker listened the server was subscribed again.
"""

from __future__ import annotations

import argparse
import getpass
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import paho.mqtt.client as paho

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_latency import start_server, stop_server  # noqa: E402

BATCH, RATE_HZ = 100, 1000.0
DEPLOY_CONFIG = Path(__file__).resolve().parents[1] / "deploy" / "mosquitto.conf"


def broker_args(folder: Path, port: int, persistence: bool) -> list[str]:
    if not persistence:
        return ["-p", str(port)]
    lines = [f"listener {port} 127.0.0.1" if line.startswith("listener ") else
             f"persistence_location {folder}/" if line.startswith("persistence_location ") else line
             for line in DEPLOY_CONFIG.read_text().splitlines()]
    config = folder / "mosquitto.conf"
    config.write_text("\n".join([f"user {getpass.getuser()}", *lines]) + "\n")
    return ["-c", str(config)]


def start_broker(args: list[str], port: int) -> subprocess.Popen:
    process = subprocess.Popen([shutil.which("mosquitto") or "/usr/sbin/mosquitto", *args],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return process
        except OSError:
            time.sleep(0.01)


class Rig:
    """paho-mqtt at QoS 1, a batch every 0.1 s from a thread; ``acked`` counts PUBACKs."""

    def __init__(self, port: int) -> None:
        self.client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id="bench-rig", clean_session=False)
        self.client.max_queued_messages_set(0)
        self.client.reconnect_delay_set(0.1, 0.5)
        self.client.on_publish = lambda *_: self._ack()
        self.acked = self.published = 0
        self.lock, self.running = threading.Lock(), threading.Event()
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()
        self.running.set()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _ack(self) -> None:
        with self.lock:
            self.acked += 1

    def _run(self) -> None:
        start = time.monotonic()
        while self.running.is_set():
            first = self.published * BATCH
            t = [(first + i) / RATE_HZ for i in range(BATCH)]
            self.client.publish("hydrofdi/rigs/bench/samples", json.dumps(
                {"t": t, "u": [0.1] * BATCH, "x": [0.3] * BATCH}), qos=1)
            self.published += 1
            time.sleep(max(0.0, start + 0.1 * self.published - time.monotonic()))

    def stop(self) -> None:
        self.running.clear()
        self.thread.join()
        deadline = time.monotonic() + 30
        while self.acked < self.published and time.monotonic() < deadline:
            time.sleep(0.05)
        self.client.disconnect()
        self.client.loop_stop()


def scrape(url: str) -> dict[str, float]:
    found = {}
    for line in httpx.get(f"http://{url}/metrics").text.splitlines():
        if line.startswith("hydrofdi_mqtt_") and not line.startswith("#"):
            name, value = line.rsplit(" ", 1)
            found[name] = float(value)
    return found


def run_once(folder: Path, down_s: float, persistence: bool) -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = broker_args(folder, port, persistence)
    broker = start_broker(args, port)
    server, url = start_server(folder, {"HYDROFDI_MQTT_URL": f"mqtt://127.0.0.1:{port}", "HYDROFDI_FOXGLOVE_PORT": "0"})
    try:
        while scrape(url).get("hydrofdi_mqtt_connected") != 1:
            time.sleep(0.05)
        rig = Rig(port)
        time.sleep(3.0)
        broker.terminate()
        broker.wait()
        time.sleep(down_s)
        broker = start_broker(args, port)
        listening = time.monotonic()
        while scrape(url).get("hydrofdi_mqtt_connected") != 1:
            time.sleep(0.005)
        back_s = time.monotonic() - listening
        time.sleep(3.0)
        rig.stop()
        time.sleep(2.0)  # what the broker holds reaches the stream
        state = httpx.get(f"http://{url}/api/streams/bench/state").json()
        metrics = scrape(url)
    finally:
        stop_server(server)
        broker.terminate()
        broker.wait()
    resends = metrics.get('hydrofdi_mqtt_resends_total{stream="bench"}', 0)
    lost = metrics.get('hydrofdi_mqtt_lost_samples_total{stream="bench"}', 0)
    return (f"acknowledged {rig.acked * BATCH:6d}  taken {state['samples']:6d}  dropped "
            f"{sum(state['dropped'].values()):3d}  resends skipped {resends:3.0f}  reported lost {lost:5.0f}  "
            f"subscribed again {back_s:.3f} s after the broker listened")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--down-s", type=float, default=5.0)
    parser.add_argument("--no-persistence", action="store_true")
    args = parser.parse_args()
    print(f"broker stopped {args.down_s:g} s, persistence {'off' if args.no_persistence else 'on'}:")
    for run in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            print(f"  run {run + 1}: {run_once(Path(tmp), args.down_s, not args.no_persistence)}", flush=True)


if __name__ == "__main__":
    main()
