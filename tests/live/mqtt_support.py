"""A real Mosquitto broker on a free port, and rig samples from the simulator, for the MQTT tests."""

from __future__ import annotations

import getpass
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


def _mosquitto(name: str = "mosquitto") -> str:
    found = shutil.which(name) or next((str(p) for p in (Path("/usr/sbin") / name, Path("/usr/bin") / name)
                                        if p.exists()), None)
    if found is None:
        pytest.fail(f"{name} is not installed: scripts/test.sh installs it (apt-get install mosquitto)")
    return found


def start_broker(tmp: Path, port: int | None = None, config: Path | None = None) -> Broker:
    """``mosquitto -p PORT`` (loopback only, no config file), or ``mosquitto -c CONFIG`` whose
    listener is ``port``, once it accepts connections."""
    port = port or free_port()
    log_path = tmp / f"mosquitto-{port}.log"
    args = ["-c", str(config)] if config is not None else ["-p", str(port)]
    with open(log_path, "ab") as log:
        process = subprocess.Popen([_mosquitto(), *args, "-v"], stdout=log, stderr=subprocess.STDOUT)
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


def tls_broker_config(tmp: Path, port: int, user: str, password: str) -> tuple[Path, Path]:
    """A Mosquitto config for a TLS listener on ``port`` with one user, and the self-signed
    certificate (for ``localhost`` and 127.0.0.1) that clients must trust."""
    cert, key, users = tmp / "broker-cert.pem", tmp / "broker-key.pem", tmp / "broker-passwd"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key),
                    "-out", str(cert), "-days", "1", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1"], check=True, capture_output=True)
    subprocess.run([_mosquitto("mosquitto_passwd"), "-b", "-c", str(users), user, password], check=True,
                   capture_output=True)
    config = tmp / "mosquitto.conf"
    # user: started as root, mosquitto would become "mosquitto", who cannot read the test's folder
    config.write_text(f"user {getpass.getuser()}\nlistener {port} 127.0.0.1\ncertfile {cert}\nkeyfile {key}\n"
                      f"allow_anonymous false\npassword_file {users}\n")
    return config, cert


def persistent_broker_config(tmp: Path, port: int) -> Path:
    """The shipped ``deploy/mosquitto.conf`` (persistence on, autosave every second) with its
    listener on ``port`` (loopback) and its persistence file in ``tmp``."""
    shipped = (Path(__file__).resolve().parents[2] / "deploy" / "mosquitto.conf").read_text()
    store = tmp / "mosquitto-data"
    store.mkdir(exist_ok=True)
    lines = [f"listener {port} 127.0.0.1" if line.startswith("listener ") else
             f"persistence_location {store}/" if line.startswith("persistence_location ") else line
             for line in shipped.splitlines()]
    config = tmp / "mosquitto-persistent.conf"
    config.write_text("\n".join([f"user {getpass.getuser()}", *lines]) + "\n")
    return config


def kill_broker(broker: Broker) -> None:
    """``kill -9`` of the broker: nothing saved beyond its last autosave."""
    broker.process.kill()
    broker.process.wait()
