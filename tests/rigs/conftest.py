"""Fixtures of the rig tests: a store on SQLite and on a real PostgreSQL (``database_url``)."""

from __future__ import annotations

import pytest
from postgres_cluster import fresh_database, start_cluster


@pytest.fixture(scope="session")
def postgres():
    """A running PostgreSQL (scripts/test.sh's, or one started for this session)."""
    cluster = start_cluster()
    yield cluster
    cluster.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    """The URL of an empty database: a SQLite file, then a fresh PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'rigs.sqlite3'}"
    return fresh_database(request.getfixturevalue("postgres"))
