"""A real Mosquitto broker on a free port, and rig samples from the simulator, for the MQTT tests."""

from __future__ import annotations

import shutil
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from server_process import free_port

from hydrofdi.model.commands import parse_command
from hydrofdi.model.faults import parse_fault
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate

SUPPLY_DROP_AT_S = 12.0


@dataclass
class Broker:
    port: int
    process: subprocess.Popen
    log_path: Path

    @property
    def url(self) -> str:
        return f"mqtt://127.0.0.1:{self.port}"

    def log(self) -> str:
        return self.log_path.read_text()


def start_broker(tmp: Path, port: int | None = None) -> Broker:
    """``mosquitto -p PORT`` (loopback only, no config file), once it accepts connections."""
    binary = shutil.which("mosquitto") or ("/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None)
    if binary is None:
        pytest.fail("mosquitto is not installed: scripts/test.sh installs it (apt-get install mosquitto)")
    port = port or free_port()
    log_path = tmp / f"mosquitto-{port}.log"
    with open(log_path, "ab") as log:
        process = subprocess.Popen([binary, "-p", str(port), "-v"], stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"mosquitto exited with {process.returncode}:\n{log_path.read_text()}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return Broker(port, process, log_path)
        except OSError:
            time.sleep(0.05)
    stop_broker(Broker(port, process, log_path))
    raise RuntimeError(f"mosquitto did not listen on {port} within 10 s:\n{log_path.read_text()}")


def stop_broker(broker: Broker) -> None:
    broker.process.terminate()
    try:
        broker.process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        broker.process.kill()
        broker.process.wait()


def supply_drop_run(duration_s: float = 16.0) -> dict[str, np.ndarray]:
    """A noisy thesis-sim run (1 kHz) whose supply pressure drops by 30 % at 12 s."""
    params = preset("thesis-sim", noise_v_m_s=0.002, noise_p_pa=2e4, encoder_resolution_m=0.066e-3)
    return simulate(params, parse_command("square:0.3:2.1577:0.4635"),
                    [parse_fault(f"supply-pressure:0.7@{SUPPLY_DROP_AT_S:g}")], duration_s, seed=4).samples()


def batches(run: dict[str, np.ndarray], size: int) -> list[dict[str, list[float]]]:
    """``run`` as the parallel-array batches a rig publishes."""
    n = len(run["t"])
    return [{k: v[lo:lo + size].tolist() for k, v in run.items()} for lo in range(0, n, size)]
