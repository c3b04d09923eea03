#!/usr/bin/env bash
# Install hydrofdi into ./.venv (once, and again only when pyproject.toml or the Python changes)
# and start the server with its built-in simulated rig; prints the page's URL once it answers.
#   ./scripts/run.sh [hydrofdi serve args, e.g. --port 8080]
set -euo pipefail
cd "$(dirname "$0")/.."

# The same stamp as scripts/test.sh writes (which installs a superset: the test extras), or
# this script's own; each is written last, so an install cut short is done again next time.
wanted="$({ cat pyproject.toml; python3 --version; } | sha256sum | cut -d' ' -f1)"
if [ -x .venv/bin/python ] && { [ "$(cat .venv/pyproject.sha256 2>/dev/null)" = "$wanted" ] \
        || [ "$(cat .venv/run.sha256 2>/dev/null)" = "$wanted" ]; }; then
    echo "hydrofdi: using the installed .venv"
else
    echo "hydrofdi: installing into .venv (the first time takes about a minute) ..."
    echo "hydrofdi:   1/3 creating the virtual environment .venv"
    python3 -m venv .venv
    echo "hydrofdi:   2/3 updating pip"
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    echo "hydrofdi:   3/3 installing hydrofdi and its dependencies (numpy, numba, FastAPI, mcap, ...)"
    .venv/bin/python -m pip install -q -e .
    echo "$wanted" > .venv/run.sha256
    echo "hydrofdi: installed"
fi
. .venv/bin/activate
# Byte-compiled as pip does for an installed wheel: an editable install has no .pyc, and
# where PYTHONDONTWRITEBYTECODE is set Python compiles hydrofdi's sources at every start
# (0.35 s of a 4 s `hydrofdi analyze`). Only changed sources are compiled again.
python -m compileall -q server/hydrofdi >/dev/null
echo "hydrofdi: starting the server (hydrofdi serve $*) ..."
# The URL the page answers at, from --host/--port as given (the serve defaults otherwise).
host=127.0.0.1 port=8000 prev=""
for arg in "$@"; do
    case "$prev" in --host) host="$arg" ;; --port) port="$arg" ;; esac
    case "$arg" in --host=*) host="${arg#--host=}" ;; --port=*) port="${arg#--port=}" ;; esac
    prev="$arg"
done
[ "$host" = "0.0.0.0" ] && host=127.0.0.1
url="http://$host:$port/"
hydrofdi serve "$@" &
server=$!
trap 'kill -TERM "$server" 2>/dev/null; wait "$server"' INT TERM
# Say where the page is once it answers (the first start compiles the kernels: up to a minute).
for _ in $(seq 1 600); do
    if python - "$url" <<'PY' 2>/dev/null; then
import sys, urllib.request
urllib.request.urlopen(sys.argv[1] + "api/health", timeout=1)
PY
        echo "hydrofdi: the page is at $url (Ctrl+C stops the server)"
        break
    fi
    kill -0 "$server" 2>/dev/null || break
    sleep 0.2
done
wait "$server"
