#!/usr/bin/env bash
# Install everything the tests need on a fresh machine, lint, then run the tests.
#   ./scripts/test.sh [pytest args]
# The venv is built once and built again only when pyproject.toml (or the Python) changes;
# numba's compiled kernels are kept under it. The tests run on two workers (pytest-xdist):
# pass `-n 0` to run them in this process, e.g. to stop at the first failure with `-x`.
# Exit code: pytest's when it fails, else 1 when ruff or mypy found something, else 0.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() {
    if [ "$(id -u)" = "0" ]; then "$@"; else sudo "$@"; fi
}

# Debian's packages: headless Chromium for the browser tests (playwright downloads nothing),
# Mosquitto for the MQTT tests (each test starts its own broker on a free port), openssl for
# the certificate of the TLS test's broker.
missing=()
[ -x /usr/bin/chromium ] || missing+=(chromium)
command -v mosquitto >/dev/null || [ -x /usr/sbin/mosquitto ] || missing+=(mosquitto)
command -v openssl >/dev/null || missing+=(openssl)
compgen -G "/usr/lib/postgresql/*/bin/pg_ctl" >/dev/null || missing+=(postgresql)
if [ "${#missing[@]}" -gt 0 ]; then
    as_root apt-get update -qq
    as_root apt-get install -y -qq "${missing[@]}" >/dev/null
fi
export PATH="$PATH:/usr/sbin"

# The stamp is written last: an install cut short is done again at the next start.
stamp=.venv/pyproject.sha256
wanted="$({ cat pyproject.toml; python3 --version; } | sha256sum | cut -d' ' -f1)"
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$wanted" ]; then
    python3 -m venv .venv
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    .venv/bin/python -m pip install -q -e '.[test]'
    echo "$wanted" > "$stamp"
fi
. .venv/bin/activate
# Byte-compiled as pip does for an installed wheel: an editable install has no .pyc, and
# where PYTHONDONTWRITEBYTECODE is set Python compiles hydrofdi's sources at every start
# (0.35 s of a 4 s `hydrofdi analyze`). Only changed sources are compiled again.
python -m compileall -q server/hydrofdi >/dev/null
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.venv/numba-cache}"

# Node and Foxglove's client library (tests/node) for the Foxglove live tests: Debian's nodejs
# and npm when missing, `npm ci` again only when the lock changes (its stamp written last).
command -v node >/dev/null && command -v npm >/dev/null || {
    as_root apt-get update -qq
    as_root apt-get install -y -qq nodejs npm >/dev/null
}
node_stamp=tests/node/node_modules/.lock.sha256
node_wanted="$({ cat tests/node/package-lock.json; node --version; } | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$node_stamp" 2>/dev/null)" != "$node_wanted" ]; then
    (cd tests/node && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
    echo "$node_wanted" > "$node_stamp"
fi

# PostgreSQL for the rig store's tests: a cluster of its own in a temporary folder, on a free
# port, as an unprivileged user (PostgreSQL refuses root), stopped at exit. The tests read its
# URL; without it they start one the same way (tests/postgres_cluster.py).
pg_bin="$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)"
pg_dir="$(mktemp -d /tmp/hydrofdi-pg-XXXXXX)"
chmod 755 "$pg_dir"
pg_user="$(id -un)"
as_pg() { "$@"; }
if [ "$(id -u)" = "0" ]; then
    pg_user=nobody
    chown "$pg_user" "$pg_dir"
    as_pg() { runuser -u "$pg_user" -- "$@"; }
fi
pg_port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
as_pg "$pg_bin/initdb" -D "$pg_dir/data" -U "$pg_user" -A trust -E UTF8 --no-sync >/dev/null
as_pg "$pg_bin/pg_ctl" -D "$pg_dir/data" -l "$pg_dir/log" -w start \
    -o "-p $pg_port -k $pg_dir -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=200" >/dev/null
stop_postgres() { as_pg "$pg_bin/pg_ctl" -D "$pg_dir/data" -m immediate -w stop >/dev/null || true; rm -rf "$pg_dir"; }
trap stop_postgres EXIT
export HYDROFDI_TEST_POSTGRES_URL="postgresql://$pg_user@127.0.0.1:$pg_port/postgres"

# Lint (configured in pyproject.toml). The tests run all the same, so that one run tells both.
lint=0
ruff check || lint=1
mypy || lint=1

tests=0
# worksteal: a worker that runs dry takes tests from the other (5 min 04 s here against 7 min 00 s
# with a module to a worker, which left one long browser module running alone at the end).
python -m pytest -n 2 --dist worksteal --durations=20 "$@" || tests=$?
if [ "$tests" -ne 0 ]; then
    exit "$tests"
fi
if [ "$lint" -ne 0 ]; then
    echo "tests passed, but ruff or mypy did not (see above)" >&2
    exit 1
fi
