"""Fuzzing settings: a bounded run in the suite, a long one from ``scripts/fuzz.sh``.

``HYDROFDI_FUZZ_EXAMPLES`` sets the examples per target (default 500: the suite's
fuzz targets together run about 2000 cases in well under a minute here).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

EXAMPLES = int(os.environ.get("HYDROFDI_FUZZ_EXAMPLES", "500"))
settings.register_profile("hydrofdi", max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 500,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile("hydrofdi")
