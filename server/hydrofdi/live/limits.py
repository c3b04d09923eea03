"""What the server takes on at most: streams, simulated load, idle ingest time.

- ``HYDROFDI_MAX_STREAMS`` (default 200): streams at once, of every kind,
  stopped ones included (they are listed until deleted);
- a simulated or replayed stream plays at most :data:`~hydrofdi.config.MAX_SPEED`
  × real time, and all of them together at most ``HYDROFDI_MAX_SIM_LOAD``
  samples a second (speed × sample rate summed; default 50 000, about what
  two cores keep up with, ``bench_streams.py``): a stream is one source's
  worth of work whatever its speed, so the total is what must be bounded;
- an ingest stream that received no sample for ``HYDROFDI_INGEST_IDLE_S``
  (default 300 s) is removed (the rig's next message starts it afresh).

Going over a limit raises :class:`LimitReached` (HTTP 429), whose message
names the limit and its variable.
"""

from __future__ import annotations

from hydrofdi.errors import HydroFDIError


class LimitReached(HydroFDIError):
    """``what`` would exceed ``limit`` (set by the variable ``setting``); ``advice`` says what to do."""

    def __init__(self, what: str, limit: float, setting: str, advice: str) -> None:
        self.what, self.limit, self.setting, self.advice = what, limit, setting, advice
        super().__init__(f"{what}: the limit is {limit:g} ({setting}); {advice}")


def check_room(streams: int, max_streams: int) -> None:
    """One more stream beside ``streams`` is allowed (LimitReached otherwise)."""
    if streams >= max_streams:
        raise LimitReached(f"this server runs {streams} streams", max_streams, "HYDROFDI_MAX_STREAMS",
                           "stop one (DELETE /api/streams/{id}) or raise the limit")


def check_load(running_hz: float, added_hz: float, max_hz: float) -> None:
    """A stream playing ``added_hz`` samples a second beside ``running_hz`` fits in ``max_hz``."""
    if running_hz + added_hz > max_hz:
        raise LimitReached(f"simulated and replayed streams would play {running_hz + added_hz:g} samples a "
                           f"second ({added_hz:g} for this one: speed x sample rate)", max_hz,
                           "HYDROFDI_MAX_SIM_LOAD", "lower the speed, stop a stream or raise the limit")
