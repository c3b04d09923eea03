"""The monitor: one batch of samples in, one frame out. No I/O, no asyncio, no simulator.

    contract -> residuals (observer) -> settle -> calibration -> detectors
             -> thesis chart -> fault state -> Frame
"""

from hydrofdi.monitor.frame import Frame
from hydrofdi.monitor.monitor import Monitor

__all__ = ["Frame", "Monitor"]
