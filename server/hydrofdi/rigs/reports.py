"""The rig store's answers as JSON objects: what REST returns and ``--json`` prints.

Each function takes an open :class:`~hydrofdi.rigs.store.RigStore` and gives one
object of ``GET /api/rigs...`` with its times as ISO 8601 UTC text, so the API
(``api/rigs.py``) and the CLI (``hydrofdi rigs|history|health``) answer alike.
"""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime
from typing import Any

import orjson

from hydrofdi.errors import ParameterError
from hydrofdi.model.params import PRESETS, preset
from hydrofdi.rigs.health import default_limits
from hydrofdi.rigs.trend import health_report
from hydrofdi.rigs.store import RigStore, iso

PARAMETERS = ("C_i", "C_o", "beta", "f_d", "p_s")
SENSORS = ("x", "v", "p_a", "p_b", "p_s")
PARAMETER_NAMES = "C_i, C_o, beta, f_d, p_s, or SENSOR.gain / SENSOR.bias with SENSOR one of " + ", ".join(SENSORS)
_SENSOR_PARAMETER = re.compile(rf"^({'|'.join(map(re.escape, SENSORS))})\.(gain|bias)$")


def check_parameter(name: str) -> str:
    """``name`` if it is a health parameter's (``C_i``, ``p_a.bias``, ...), else a ParameterError."""
    if name in PARAMETERS or _SENSOR_PARAMETER.match(name):
        return name
    raise ParameterError("parameter", name, PARAMETER_NAMES)


def parse_time(text: str | None, name: str) -> datetime | None:
    """ISO 8601 text as a UTC datetime (without a zone: UTC); None for None or empty."""
    if not text:
        return None
    try:
        at = datetime.fromisoformat(text.replace("Z", "+00:00") if text.endswith("Z") else text)
    except ValueError:
        raise ParameterError(name, text, "an ISO 8601 time, e.g. 2026-03-01T08:30:00Z") from None
    return at.replace(tzinfo=UTC) if at.tzinfo is None else at.astimezone(UTC)


def _times(value: Any) -> Any:
    """``value`` with every datetime in it as ISO 8601 text."""
    if isinstance(value, datetime):
        return iso(value)
    if isinstance(value, dict):
        return {k: _times(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_times(v) for v in value]
    return value


def rigs_report(store: RigStore) -> list[dict]:
    """``GET /api/rigs``: ``[{id, preset, commissioned_at, last_seen, state}]`` by id."""
    return _times(store.rigs())


def effective_limits(store: RigStore, rig_id: str) -> dict[str, float]:
    """The rig's limit per parameter: its preset's defaults, overridden by those set for it."""
    name = store.rig(rig_id)["preset"]
    defaults = default_limits(preset(name if name in PRESETS else "thesis-sim"))
    return {**defaults, **store.limits(rig_id)}


def rig_report(store: RigStore, rig_id: str) -> dict:
    """``GET /api/rigs/{id}``: the rig, a summary of its baseline (None when not commissioned) and its limits."""
    rig = store.rig(rig_id)
    commissioning = rig.pop("commissioning")
    baseline = None
    if commissioning is not None:
        document = commissioning["baseline"]
        baseline = {"recorded_at": commissioning["recorded_at"], "source": commissioning["source"],
                    "preset": commissioning["preset"], "version": document.get("version"),
                    "size_bytes": len(orjson.dumps(document))}
    rig["commissioned_at"] = None if commissioning is None else commissioning["recorded_at"]
    return _times({**rig, "baseline": baseline, "limits": effective_limits(store, rig_id),
                   "limits_set": store.limits(rig_id)})


def history_report(store: RigStore, rig_id: str, since: datetime | None = None, until: datetime | None = None,
                   page: int = 1, per_page: int = 100) -> dict:
    """``GET /api/rigs/{id}/history``: episodes, events, analyses and commissionings, newest first, paged."""
    return _times(store.history(rig_id, since, until, page, per_page))


def health_reports(store: RigStore, rig_id: str, parameter: str | None = None, since: datetime | None = None,
                   span_days: float | None = None, now: datetime | None = None) -> dict:
    """``GET /api/rigs/{id}/health``: per parameter ``{unit, limit, points, trend, forecast}``."""
    if parameter is not None:
        check_parameter(parameter)
    if span_days is not None and not (math.isfinite(span_days) and span_days > 0):
        raise ParameterError("span_days", span_days, "a number of days > 0")
    now = datetime.now(UTC) if now is None else now
    limits = effective_limits(store, rig_id)
    series = store.health(rig_id, parameter, since)
    return {name: health_report(points, limits.get(name), now, span_days) for name, points in series.items()}


def checked_limits(body: object) -> dict[str, float]:
    """The body of ``PUT /api/rigs/{id}/limits``, ``{parameter: number}``, checked."""
    if not isinstance(body, dict) or not body:
        raise ParameterError("limits", body, "an object {parameter: limit}, e.g. {\"C_i\": 8.33e-12}")
    limits = {}
    for name, value in body.items():
        check_parameter(str(name))
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ParameterError(f"limit of {name}", value, "a finite number in the parameter's SI unit")
        limits[str(name)] = float(value)
    return limits


__all__ = ["PARAMETERS", "check_parameter", "checked_limits", "effective_limits", "health_reports",
           "history_report", "parse_time", "rig_report", "rigs_report"]


# ---------------------------------------------------------------- as text (the CLI without --json)
def _short(at: str | None) -> str:
    return "-" if at is None else at[:19].replace("T", " ") + "Z"


def rigs_text(rigs: list[dict]) -> str:
    """The rigs as a table: id, preset, state, commissioned, last seen."""
    if not rigs:
        return "no rigs yet: a live stream or `hydrofdi commission RIG FILE` makes one"
    rows = [("rig", "preset", "state", "commissioned", "last seen")]
    rows += [(r["id"], r["preset"], r["state"] or "offline", _short(r["commissioned_at"]), _short(r["last_seen"]))
             for r in rigs]
    widths = [max(len(row[k]) for row in rows) for k in range(5)]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows)


def _item_text(item: dict) -> str:
    if item["kind"] == "episode":
        summary = (item["diagnosis"] or {}).get("summary") or "no diagnosis"
        end = "open" if item["end"] is None else f"until {_short(item['end'])}"
        return f"fault episode on {item['channel'] or '?'} ({end}): {summary}"
    if item["kind"] == "event":
        return f"event {item['type']}"
    if item["kind"] == "analysis":
        return f"analysis of {item['source']}"
    return f"commissioned from {item['source']} ({item['preset']})"


def history_text(history: dict) -> str:
    """One line an item, newest first, and which page of how many items this is."""
    lines = [f"{_short(item['at'])}  {_item_text(item)}" for item in history["items"]]
    first = (history["page"] - 1) * history["per_page"]
    lines.append(f"({len(history['items'])} of {history['total']} from #{first + 1}, newest first)"
                 if history["items"] else f"nothing in the history of {history['rig']} here")
    return "\n".join(lines)


def health_text(health: dict) -> str:
    """Per parameter: its last estimate, its limit, the trend and the forecast."""
    if not health:
        return "no health points yet (a commissioned rig's stream stores them once a minute)"
    lines = []
    for name, report in health.items():
        last = report["points"][-1] if report["points"] else None
        now = "-" if last is None else f"{last['estimate']:.4g} {report['unit']} at {_short(last['t'])}"
        trend = report.get("trend") or {}
        per_day = trend.get("per_day")
        trend_text = "no trend" if per_day is None else f"{per_day:+.3g} {report['unit']}/day"
        forecast = report.get("forecast")
        when = "" if not forecast else f", reaches {report['limit']:.4g} around {_short(forecast['reaches_limit_at'])}"
        lines.append(f"{name}: {now}; limit {report['limit']}; {trend_text}{when}")
    return "\n".join(lines)
