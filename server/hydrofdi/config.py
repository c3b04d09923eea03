"""Server settings, read from environment variables (and an optional TOML file).

==============================  ========================================================
variable                        meaning (default)
==============================  ========================================================
``HYDROFDI_DATA_DIR``           folder for uploads, analyses and live recordings
                                (``./data``; created when needed)
``HYDROFDI_MAX_UPLOAD_MB``      largest accepted upload, MiB (``512``); a larger
                                ``POST /api/analyses`` is answered 413
``HYDROFDI_STREAMS``            live streams started with the server, a comma list
                                (``sim:demo``; empty = none):
                                ``sim:SCENARIO[@SPEED]`` a simulated scenario, looped,
                                paced by the wall clock (``@10`` = ten times real time);
                                ``replay:FILE.mcap[@SPEED]`` a recording, looped;
                                ``replay-once:FILE.mcap[@SPEED]`` played once;
                                ``SPEED`` at most 100 (:data:`MAX_SPEED`)
``HYDROFDI_RECORD``             ``1`` records every live stream to MCAP in
                                ``DATA_DIR/live/`` (64 KiB chunks: a crash loses
                                about a second); ``0`` does not (``0``)
``HYDROFDI_INGEST_TOKEN``       when set, ``/ws/ingest/{id}`` needs ``?token=...``
                                equal to it (or the API token)
``HYDROFDI_API_TOKEN``          when set, every write (POST, PUT, DELETE, the upload)
                                needs ``Authorization: Bearer ...`` and the ingest
                                socket ``?token=...`` (or the header); unset: none
``HYDROFDI_ALLOWED_ORIGINS``    browser origins besides the server's own that may
                                open its WebSockets and write (comma list, e.g.
                                ``https://dash.example.com``; ``*`` for any)
``HYDROFDI_ALLOW_OPEN``         ``1`` lets the server listen on a non-loopback address
                                without an API token (``0``: it refuses to start)
``HYDROFDI_MAX_STREAMS``        most live streams at once (``200``); more is answered 429
``HYDROFDI_MAX_SIM_LOAD``       most samples a second of all simulated and replayed
                                streams together, speed x sample rate summed
                                (``50000``, about what 2 cores keep up with); more: 429
``HYDROFDI_INGEST_IDLE_S``      an ingest stream without samples this long is
                                removed, s (``300``)
``HYDROFDI_ANALYSES_MAX_GB``    disk kept for analyses, GiB (``10``); over it the
                                oldest finished analyses are deleted
``HYDROFDI_WEB_DIR``            the browser page served at ``/`` (the repo's ``web/``)
``HYDROFDI_MQTT_URL``           an MQTT broker to take rig samples from and publish
                                states and events to: ``mqtt://host[:1883]``,
                                ``mqtts://host[:8883]`` for TLS, ``user:pass@`` allowed
                                (unset: no MQTT)
``HYDROFDI_MQTT_USERNAME``      the broker's user and password, when not in the URL
``HYDROFDI_MQTT_PASSWORD``
``HYDROFDI_MQTT_TOPICS``        topic filters to subscribe to, comma list
                                (``hydrofdi/rigs/+/samples``); the stream id is the
                                topic level after ``rigs/``
``HYDROFDI_FOXGLOVE_PORT``      port of the Foxglove WebSocket server (``8765``; ``0``
                                turns it off; a port in use is logged and skipped)
``HYDROFDI_FOXGLOVE_HOST``      address it listens on (``127.0.0.1``; ``0.0.0.0`` in the
                                container); it only sends, like the viewer sockets
``HYDROFDI_MONITOR_PROCESSES``  processes of their own for the monitors of the
                                streams beyond ``HYDROFDI_STREAMS_IN_SERVER``
                                (``auto``: one per core, none on one core; ``0``:
                                every monitor in the server process)
``HYDROFDI_STREAMS_IN_SERVER``  streams whose monitors run in the server process
                                before the monitor processes take the next (``2``)
``HYDROFDI_RIGS_IN_SERVER``     rigs' own streams (ingest, MQTT) whose monitors run
                                in the server whenever they start (``8``; no round
                                trip to a busy monitor process)
``HYDROFDI_CONFIG``             a TOML file with the same settings in lower case
                                without the prefix (``data_dir = "/data"``,
                                ``streams = ["sim:demo"]``, ``record = true``, ...);
                                environment variables override it
==============================  ========================================================

Scenario files come from ``HYDROFDI_SCENARIO_DIR`` (see
:func:`hydrofdi.model.scenarios.scenario_dir`).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from hydrofdi.errors import ParameterError, SpecError

STREAM_KINDS = ("sim", "replay", "replay-once")
MAX_SPEED = 100.0  # x real time, for simulated and replayed streams (the total is HYDROFDI_MAX_SIM_LOAD)
_KEYS = ("data_dir", "max_upload_mb", "streams", "record", "ingest_token", "web_dir", "api_token",
         "allowed_origins", "allow_open", "max_streams", "max_sim_load", "ingest_idle_s", "analyses_max_gb",
         "mqtt_url", "mqtt_username", "mqtt_password", "mqtt_topics", "foxglove_port", "foxglove_host",
         "monitor_processes", "streams_in_server", "rigs_in_server")
DEFAULT_MQTT_TOPICS = ("hydrofdi/rigs/+/samples",)
DEFAULT_FOXGLOVE_PORT = 8765


def auto_monitor_processes() -> int:
    """One monitor process per core, none on a single core (it would only add round trips)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores if cores > 1 else 0


@dataclass(frozen=True)
class StreamSpec:
    """One live stream to start: ``kind`` (sim, replay, replay-once), ``target``
    (scenario name or file path), ``speed`` (× real time)."""

    kind: str
    target: str
    speed: float = 1.0

    @property
    def loop(self) -> bool:
        return self.kind != "replay-once"


def parse_stream(text: str) -> StreamSpec:
    """``sim:demo``, ``sim:fig8.8a@5``, ``replay:run.mcap@10``, ``replay-once:run.mcap``."""
    kind, sep, rest = text.strip().partition(":")
    if not sep or kind not in STREAM_KINDS or not rest:
        raise SpecError("stream", text, "KIND:TARGET[@SPEED] with KIND one of "
                        f"{', '.join(STREAM_KINDS)}, e.g. sim:demo or replay:run.mcap@10")
    target, speed = rest, 1.0
    head, at, tail = rest.rpartition("@")
    if at:
        try:
            speed = float(tail)
        except ValueError:
            raise SpecError("stream", text, "a speed after @ (a number, e.g. @10)") from None
        target = head
    if not (math.isfinite(speed) and 0 < speed <= MAX_SPEED):
        raise SpecError("stream", text, f"a speed > 0 and <= {MAX_SPEED:g} (1 = real time)")
    return StreamSpec(kind, target, speed)


def parse_streams(value: str | list[str]) -> tuple[StreamSpec, ...]:
    """A comma list (or a TOML list) of stream specs; empty gives none."""
    items = value.split(",") if isinstance(value, str) else list(value)
    return tuple(parse_stream(item) for item in items if item.strip())


def default_web_dir() -> Path:
    """The repo's ``web/`` folder (found relative to the package, like ``scenario_dir``)."""
    return Path(__file__).resolve().parents[2] / "web"


@dataclass(frozen=True)
class Settings:
    """What the server needs to know; see the module docstring for each value."""

    data_dir: Path = Path("data")
    max_upload_bytes: int = 512 * 1024 * 1024
    streams: tuple[StreamSpec, ...] = (StreamSpec("sim", "demo"),)
    record: bool = False
    ingest_token: str | None = None
    web_dir: Path = field(default_factory=default_web_dir)
    api_token: str | None = None
    allowed_origins: tuple[str, ...] = ()
    allow_open: bool = False
    max_streams: int = 200
    max_sim_load: float = 50_000.0  # samples/s, speed x rate summed over simulated and replayed streams
    ingest_idle_s: float = 300.0
    analyses_max_bytes: int = 10 * 1024**3
    mqtt_url: str | None = None
    mqtt_username: str | None = None
    mqtt_password: str | None = None
    mqtt_topics: tuple[str, ...] = DEFAULT_MQTT_TOPICS
    foxglove_port: int = DEFAULT_FOXGLOVE_PORT  # 0: no Foxglove server
    foxglove_host: str = "127.0.0.1"
    monitor_processes: int = field(default_factory=auto_monitor_processes)
    streams_in_server: int = 2
    rigs_in_server: int = 8

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Settings:
        """Settings from ``HYDROFDI_*`` variables over ``HYDROFDI_CONFIG`` over defaults."""
        env = os.environ if environ is None else environ
        values: dict[str, object] = {}
        if env.get("HYDROFDI_CONFIG"):
            values.update(_read_toml(Path(env["HYDROFDI_CONFIG"])))
        for key in _KEYS:
            name = f"HYDROFDI_{key.upper()}"
            if name in env:
                values[key] = env[name]
        return cls._from_values(values)

    @classmethod
    def _from_values(cls, values: Mapping[str, object]) -> Settings:
        out: dict[str, object] = {}
        if "data_dir" in values:
            out["data_dir"] = Path(str(values["data_dir"]))
        if "max_upload_mb" in values:
            out["max_upload_bytes"] = _upload_bytes(values["max_upload_mb"])
        if "streams" in values:
            out["streams"] = parse_streams(values["streams"])  # type: ignore[arg-type]
        if "record" in values:
            out["record"] = _flag("record", values["record"])
        if values.get("ingest_token"):
            out["ingest_token"] = str(values["ingest_token"])
        if values.get("web_dir"):
            out["web_dir"] = Path(str(values["web_dir"]))
        if values.get("api_token"):
            out["api_token"] = str(values["api_token"])
        if "allowed_origins" in values:
            out["allowed_origins"] = _origins(values["allowed_origins"])
        if "allow_open" in values:
            out["allow_open"] = _flag("allow_open", values["allow_open"])
        if "max_streams" in values:
            out["max_streams"] = int(_positive("max_streams", values["max_streams"], "a whole number >= 1",
                                               whole=True))
        if "max_sim_load" in values:
            out["max_sim_load"] = _positive("max_sim_load", values["max_sim_load"], "samples a second > 0")
        if "ingest_idle_s" in values:
            out["ingest_idle_s"] = _positive("ingest_idle_s", values["ingest_idle_s"], "seconds > 0")
        if "analyses_max_gb" in values:
            out["analyses_max_bytes"] = int(_positive("analyses_max_gb", values["analyses_max_gb"],
                                                      "GiB > 0") * 1024**3)
        for key in ("mqtt_url", "mqtt_username", "mqtt_password", "foxglove_host"):
            if values.get(key):
                out[key] = str(values[key])
        if "mqtt_topics" in values:
            out["mqtt_topics"] = _topics(values["mqtt_topics"])
        if "foxglove_port" in values:
            out["foxglove_port"] = _port("foxglove_port", values["foxglove_port"])
        if "monitor_processes" in values:
            out["monitor_processes"] = _processes(values["monitor_processes"])
        if "streams_in_server" in values:
            out["streams_in_server"] = _count("streams_in_server", values["streams_in_server"])
        if "rigs_in_server" in values:
            out["rigs_in_server"] = _count("rigs_in_server", values["rigs_in_server"])
        return cls(**out)  # type: ignore[arg-type]


def _read_toml(path: Path) -> dict[str, object]:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise SpecError("config file", str(path), f"cannot read TOML: {error}") from None
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise SpecError("config file", str(path), f"unknown keys {unknown}; allowed {list(_KEYS)}")
    return data


def _upload_bytes(value: object) -> int:
    try:
        mb = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError("HYDROFDI_MAX_UPLOAD_MB", value, "a number of MiB > 0") from None
    if not (math.isfinite(mb) and mb > 0):
        raise ParameterError("HYDROFDI_MAX_UPLOAD_MB", value, "a number of MiB > 0")
    return int(mb * 1024 * 1024)


def _positive(name: str, value: object, allowed: str, whole: bool = False) -> float:
    """``value`` as a finite number > 0 (whole if ``whole``), else ParameterError naming the variable."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"HYDROFDI_{name.upper()}", value, allowed) from None
    if isinstance(value, bool) or not (math.isfinite(number) and number > 0) or (whole and number % 1):
        raise ParameterError(f"HYDROFDI_{name.upper()}", value, allowed)
    return number


def _topics(value: object) -> tuple[str, ...]:
    """A comma list (or TOML list) of MQTT topic filters; empty gives the default."""
    items = value.split(",") if isinstance(value, str) else list(value)  # type: ignore[call-overload]
    topics = tuple(str(i).strip() for i in items if str(i).strip())
    for topic in topics:
        if "#" in topic[:-1] or any("+" in level and level != "+" for level in topic.split("/")):
            raise ParameterError("HYDROFDI_MQTT_TOPICS", topic, "MQTT topic filters, comma-separated, "
                                 "+ for one whole level and # only at the end, e.g. hydrofdi/rigs/+/samples")
    return topics or DEFAULT_MQTT_TOPICS


def _port(name: str, value: object) -> int:
    """``value`` as a TCP port 0..65535 (0: off), else ParameterError naming the variable."""
    try:
        port = int(str(value).strip())
    except ValueError:
        raise ParameterError(f"HYDROFDI_{name.upper()}", value, "a port number 1-65535, or 0 for off") from None
    if isinstance(value, bool) or not 0 <= port <= 65535:
        raise ParameterError(f"HYDROFDI_{name.upper()}", value, "a port number 1-65535, or 0 for off")
    return port


def _processes(value: object) -> int:
    if str(value).strip().lower() == "auto":
        return auto_monitor_processes()
    return _count("monitor_processes", value, "or auto for one per core")


def _count(name: str, value: object, also: str = "") -> int:
    """``value`` as a whole number >= 0, else ParameterError naming the variable."""
    allowed = "a whole number >= 0" + (f", {also}" if also else "")
    try:
        number = int(str(value).strip())
    except ValueError:
        raise ParameterError(f"HYDROFDI_{name.upper()}", value, allowed) from None
    if isinstance(value, bool) or number < 0:
        raise ParameterError(f"HYDROFDI_{name.upper()}", value, allowed)
    return number


def _origins(value: object) -> tuple[str, ...]:
    """A comma list (or TOML list) of origins, ``scheme://host[:port]`` each, or ``*``."""
    items = value.split(",") if isinstance(value, str) else list(value)  # type: ignore[call-overload]
    out = []
    for item in (str(i).strip().rstrip("/").lower() for i in items):
        if not item:
            continue
        if item != "*" and not re.fullmatch(r"[a-z][a-z0-9+.-]*://[^/\s]+", item):
            raise ParameterError("HYDROFDI_ALLOWED_ORIGINS", item,
                                 "origins as scheme://host[:port], comma-separated (or *)")
        out.append(item)
    return tuple(out)


def _flag(name: str, value: object) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off", ""):
        return False
    raise ParameterError(f"HYDROFDI_{name.upper()}", value, "0 or 1")
