"""Fixtures: ``server`` runs one real server for the whole session.

It streams ``short`` (the demo shortened to 30 s, supply pressure -30 % from
14 s to 20 s) looped at ``SPEED``× and takes uploads up to ``MAX_UPLOAD_MB``.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from server_process import (
    MAX_UPLOAD_MB,
    SPEED,
    Server,
    start_server,
    stop_server,
    write_short_scenario,
)


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("server")
    write_short_scenario(tmp)
    srv = start_server(tmp, {"HYDROFDI_STREAMS": f"sim:short@{SPEED:g}",
                             "HYDROFDI_MAX_UPLOAD_MB": str(MAX_UPLOAD_MB)})
    yield srv
    stop_server(srv)
    assert "Traceback" not in srv.log(), srv.log()


@pytest.fixture
def client(server: Server) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.url, timeout=30) as c:
        yield c
