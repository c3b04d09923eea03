"""REST: what the server knows (docs/protocol.md): health, detectors, scenarios, vocabulary.

``GET /api/vocabulary`` hands the page the server's own tables (detector
registry, presets, fault kinds, frame keys, residual units), so its menus
and chart columns are never a second copy of them.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from hydrofdi.api.schemas import AS_BUILT, Health, ScenarioInfo, Vocabulary
from hydrofdi.model.faults import FAULT_KINDS, PLANT_FAULTS, SENSOR_FAULTS
from hydrofdi.model.params import PRESETS, preset
from hydrofdi.model.scenarios import list_scenarios
from hydrofdi.monitor.detectors import DETECTOR_NAMES, detector_defaults
from hydrofdi.monitor.frame import FRAME_KEYS
from hydrofdi.monitor.residuals import RESIDUAL_UNITS
from hydrofdi.monitor.thesis_chart import RIG_PASS_S, THESIS_LEAD_S, THESIS_RESIDUAL

router = APIRouter(prefix="/api")
DEFAULTS_PRESET = "thesis-sim"  # the detector defaults shown are this preset's (thesis values)


def _detectors() -> dict[str, dict]:
    params = preset(DEFAULTS_PRESET)
    return {name: detector_defaults(name, params) for name in DETECTOR_NAMES}


@router.get("/health", response_model=Health, **AS_BUILT)
async def health() -> dict:
    """``{"status": "ok"}`` while the server runs."""
    return {"status": "ok"}


@router.get("/detectors", response_model=dict[str, dict[str, Any]])
def detectors() -> dict:
    """Every detector with its options and their defaults (thesis values of ``thesis-sim``)."""
    return _detectors()


@router.get("/scenarios", response_model=list[ScenarioInfo], **AS_BUILT)
def scenarios(request: Request) -> list[dict]:
    """Every scenario: ``{name, title, figure, preset, duration_s}``."""
    return [{"name": s.name, "title": s.title, "figure": s.figure, "preset": s.params.name,
             "duration_s": s.duration_s} for s in list_scenarios(request.app.state.settings.scenario_dir)]


@router.get("/vocabulary", response_model=Vocabulary, **AS_BUILT)
def vocabulary() -> dict:
    """The server's tables for the page: ``detectors`` (name: default options, the
    first the default), ``presets`` (name: sample rate), ``fault_kinds`` (kind:
    what its value means), ``frame_keys`` (key: unit, in frame order) and
    ``residual_units`` (residual channel: unit) and ``thesis_chart`` (its lead-in and pass, s)."""
    faults = {**PLANT_FAULTS, **SENSOR_FAULTS}
    return {"detectors": _detectors(),
            "presets": {name: {"sample_rate_hz": p.sample_rate_hz} for name, p in PRESETS.items()},
            "fault_kinds": {kind: faults[kind][2] for kind in FAULT_KINDS},
            "frame_keys": dict(FRAME_KEYS),
            "residual_units": dict(RESIDUAL_UNITS),
            "thesis_chart": {"lead_s": THESIS_LEAD_S, "pass_s": RIG_PASS_S, "reading": THESIS_RESIDUAL.describe()}}
