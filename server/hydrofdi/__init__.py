"""hydrofdi: fault detection for electro-hydraulic servo actuators.

Pipeline (imports point one way):
model (plant, faults, presets) -> observe (observer) -> detect (SPRT, CUSUM)
-> pipeline (monitor) -> api (FastAPI, WebSocket) -> web (browser page).
"""

__version__ = "0.1.0"

from hydrofdi.kernel_cache import use_keyed_cache

use_keyed_cache()  # before any kernel is defined: numba's cache for this version's kernels
