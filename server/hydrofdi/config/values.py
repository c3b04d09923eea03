"""What each kind of setting may hold: the checks the fields of ``Settings`` are declared with.

Each check takes the value as written (a string from the environment, a
number, list or bool from the TOML file, or a value given in Python) and
returns it as the field's type, or raises :class:`NotAllowed` saying what is
allowed. ``Settings`` turns that into a :class:`~hydrofdi.errors.ParameterError`
that names the variable, so a check never needs to know which one it checks.
"""

from __future__ import annotations

import math
import os
import re
from typing import Annotated

from pydantic import BeforeValidator

DEFAULT_MQTT_TOPICS = ("hydrofdi/rigs/+/samples",)


class NotAllowed(ValueError):
    """A setting's value (or ``item`` of its list) is not one of those ``allowed``."""

    def __init__(self, allowed: str, item: object = None) -> None:
        super().__init__(allowed)
        self.allowed = allowed
        self.item = item


def auto_monitor_processes() -> int:
    """One monitor process per core, none on a single core (it would only add round trips)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores if cores > 1 else 0


def _flag(value: object) -> bool:
    text = str(value).strip().lower()
    if value is True or text in ("1", "true", "yes", "on"):
        return True
    if value is False or text in ("0", "false", "no", "off", ""):
        return False
    raise NotAllowed("0 or 1")


Flag = Annotated[bool, BeforeValidator(_flag)]


def positive(allowed: str, whole: bool = False, zero: bool = False) -> BeforeValidator:
    """A finite number > 0 (>= 0 with ``zero``; whole if ``whole``), else NotAllowed(``allowed``)."""
    def check(value: object) -> float:
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise NotAllowed(allowed) from None
        big_enough = number >= 0 if zero else number > 0
        if isinstance(value, bool) or not (math.isfinite(number) and big_enough) or (whole and number % 1):
            raise NotAllowed(allowed)
        return int(number) if whole else number
    return BeforeValidator(check)


def count(also: str = "") -> BeforeValidator:
    """A whole number >= 0; ``also`` says what else the field takes (another check reads it first)."""
    allowed = "a whole number >= 0" + (f", {also}" if also else "")

    def check(value: object) -> int:
        try:
            number = int(str(value).strip())
        except ValueError:
            raise NotAllowed(allowed) from None
        if isinstance(value, bool) or number < 0:
            raise NotAllowed(allowed)
        return number
    return BeforeValidator(check)


def processes(value: object) -> object:
    """``auto``: :func:`auto_monitor_processes`; anything else is left to :func:`count`."""
    return auto_monitor_processes() if str(value).strip().lower() == "auto" else value


def port(value: object) -> int:
    """A TCP port 0..65535 (0: off)."""
    allowed = "a port number 1-65535, or 0 for off"
    try:
        number = int(str(value).strip())
    except ValueError:
        raise NotAllowed(allowed) from None
    if isinstance(value, bool) or not 0 <= number <= 65535:
        raise NotAllowed(allowed)
    return number


def _items(value: object) -> list[str]:
    """A comma list (or a TOML list), stripped, without empty items."""
    items = value.split(",") if isinstance(value, str) else list(value)  # type: ignore[call-overload]
    return [text for text in (str(item).strip() for item in items) if text]


def origins(value: object) -> tuple[str, ...]:
    """Browser origins as ``scheme://host[:port]`` each, or ``*``; lower case, no trailing slash."""
    found = tuple(item.rstrip("/").lower() for item in _items(value))
    for origin in found:
        if origin != "*" and not re.fullmatch(r"[a-z][a-z0-9+.-]*://[^/\s]+", origin):
            raise NotAllowed("origins as scheme://host[:port], comma-separated (or *)", origin)
    return found


def host_names(value: object) -> tuple[str, ...]:
    """Host names a request may be addressed to, each ``name``, ``*.domain`` or ``*``; lower case."""
    found = tuple(item.strip().lower().rstrip(".") for item in _items(value))
    for name in found:
        if name != "*" and not re.fullmatch(r"(\*\.)?[a-z0-9_]([a-z0-9_.-]*[a-z0-9_])?", name):
            raise NotAllowed("host names without scheme or port, comma-separated, `*.domain` for "
                             "its subdomains (or *), e.g. rig-lab.example,*.lab.example", name)
    return found


def topics(value: object) -> tuple[str, ...]:
    """MQTT topic filters; none gives :data:`DEFAULT_MQTT_TOPICS`."""
    found = tuple(_items(value))
    for topic in found:
        if "#" in topic[:-1] or any("+" in level and level != "+" for level in topic.split("/")):
            raise NotAllowed("MQTT topic filters, comma-separated, + for one whole level and # only at "
                             "the end, e.g. hydrofdi/rigs/+/samples", topic)
    return found or DEFAULT_MQTT_TOPICS


def blank_is(default: object) -> BeforeValidator:
    """An empty value, or none, gives ``default``; any other is left to the field's type."""
    def check(value: object) -> object:
        return default if value is None or value == "" else value
    return BeforeValidator(check)


Text = Annotated[str | None, blank_is(None)]
