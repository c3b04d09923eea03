"""Statistical detectors on observer residuals (thesis §7.4; Wald, Page, Siegmund).

=====================  ==========================================================
``"thesis-sprt"``      :class:`ThesisSPRT`: eqs. 7.25/7.26 and the thesis's rule,
                       verbatim, to reproduce Figs. 8.7-8.18 (not a sound test)
``"sprt"``             :class:`WaldSPRT`: correctly oriented, restarted SPRT
``"cusum"``            :class:`Cusum`: two-sided Page CUSUM, h from a false-alarm rate
``"variance-cusum"``   :class:`VarianceCusum`: CUSUM for a variance increase
=====================  ==========================================================

Coloured residuals are prewhitened first: :func:`calibrate`,
:func:`calibrated_detector`. :class:`BlockChannel` (``block_cusum.py``) runs two
CUSUMs on block means and block RMS: the default monitor's test.
"""

from .base import DECISION_TEXT, Detector, DetectorResult, DetectorTrace
from .calibrate import Calibration, Prewhitener, calibrate, calibrated_detector
from .cusum import Cusum, VarianceCusum
from .block_cusum import BlockCalibration, BlockChannel, calibrate_blocks
from .sprt import THESIS_SPRT_RIG, THESIS_SPRT_SIM, ThesisSPRT, WaldSPRT
from .theory import (
    siegmund_arl, solve_threshold, solve_variance_threshold, sprt_asn, sprt_false_alarm_rate,
    sprt_oc, two_sided_arl, variance_cusum_arl,
)

__all__ = [
    "BlockCalibration", "BlockChannel", "DECISION_TEXT", "THESIS_SPRT_RIG", "THESIS_SPRT_SIM", "Calibration",
    "Cusum", "Detector", "DetectorResult", "DetectorTrace", "Prewhitener", "ThesisSPRT",
    "VarianceCusum", "WaldSPRT", "calibrate", "calibrate_blocks", "calibrated_detector",
    "siegmund_arl", "solve_threshold", "solve_variance_threshold",
    "sprt_asn", "sprt_false_alarm_rate", "sprt_oc", "two_sided_arl", "variance_cusum_arl",
]
