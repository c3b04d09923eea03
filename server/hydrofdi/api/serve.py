"""``hydrofdi serve``: run the app under uvicorn (refusing an open non-loopback address).

Before anything starts, the HTTP port is tried the way uvicorn will take it: a port
another program listens on stops ``serve`` with one line naming the port and the
flag to change, not a page of start-up log ending in ``[Errno 98]``. Its log
never shows a token or a password (``hydrofdi.api.log_redaction``).
"""

from __future__ import annotations

import socket
import sys

import uvicorn

from hydrofdi.api.access import exposure_problem, foxglove_exposure_problem
from hydrofdi.api.app import create_app
from hydrofdi.api.log_redaction import log_config
from hydrofdi.config import Settings

EXIT_REFUSED = 2


def port_in_use(host: str, port: int) -> OSError | None:
    """The error of listening on ``host:port`` as uvicorn's asyncio server does, or None.

    SO_REUSEADDR is set as asyncio sets it: the port of a server stopped a moment ago
    (connections in TIME_WAIT) is free, one a program listens on is not. The socket is
    closed at once; it never accepted a connection, so it leaves nothing behind.
    """
    try:
        addresses = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM,
                                       flags=socket.AI_PASSIVE)
    except OSError as error:
        return error
    for family, kind, proto, _, address in addresses:
        with socket.socket(family, kind, proto) as trial:
            trial.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                trial.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            try:
                trial.bind(address)
                trial.listen()
            except OSError as error:
                return error
    return None


def busy_port_problem(host: str, port: int, settings: Settings) -> str | None:
    """One line saying which port is taken and what to change, or None when ``port`` is free."""
    error = port_in_use(host, port)
    if error is None:
        return None
    problem = f"cannot listen on {host}:{port} ({error.strerror or error}): choose another port with --port"
    if port and port < 65535:
        problem += f", e.g. --port {port + 1}"
    fox = settings.foxglove_port
    if fox and port_in_use(settings.foxglove_host, fox) is not None:
        problem += (f"; Foxglove live's port {fox} is taken too: set HYDROFDI_FOXGLOVE_PORT "
                    "to another one (0 turns Foxglove live off)")
    return problem


def run(host: str = "127.0.0.1", port: int = 8000, settings: Settings | None = None) -> None:
    """Serve the hydrofdi app on ``host:port`` until interrupted (settings from the environment).

    On a non-loopback ``host`` without ``HYDROFDI_API_TOKEN`` (and without
    ``HYDROFDI_ALLOW_OPEN=1``), or on a port already in use, it says why in one line
    on stderr and exits with status 2.
    """
    settings = settings or Settings.from_env()
    problem = (exposure_problem(host, settings) or foxglove_exposure_problem(settings)
               or busy_port_problem(host, port, settings))
    if problem:
        print(f"hydrofdi serve: {problem}", file=sys.stderr)
        raise SystemExit(EXIT_REFUSED)
    app = create_app(settings)
    # No permessage-deflate: compressing every frame for every viewer was over half of a
    # 100-stream server's time (py-spy, bench_streams.py); frames are ~10 kB.
    uvicorn.run(app, host=host, port=port, log_level="info", ws_max_size=4 * 1024 * 1024,
                ws_per_message_deflate=False, log_config=log_config())
