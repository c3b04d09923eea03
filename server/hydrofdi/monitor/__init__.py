"""The monitor: one batch of samples in, one frame out. No I/O, no asyncio, no simulator.

    contract -> residuals (observer) -> settle -> calibration -> detectors
             -> thesis chart -> fault state -> Frame

``from hydrofdi.monitor import Monitor, Frame`` loads the pipeline on first use,
so that importing a table of the package (``monitor.detectors``,
``monitor.frame``) stays cheap.
"""

from __future__ import annotations

__all__ = ["Frame", "Monitor"]


def __getattr__(name: str) -> type:
    if name == "Monitor":
        from hydrofdi.monitor.monitor import Monitor

        return Monitor
    if name == "Frame":
        from hydrofdi.monitor.frame import Frame

        return Frame
    raise AttributeError(f"module 'hydrofdi.monitor' has no attribute {name!r}")
