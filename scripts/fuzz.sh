#!/usr/bin/env bash
# The fuzz harness at length: MCAP bytes, monitor batches, detector options, ingest messages,
# and the hostile cases, each with its memory and time bound: decode bombs, many channels and
# empty chunks, log times at 2^63 and above (tests/fuzz), the full-size bombs as commands under
# an address-space cap (tests/io/test_mcap_bombs.py), idle sockets holding big messages and
# races of new ingest ids against the stream limit (tests/api).
#   ./scripts/fuzz.sh [EXAMPLES_PER_TARGET, default 20000]
# The test suite runs the same targets with 500 examples each (tests/fuzz/conftest.py).
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate 2>/dev/null || { echo "run ./scripts/test.sh once first (it makes .venv)"; exit 2; }
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.venv/numba-cache}"
HYDROFDI_FUZZ_EXAMPLES="${1:-20000}" python -m pytest -q -p no:cacheprovider tests/fuzz \
    tests/io/test_mcap_bombs.py tests/api/test_ingest_memory.py \
    "tests/api/test_api_limits.py::test_concurrent_new_ingest_ids_cannot_pass_the_stream_limit"
