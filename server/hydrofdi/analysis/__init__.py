"""File analysis: a recording in, the monitor's verdict and its per-sample results out.

``analyze`` (what ``hydrofdi analyze`` and the upload endpoint run), ``results``
(the results as MCAP topics and CSV), ``traces`` (decimation for drawing),
``reproduce`` (thesis Ch. 8, every scenario), ``batch`` (fleets of recordings on Dask).

The names below are imported when first used: ``hydrofdi batch``'s own process, which
only hands files to its workers, and ``traces`` do not need the monitor and its
compiled kernels (1 s of imports).
"""

from __future__ import annotations

import importlib

_HOMES = {"Analysis": "analyze", "analyze_file": "analyze", "write_results": "results",
          "write_results_csv": "results", "write_results_mcap": "results"}

__all__ = list(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
