"""``hydrofdi serve``: run the app under uvicorn."""

from __future__ import annotations

import uvicorn

from hydrofdi.api.app import create_app
from hydrofdi.config import Settings


def run(host: str = "127.0.0.1", port: int = 8000, settings: Settings | None = None) -> None:
    """Serve the hydrofdi app on ``host:port`` until interrupted (settings from the environment)."""
    app = create_app(settings or Settings.from_env())
    uvicorn.run(app, host=host, port=port, log_level="info", ws_max_size=4 * 1024 * 1024)
