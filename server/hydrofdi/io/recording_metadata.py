"""The ``hydrofdi.rig`` metadata record (``rig-data.md``): parameters in and out of a file.

:func:`metadata_for` and :func:`save` write a simulation as a recording;
:func:`params_for` reads a recording's metadata back into model parameters.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from hydrofdi import __version__
from hydrofdi.io import write_recording
from hydrofdi.model.params import PRESETS, Params, preset as load_preset
from hydrofdi.model.simulate import SimulationResult

# Metadata keys our simulator writes that are not model parameters.
INFO_KEYS = {"preset", "generator", "scenario", "command", "seed", "observer_start", "noise",
             "hydrofdi_version", "title"}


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


def params_for(metadata: dict[str, str], preset_name: str | None, warnings: list[str]) -> Params:
    """The preset named by the user, else by the file; metadata keys override parameters."""
    name = preset_name or metadata.get("preset") or "thesis-sim"
    params = load_preset(name)
    known = {f.name for f in fields(Params)}
    overrides = {k: v for k, v in metadata.items() if k in known and k not in ("name", "channels")}
    ignored = sorted(k for k in metadata if k not in known and k not in INFO_KEYS)
    if ignored:
        warnings.append(f"metadata keys not used (not parameters of {name}): {', '.join(ignored)}")
    return params.replace_from_text(overrides) if overrides else params
