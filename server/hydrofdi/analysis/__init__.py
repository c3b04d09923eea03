"""File analysis: a recording in, the monitor's verdict and its per-sample results out.

``analyze`` (what ``hydrofdi analyze`` and the upload endpoint run), ``results``
(the results as MCAP topics and CSV), ``traces`` (decimation for drawing),
``reproduce`` (thesis Ch. 8, every scenario).
"""

from hydrofdi.analysis.analyze import Analysis, analyze_file
from hydrofdi.analysis.results import write_results, write_results_csv, write_results_mcap

__all__ = ["Analysis", "analyze_file", "write_results", "write_results_csv", "write_results_mcap"]
