"""A real PostgreSQL for the tests: Debian's server binaries, a cluster in a temporary folder.

``scripts/test.sh`` starts one and exports its URL as ``HYDROFDI_TEST_POSTGRES_URL``;
without it, :func:`start_cluster` starts one the same way (``initdb`` + ``pg_ctl`` on a
free port, as an unprivileged user when run as root, since PostgreSQL refuses root).
Each test gets a database of its own (:func:`fresh_database`). PostgreSQL missing is a
failure that says how to install it, never a silent skip.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

import sqlalchemy as sa

URL_VARIABLE = "HYDROFDI_TEST_POSTGRES_URL"
UNPRIVILEGED = "nobody"  # PostgreSQL will not run as root; the cluster's files belong to this user


@dataclass
class Cluster:
    url: str  # postgresql://USER@127.0.0.1:PORT/postgres
    folder: Path | None  # None: a cluster started by someone else (scripts/test.sh)

    def stop(self) -> None:
        if self.folder is not None:
            _run([_bin("pg_ctl"), "-D", str(self.folder / "data"), "-m", "immediate", "-w", "stop"])
            shutil.rmtree(self.folder, ignore_errors=True)


def _bin(name: str) -> str:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    if not found:
        raise RuntimeError(f"PostgreSQL's {name} not found in /usr/lib/postgresql/*/bin: install Debian's "
                           "`postgresql` (apt-get install postgresql) or run scripts/test.sh, which does")
    return found[-1]


def _run(command: list[str]) -> None:
    if os.geteuid() == 0:
        command = ["runuser", "-u", UNPRIVILEGED, "--", *command]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed ({result.returncode}):\n{result.stdout}{result.stderr}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_cluster() -> Cluster:
    """The cluster of ``HYDROFDI_TEST_POSTGRES_URL``, else a new one started in a temporary folder."""
    if os.environ.get(URL_VARIABLE):
        return Cluster(os.environ[URL_VARIABLE], None)
    folder = Path(tempfile.mkdtemp(prefix="hydrofdi-pg-"))
    folder.chmod(0o755)
    if os.geteuid() == 0:
        shutil.chown(folder, UNPRIVILEGED)
    user = UNPRIVILEGED if os.geteuid() == 0 else os.environ.get("USER", "postgres")
    port = _free_port()
    data = folder / "data"
    _run([_bin("initdb"), "-D", str(data), "-U", user, "-A", "trust", "-E", "UTF8", "--no-sync"])
    options = f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=200"
    _run([_bin("pg_ctl"), "-D", str(data), "-l", str(folder / "log"), "-o", options, "-w", "start"])
    return Cluster(f"postgresql://{user}@127.0.0.1:{port}/postgres", folder)


def fresh_database(cluster: Cluster) -> str:
    """A new, empty database in ``cluster``: its URL."""
    name = "t_" + uuid.uuid4().hex[:12]
    engine = sa.create_engine(cluster.url.replace("postgresql://", "postgresql+psycopg://", 1),
                              isolation_level="AUTOCOMMIT")
    with engine.connect() as connection:
        connection.execute(sa.text(f'CREATE DATABASE "{name}"'))
    engine.dispose()
    return cluster.url.rsplit("/", 1)[0] + "/" + name
