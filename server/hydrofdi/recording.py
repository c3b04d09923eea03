"""From a simulation to a recording that follows ``rig-data.md``."""

from __future__ import annotations

from pathlib import Path

from hydrofdi import __version__
from hydrofdi.io import write_recording
from hydrofdi.model.params import PRESETS, Params
from hydrofdi.model.simulate import SimulationResult


def metadata_for(params: Params, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The ``hydrofdi.rig`` record: preset, rate, and every parameter that differs from the preset."""
    base = PRESETS.get(params.name, PRESETS["thesis-sim"])
    ours, theirs = params.to_text(), base.to_text()
    meta = {"preset": base.name, "sample_rate_hz": f"{params.sample_rate_hz:g}",
            "generator": "hydrofdi simulate", "hydrofdi_version": __version__}
    meta.update({k: v for k, v in ours.items() if v != theirs[k] and k not in ("name", "channels")})
    meta.update(extra or {})
    return meta


def save(result: SimulationResult, path: str | Path, extra: dict[str, str] | None = None) -> None:
    """Write ``result`` with its ``/rig/fault`` ground truth (one message per onset)."""
    faults = [{"t": f.onset_s, "kind": f.kind, "value": f.value} for f in result.faults]
    write_recording(path, result.samples(), metadata_for(result.params, extra), faults)
