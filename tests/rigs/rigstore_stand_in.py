"""A STAND-IN for ``hydrofdi.rigs.store.RigStore``, in memory, for the rigshealth tests only.

The real store (SQLAlchemy, SQLite or PostgreSQL) is built beside this work and joins it
at the merge; until then these tests of commissioning and analysing against a rig need
something with its methods (the names of the store's interface). Replace it with
``RigStore.open(f"sqlite:///{tmp_path}/rigs.sqlite3", tmp_path)`` once the store is here.
"""

from __future__ import annotations

import copy
import json
from datetime import datetime


class StandInRigStore:
    """The few ``RigStore`` methods commissioning and ``analyze --rig`` use, kept in dicts.
    Baselines and summaries go through JSON, as a database column would take them."""

    def __init__(self) -> None:
        self.presets: dict[str, str] = {}
        self.baselines: dict[str, dict] = {}
        self.commissionings: list[tuple[str, datetime, str]] = []
        self.analyses: list[tuple[str, dict, datetime, str]] = []
        self.points: dict[str, list[tuple[datetime, object]]] = {}

    def ensure_rig(self, rig_id: str, preset: str) -> None:
        self.presets.setdefault(rig_id, preset)

    def commission(self, rig_id: str, preset: str, baseline: dict, recorded_at: datetime, source: str) -> None:
        assert recorded_at.tzinfo is not None
        self.presets[rig_id] = preset
        self.baselines[rig_id] = json.loads(json.dumps(baseline, allow_nan=False))
        self.commissionings.append((rig_id, recorded_at, source))

    def baseline(self, rig_id: str) -> dict | None:
        return copy.deepcopy(self.baselines.get(rig_id))

    def record_analysis(self, rig_id: str, summary: dict, recorded_at: datetime, source: str) -> None:
        assert recorded_at.tzinfo is not None
        self.analyses.append((rig_id, json.loads(json.dumps(summary, allow_nan=False)), recorded_at, source))

    def record_health(self, rig_id: str, at: datetime, points: list) -> None:
        assert at.tzinfo is not None
        self.points.setdefault(rig_id, []).extend((at, p) for p in points)

    def health(self, rig_id: str, parameter: str | None = None, since: datetime | None = None) -> dict:
        out: dict[str, list] = {}
        for at, p in self.points.get(rig_id, []):
            if (parameter is None or p.parameter == parameter) and (since is None or at >= since):
                out.setdefault(p.parameter, []).append((at, p))
        return out

    def close(self) -> None:
        pass
