"""The web application: REST and WebSocket routes, docs, Plotly and the browser page.

Routes per resource: ``catalogue`` (health, detectors, scenarios,
vocabulary), ``streams``, ``analyses``, ``rigs``, ``ws``, ``metrics`` (Prometheus); errors become HTTP answers
in ``errors`` only; the API token and the Origin check are ``access``, in
front of every route. With ``HYDROFDI_MQTT_URL`` the MQTT bridge
(:mod:`hydrofdi.live.mqtt_bridge`) starts and stops with the streams, and so
does Foxglove live (:mod:`hydrofdi.live.foxglove`) unless ``HYDROFDI_FOXGLOVE_PORT=0``.
The rig store (:mod:`hydrofdi.rigs.store`) opens with the app, and every live
stream's episodes, events and health are written to it (:mod:`hydrofdi.live.rig_memory`).

:func:`create_app` builds it from :class:`hydrofdi.config.Settings`; the live
streams start with the app (lifespan) and stop with it. Every asset is served
locally: Swagger UI from ``api/static/swagger`` (swagger-ui-dist), Plotly from
the installed ``plotly`` wheel, the page from ``web/``.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.util import find_spec
from pathlib import Path

import orjson
from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles

from hydrofdi.api import analyses, catalogue, errors, metrics, rigs, streams, ws
from hydrofdi.api.access import AccessGuard
from hydrofdi.api.errors import MissingAsset
from hydrofdi.api.jobs import JobStore
from hydrofdi.api.loop_lag import LoopLag
from hydrofdi.config import Settings
from hydrofdi.live.foxglove import FoxgloveLive
from hydrofdi.live.manager import StreamManager
from hydrofdi.live.mqtt_bridge import Broker, MqttBridge
from hydrofdi.live.rig_memory import RigMemory
from hydrofdi.rigs.baseline import starter_for
from hydrofdi.rigs.store import RigStore
from hydrofdi.runtime import keep_out_of_full_collections

log = logging.getLogger("hydrofdi.api")
# How long a thread may hold the GIL while another waits (Python's default: 5 ms). The event loop
# gives it up at every socket write; with the monitor threads and the monitor processes' pipe
# threads busy, each write then cost it up to a full interval (a convoy). 100 streams on 2 cores,
# monitor processes at nice 19: a rig's p99 latency 48-129 ms against 64-921 ms (bench_streams.py).
GIL_SWITCH_INTERVAL_S = 0.0005
SWAGGER = Path(__file__).resolve().parent / "static" / "swagger"  # swagger-ui-dist 5.35.0


def plotly_js() -> Path | None:
    """``plotly.min.js`` of the installed plotly package (found without importing plotly)."""
    spec = find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(spec.submodule_search_locations[0]) / "package_data" / "plotly.min.js"


def publish_rig_health(memory: RigMemory, bridge: MqttBridge) -> None:
    """Each rig's health summary, made on the memory's writer thread, published by the bridge on the loop."""
    loop = asyncio.get_running_loop()

    def publish(rig_id: str, summary: dict) -> None:
        loop.call_soon_threadsafe(bridge.publish_health, rig_id, orjson.dumps(summary))

    memory.on_health.append(publish)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The hydrofdi server; ``settings`` default to :meth:`Settings.from_env`."""
    settings = settings or Settings.from_env()
    broker = (Broker.from_url(settings.mqtt_url, settings.mqtt_username, settings.mqtt_password)
              if settings.mqtt_url else None)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.rigs = RigStore.open(settings.database_url, settings.data_dir)
        app.state.streams = streams = StreamManager(settings)
        app.state.rig_memory = RigMemory(app.state.rigs, streams, settings.health_every_s,
                                         commission_keep_s=settings.commission_keep_s)
        streams.commissioned = functools.partial(starter_for, app.state.rigs.baseline)
        app.state.jobs = JobStore(settings.data_dir / "analyses", settings.analyses_max_bytes,
                                  settings.dask_scheduler)
        await app.state.streams.start(settings.streams)
        metrics.install(app.state)
        app.state.mqtt = MqttBridge(streams, broker, settings.mqtt_topics) if broker else None
        if app.state.mqtt is not None:
            await app.state.mqtt.start()
            publish_rig_health(app.state.rig_memory, app.state.mqtt)
        app.state.foxglove = None
        if settings.foxglove_port:
            foxglove = FoxgloveLive(app.state.streams, settings.foxglove_host, settings.foxglove_port,
                                    AccessGuard(app, settings).headers_origin_problem)
            app.state.foxglove = foxglove if foxglove.start() else None
        app.state.loop_lag = LoopLag()
        app.state.loop_lag.start()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        keep_out_of_full_collections()
        try:
            yield
        finally:
            await app.state.loop_lag.stop()
            if app.state.foxglove is not None:
                app.state.foxglove.close()
            if app.state.mqtt is not None:
                await app.state.mqtt.close()
            await app.state.streams.close()
            app.state.rig_memory.close()
            app.state.rigs.close()
            app.state.jobs.close()

    app = FastAPI(title="hydrofdi", summary="Fault detection for electro-hydraulic actuators",
                  version="0.1.0", docs_url=None, redoc_url=None, lifespan=lifespan)
    app.state.settings = settings
    app.add_middleware(AccessGuard, settings=settings)
    errors.install(app)
    app.include_router(catalogue.router)
    app.include_router(streams.router)
    app.include_router(analyses.router)
    app.include_router(ws.router)
    app.include_router(metrics.router)
    app.include_router(rigs.router)

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=app.openapi_url or "/openapi.json", title="hydrofdi API",
                                   swagger_js_url="/static/swagger/swagger-ui-bundle.js",
                                   swagger_css_url="/static/swagger/swagger-ui.css",
                                   swagger_favicon_url="/static/swagger/favicon-32x32.png",
                                   swagger_ui_parameters={"validatorUrl": None})

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly() -> FileResponse:
        path = plotly_js()
        if path is None or not path.is_file():
            raise MissingAsset("plotly.min.js", "install the plotly package (>= 5.18)")
        return FileResponse(path, media_type="text/javascript")

    app.mount("/static/swagger", StaticFiles(directory=SWAGGER), name="swagger")
    if settings.web_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    else:
        log.warning("no browser page: %s is not a folder (set HYDROFDI_WEB_DIR)", settings.web_dir)
    return app

