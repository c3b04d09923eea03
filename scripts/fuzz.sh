#!/usr/bin/env bash
# The fuzz harness at length: MCAP bytes, monitor batches, detector options, ingest messages.
#   ./scripts/fuzz.sh [EXAMPLES_PER_TARGET, default 20000]
# The test suite runs the same targets with 500 examples each (tests/fuzz/conftest.py).
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate 2>/dev/null || { echo "run ./scripts/test.sh once first (it makes .venv)"; exit 2; }
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.venv/numba-cache}"
HYDROFDI_FUZZ_EXAMPLES="${1:-20000}" python -m pytest -q -p no:cacheprovider tests/fuzz
