#!/usr/bin/env bash
# Install everything the tests need on a fresh machine, then run them.
#   ./scripts/test.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."

# Headless Chromium for the browser tests (Debian's package; playwright downloads nothing).
if [ ! -x /usr/bin/chromium ]; then
    if [ "$(id -u)" = "0" ]; then
        apt-get update -qq && apt-get install -y -qq chromium >/dev/null
    else
        sudo apt-get update -qq && sudo apt-get install -y -qq chromium >/dev/null
    fi
fi

# Mosquitto for the MQTT tests (Debian's package; each test starts its own broker on a free port),
# openssl for the certificate of the TLS test's broker.
if { ! command -v mosquitto >/dev/null && [ ! -x /usr/sbin/mosquitto ]; } || ! command -v openssl >/dev/null; then
    if [ "$(id -u)" = "0" ]; then
        apt-get update -qq && apt-get install -y -qq mosquitto openssl >/dev/null
    else
        sudo apt-get update -qq && sudo apt-get install -y -qq mosquitto openssl >/dev/null
    fi
fi
export PATH="$PATH:/usr/sbin"

python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null
python -m pip install -q -e '.[test]'
# Byte-compiled as pip does for an installed wheel: an editable install has no .pyc, and
# where PYTHONDONTWRITEBYTECODE is set Python compiles hydrofdi's sources at every start
# (0.35 s of a 4 s `hydrofdi analyze`, issue 13).
python -m compileall -q server/hydrofdi >/dev/null
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.venv/numba-cache}"
python -m pytest "$@"
