"""Named scenarios: thesis cases as data files (``recordings/scenarios/*.json``).

A scenario file holds::

    {"name": "fig8.8a", "figure": "8.8a", "title": "...",
     "preset": "thesis-sim", "set": {"sample_rate_hz": 1000},
     "duration_s": 2.0, "command": "square:0.3:2.0",
     "faults": [{"kind": "supply-pressure", "value": 1.3, "onset_s": 0.15}],
     "noise": false, "seed": 0,
     "observer_start": "thesis" | "plant",
     "thesis_detection_iteration": 170, "notes": "..."}

``observer_start`` says whether the observer starts from the thesis's
different initial estimate (v = 0.3 m/s, p = 2e5 Pa, x_sp = 1 mm) or from the
plant's own initial state ("same initial conditions" in the thesis).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from hydrofdi.errors import SpecError
from hydrofdi.model.commands import Command, parse_command
from hydrofdi.model.faults import Fault, fault_from_dict
from hydrofdi.model.params import Params, preset

_KEYS = {"name", "figure", "title", "preset", "set", "duration_s", "command", "faults", "noise",
         "seed", "observer_start", "thesis_detection_iteration", "notes"}


def scenario_dir() -> Path:
    """Folder of scenario files: ``HYDROFDI_SCENARIO_DIR`` or the repo's ``recordings/scenarios``."""
    override = os.environ.get("HYDROFDI_SCENARIO_DIR")
    if override:
        return Path(override)
    return Path(__file__).resolve().parents[3] / "recordings" / "scenarios"


@dataclass(frozen=True)
class Scenario:
    name: str
    title: str
    params: Params
    command: Command
    duration_s: float
    faults: tuple[Fault, ...] = ()
    noise: bool = True
    seed: int = 0
    observer_start: str = "thesis"
    figure: str = ""
    thesis_detection_iteration: int | None = None
    notes: str = ""
    overrides: dict = field(default_factory=dict)


def list_scenarios() -> list[Scenario]:
    """Every scenario file, sorted by name."""
    return [load_scenario_file(path) for path in sorted(scenario_dir().glob("*.json"))]


def load_scenario(name: str) -> Scenario:
    """The scenario called ``name`` (file ``<name>.json``)."""
    path = scenario_dir() / f"{name}.json"
    if not path.is_file():
        known = ", ".join(p.stem for p in sorted(scenario_dir().glob("*.json")))
        raise SpecError("scenario", name, f"one of {known} (see `hydrofdi scenarios`)")
    return load_scenario_file(path)


def load_scenario_file(path: Path) -> Scenario:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SpecError("scenario file", str(path), f"cannot read JSON: {error}") from None
    unknown = set(data) - _KEYS
    if unknown:
        raise SpecError("scenario file", str(path), f"unknown keys {sorted(unknown)}; allowed {sorted(_KEYS)}")
    overrides = dict(data.get("set", {}))
    params = preset(data.get("preset", "thesis-sim"))
    params = params.replace_from_text({k: str(v) if not isinstance(v, list) else ",".join(map(str, v))
                                       for k, v in overrides.items()})
    start = data.get("observer_start", "thesis")
    if start not in ("thesis", "plant"):
        raise SpecError("observer_start", start, "thesis or plant")
    return Scenario(
        name=data.get("name", Path(path).stem), title=data.get("title", ""), params=params,
        command=parse_command(data["command"]), duration_s=float(data["duration_s"]),
        faults=tuple(fault_from_dict(f) for f in data.get("faults", [])),
        noise=bool(data.get("noise", True)), seed=int(data.get("seed", 0)), observer_start=start,
        figure=data.get("figure", ""), thesis_detection_iteration=data.get("thesis_detection_iteration"),
        notes=data.get("notes", ""), overrides=overrides,
    )
