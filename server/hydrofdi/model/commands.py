"""Valve command signals u(t) in V: step, square, sine, or a CSV table.

Spelling on the command line: ``step:AMP``, ``square:AMP:PERIOD[:DUTY]``,
``sine:AMP:FREQ``, ``csv:PATH`` (columns ``t`` in s and ``u`` in V; the value
of a row holds until the next row, as a DAC holds its output). DUTY is the
fraction of each period spent at +AMP (default 0.5); a cylinder with unequal
areas extends faster than it retracts, so a duty below 0.5 keeps it from
drifting into an end stop.

Every command also lists its breakpoints (jumps), so that the solver stops
exactly there instead of stepping over them.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np

from hydrofdi.errors import SpecError

COMMAND_HELP = "write step:AMP, square:AMP:PERIOD[:DUTY], sine:AMP:FREQ or csv:PATH (V, s, Hz)"


@dataclass(frozen=True)
class Command:
    """A valve command. ``kind`` is step, square, sine or table."""

    kind: str
    amplitude_v: float = 0.0
    period_s: float = 0.0
    frequency_hz: float = 0.0
    duty: float = 0.5
    table_t_s: tuple[float, ...] = ()
    table_u_v: tuple[float, ...] = ()
    text: str = ""

    @property
    def piecewise_constant(self) -> bool:
        """True when u is constant between breakpoints (everything but sine)."""
        return self.kind != "sine"

    def value(self, t_s: float) -> float:
        """u(t) in V; square waves start positive (extension)."""
        if self.kind == "step":
            return self.amplitude_v if t_s >= 0 else 0.0
        if self.kind == "square":
            cycles = t_s / self.period_s
            phase = cycles - math.floor(cycles + 1e-12)
            if phase < 0:  # t_s a hair below a whole period: a new period starts
                phase = 0.0
            return self.amplitude_v if phase < self.duty - 1e-12 else -self.amplitude_v
        if self.kind == "sine":
            return self.amplitude_v * math.sin(2 * math.pi * self.frequency_hz * t_s)
        index = int(np.searchsorted(self.table_t_s, t_s, side="right")) - 1
        return self.table_u_v[max(index, 0)]

    def breakpoints(self, duration_s: float) -> list[float]:
        """Times in [0, duration] where u jumps."""
        if self.kind == "square":
            points = []
            for k in range(int(duration_s / self.period_s) + 2):
                points += [k * self.period_s, (k + self.duty) * self.period_s]
            return [t for t in points if 0 < t <= duration_s]
        if self.kind == "table":
            return [t for t in self.table_t_s if 0 < t <= duration_s]
        return []


def parse_command(text: str) -> Command:
    """Parse a command-line command spec (see module docstring)."""
    kind, _, rest = text.partition(":")
    parts = rest.split(":") if rest else []
    try:
        if kind == "step" and len(parts) == 1:
            return Command("step", amplitude_v=float(parts[0]), text=text)
        if kind == "square" and len(parts) in (2, 3):
            period = float(parts[1])
            duty = float(parts[2]) if len(parts) == 3 else 0.5
            if period <= 0 or not 0 < duty < 1:
                raise SpecError("command", text, "the period must be > 0 s and the duty in (0, 1)")
            return Command("square", amplitude_v=float(parts[0]), period_s=period, duty=duty,
                           text=text)
        if kind == "sine" and len(parts) == 2:
            frequency = float(parts[1])
            if frequency <= 0:
                raise SpecError("command", text, "the frequency must be > 0 Hz")
            return Command("sine", amplitude_v=float(parts[0]), frequency_hz=frequency, text=text)
        if kind == "csv" and rest:
            return read_command_table(rest, text)
    except ValueError:
        pass
    raise SpecError("command", text, COMMAND_HELP)


def read_command_table(path: str, text: str = "") -> Command:
    """Read a ``t,u`` CSV (header row required) into a held-value command."""
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise SpecError("command", text or path, f"cannot read CSV: {error.strerror}") from None
    if not rows or not {"t", "u"} <= set(rows[0]):
        raise SpecError("command", text or path, "the CSV needs a header with columns t and u")
    try:
        t = tuple(float(r["t"]) for r in rows)
        u = tuple(float(r["u"]) for r in rows)
    except (TypeError, ValueError):
        raise SpecError("command", text or path, "every t and u must be a number") from None
    if any(b <= a for a, b in zip(t, t[1:])):
        raise SpecError("command", text or path, "t must be strictly increasing")
    if not all(map(math.isfinite, t + u)):
        raise SpecError("command", text or path, "t and u must be finite")
    return Command("table", table_t_s=t, table_u_v=u, text=text or f"csv:{path}")
