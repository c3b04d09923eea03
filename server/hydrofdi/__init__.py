"""hydrofdi: fault detection for electro-hydraulic servo actuators.

Pipeline (imports point one way):
model (plant, faults, presets) -> observe (observer) -> detect (SPRT, CUSUM)
-> pipeline (monitor) -> api (FastAPI, WebSocket) -> web (browser page).
"""

__version__ = "0.1.0"
