"""Stand-ins for the rig health functions that are built beside this package.

TODO(merge): delete this module once ``hydrofdi.rigs.health`` and ``hydrofdi.rigs.trend``
are merged, and import ``HealthPoint``, ``DEFAULT_LIMITS``, ``health_points`` and
``health_report`` from them where these are used (``rigs/store.py``, ``live/rig_memory.py``,
``api/rigs.py``). Each function here uses the real one when it can be imported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime
from typing import Any


@dataclass(frozen=True)
class StandInHealthPoint:
    """The shape of ``rigs.health.HealthPoint``: one parameter's estimate with its 95 % interval."""

    parameter: str
    unit: str
    estimate: float
    low: float
    high: float


def health_point_class() -> type:
    try:
        from hydrofdi.rigs.health import HealthPoint  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return StandInHealthPoint
    return HealthPoint


def default_limits() -> dict[str, float]:
    try:
        from hydrofdi.rigs.health import DEFAULT_LIMITS  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return {}
    return dict(DEFAULT_LIMITS)


def health_points(monitor: Any) -> list:
    """The monitor's health points now; none until ``rigs.health`` is merged."""
    try:
        from hydrofdi.rigs.health import health_points as real  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return []
    return list(real(monitor))


def health_report(points: list[tuple[datetime, Any]], limit: float | None, now: datetime,
                  span_days: float | None) -> dict:
    """One parameter's REST object; until ``rigs.trend`` is merged, its points without trend nor forecast."""
    try:
        from hydrofdi.rigs.trend import health_report as real  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        unit = points[0][1].unit if points else ""
        return {"unit": unit, "limit": limit, "trend": None, "forecast": None,
                "points": [{"t": t.isoformat(), "estimate": p.estimate, "interval": [_finite(p.low), _finite(p.high)]}
                           for t, p in points]}
    return real(points, limit, now, span_days)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
