"""The declaration of the server's settings: :class:`Settings`, one field a variable.

A field ``max_streams`` is the variable ``HYDROFDI_MAX_STREAMS``; its
description is what the README and ``.env.example`` say of it, its default
what an unset variable gives, and its type (with a check of
:mod:`hydrofdi.config.values`) what it may hold.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from pydantic import BeforeValidator, Field, ValidationError
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

from hydrofdi.config.streams import MAX_SPEED, StreamSpec, parse_streams
from hydrofdi.config.values import (
    DEFAULT_MQTT_TOPICS,
    Flag,
    NotAllowed,
    Text,
    blank_is,
    count,
    host_names,
    origins,
    port,
    positive,
    processes,
    topics,
)
from hydrofdi.errors import HydroFDIError, ParameterError, SpecError
from hydrofdi.model.scenarios import SHIPPED_SCENARIO_DIR

PREFIX = "HYDROFDI_"
REPO = Path(__file__).resolve().parents[3]
DEFAULT_FOXGLOVE_PORT = 8765


def variable(field_name: str) -> str:
    """The environment variable of a setting: ``max_streams`` -> ``HYDROFDI_MAX_STREAMS``."""
    return PREFIX + field_name.upper()


def written(text: str | None) -> Any:
    """A default as its variable would be written (``"auto"``; ``None``: unset), for a field
    whose value is made from the text; the field's check reads it like any other."""
    return text


class Settings(BaseSettings):
    """What the server needs to know, one field a ``HYDROFDI_*`` variable.

    ``Settings(max_streams=5)`` takes the values given and defaults for the
    rest; :meth:`from_env` reads the variables. A value that is not allowed
    raises :class:`~hydrofdi.errors.ParameterError` naming the variable.
    """

    model_config = SettingsConfigDict(env_prefix=PREFIX, frozen=True, extra="forbid", validate_default=True)

    data_dir: Path = Field(Path("data"), description="folder for uploads, analyses and live recordings "
                           "(created when needed)")
    database_url: Text = Field(None, description="the rigs' database (their baselines, history and health): "
                               "`postgresql://USER:PASS@HOST[:PORT]/DB` for a lab's shared server; unset: "
                               "SQLite `hydrofdi.sqlite3` in `DATA_DIR`, no set-up")
    health_every_s: Annotated[float, positive("seconds > 0")] = Field(
        60, description="how often a live rig's health parameters are stored, s (their trend and forecast "
        "are fitted again at most once an hour)")
    commission_keep_s: Annotated[float, positive("seconds >= 0", zero=True)] = Field(
        300, description="the last seconds a rig's own live stream (ingest, MQTT) ran healthy that the server "
        "keeps, for `POST /api/rigs/{id}/commission?minutes=N` (about 56 kB a second at 1 kHz); 0 keeps none")
    max_upload_mb: Annotated[float, positive("a number of MiB > 0")] = Field(
        512, description="largest accepted upload, MiB; a larger one is answered 413")
    streams: Annotated[tuple[StreamSpec, ...], BeforeValidator(parse_streams)] = Field(
        written("sim:demo"), description="live streams started with the server, comma-separated, empty for none: "
        "`sim:SCENARIO[@SPEED]` a simulated scenario, looped; `replay:FILE.mcap[@SPEED]` a recording, "
        f"looped; `replay-once:FILE.mcap[@SPEED]` played once; SPEED × real time, at most {MAX_SPEED:g}")
    record: Flag = Field(False, description="`1` records every live stream to MCAP in `DATA_DIR/live/` in "
                         "64 KiB chunks (a crash loses about a second; left-over files are recovered at "
                         "the next start)")
    api_token: Text = Field(None, description="when set, every write (POST, PUT, DELETE, uploads) needs "
                            "`Authorization: Bearer TOKEN` and the ingest socket `?token=TOKEN`; open the "
                            "page as `/?token=TOKEN`")
    ingest_token: Text = Field(None, description="when set, `/ws/ingest/{id}` needs `?token=` equal to it "
                               "(or to the API token)")
    allowed_origins: Annotated[tuple[str, ...], BeforeValidator(origins)] = Field(
        (), description="web pages besides the server's own that may open its WebSockets and write, "
        "comma-separated `scheme://host[:port]`, `*` for any; other pages get 403")
    allowed_hosts: Annotated[tuple[str, ...], BeforeValidator(host_names)] = Field(
        (), description="names besides `localhost`, this machine's own names and IP addresses that "
        "requests may be addressed to (the `Host` header), comma-separated, `*.domain` for its "
        "subdomains, `*` for any; others get 400 (what stops DNS rebinding)")
    allow_open: Flag = Field(False, description="`1` lets the server listen on a non-loopback address "
                             "(`--host 0.0.0.0`) without an API token; `0`: it refuses to start")
    max_streams: Annotated[int, positive("a whole number >= 1", whole=True)] = Field(
        200, description="most live streams at once; more gets 429")
    max_sim_load: Annotated[float, positive("samples a second > 0")] = Field(
        50_000, description="most samples a second of all simulated and replayed streams together, "
        "speed × sample rate summed (about what 2 cores keep up with); more gets 429")
    ingest_idle_s: Annotated[float, positive("seconds > 0")] = Field(
        300, description="an ingest stream without samples this long, s, is removed")
    analyses_max_gb: Annotated[float, positive("GiB > 0")] = Field(
        10, description="disk kept for analyses, GiB; beyond it the oldest finished ones are deleted")
    dask_scheduler: Text = Field(None, description="a Dask scheduler, `tcp://HOST:8786`, that runs the "
                                 "upload analyses (its workers must see `HYDROFDI_DATA_DIR` at the same "
                                 "path); unset: one local worker process, so an upload never shares the "
                                 "interpreter with the live streams")
    web_dir: Annotated[Path, blank_is(REPO / "web")] = Field(
        written(None), description="the browser page served at `/`; unset: the repo's `web/`")
    scenario_dir: Annotated[Path, blank_is(SHIPPED_SCENARIO_DIR)] = Field(
        written(None), description="the scenario files; unset: the repo's `recordings/scenarios/`")
    mqtt_url: Text = Field(None, description="an MQTT broker for rig samples in and states and events out: "
                           "`mqtt://host[:1883]`, `mqtts://host[:8883]` for TLS, `user:pass@` allowed; "
                           "unset: no MQTT")
    mqtt_username: Text = Field(None, description="the broker's user, when not in the URL")
    mqtt_password: Text = Field(None, description="the broker's password, when not in the URL")
    mqtt_topics: Annotated[tuple[str, ...], BeforeValidator(topics)] = Field(
        DEFAULT_MQTT_TOPICS, description="topic filters to subscribe to, comma-separated; the stream id "
        "is the topic level after `rigs/`")
    foxglove_port: Annotated[int, BeforeValidator(port)] = Field(
        DEFAULT_FOXGLOVE_PORT, description="port of the Foxglove live WebSocket server; `0` turns it off; "
        "a port in use is logged and skipped")
    foxglove_host: Annotated[str, blank_is("127.0.0.1")] = Field(
        "127.0.0.1", description="address Foxglove live listens on (`0.0.0.0` in the container); it only "
        "sends, like the viewer sockets")
    streams_in_server: Annotated[int, count()] = Field(
        2, description="live streams whose monitors run in the server process; the monitors of the "
        "streams beyond run in monitor processes, except for rigs' own streams (next setting)")
    rigs_in_server: Annotated[int, count()] = Field(
        8, description="rigs' own streams (ingest, MQTT) whose monitors run in the server process "
        "whenever they start (their ticks pay no round trip to a busy monitor process)")
    monitor_processes: Annotated[int, count("or auto for one per core"), BeforeValidator(processes)] = Field(
        written("auto"), description="processes of their own for the monitors beyond those: `auto` one per core, "
        "none on one core; `0` every monitor in the server process. Each starts when its first monitor "
        "is placed (about 220 MB), starts again if it dies, and leaves with the server")
    config: Annotated[Path | None, blank_is(None)] = Field(
        None, description="a TOML file with these settings in lower case without the prefix "
        '(`data_dir = "/data"`, `streams = ["sim:demo"]`, `record = true`); the variables override it')

    def __init__(self, **values: Any) -> None:
        try:
            super().__init__(**values)
        except ValidationError as error:
            raise _named(error) from None

    @classmethod
    def settings_customise_sources(cls, settings_cls: type[BaseSettings], init_settings: PydanticBaseSettingsSource,
                                   env_settings: PydanticBaseSettingsSource,
                                   dotenv_settings: PydanticBaseSettingsSource,
                                   file_secret_settings: PydanticBaseSettingsSource,
                                   ) -> tuple[PydanticBaseSettingsSource, ...]:
        """The values given only: :meth:`from_env` reads the variables, from the mapping it is given."""
        return (init_settings,)

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Settings:
        """Settings from ``HYDROFDI_*`` variables (``os.environ`` or ``environ``) over
        ``HYDROFDI_CONFIG``'s file over the defaults."""
        env = os.environ if environ is None else environ
        values: dict[str, object] = {}
        if env.get(variable("config")):
            values.update(_read_toml(Path(env[variable("config")])))
        values.update({name: env[variable(name)] for name in cls.model_fields if variable(name) in env})
        return cls(**values)

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def analyses_max_bytes(self) -> int:
        return int(self.analyses_max_gb * 1024**3)


def _named(error: ValidationError) -> HydroFDIError:
    """The first problem of ``error`` as a hydrofdi error that names the variable."""
    problem = error.errors()[0]
    cause = problem.get("ctx", {}).get("error")
    if isinstance(cause, HydroFDIError):  # a stream spec's SpecError
        return cause
    name = variable(str(problem["loc"][0])) if problem["loc"] else PREFIX + "*"
    if isinstance(cause, NotAllowed):
        return ParameterError(name, problem["input"] if cause.item is None else cause.item, cause.allowed)
    return ParameterError(name, problem["input"], problem["msg"])


def _read_toml(path: Path) -> dict[str, object]:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise SpecError("config file", str(path), f"cannot read TOML: {error}") from None
    allowed = [name for name in Settings.model_fields if name != "config"]
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise SpecError("config file", str(path), f"unknown keys {unknown}; allowed {allowed}")
    return data
