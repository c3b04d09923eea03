"""Detectors by name: ``make_detector("cusum", h=4.0)``."""

from __future__ import annotations

import inspect
from typing import Any

from hydrofdi.errors import ParameterError

from .base import Detector
from .cusum import Cusum, VarianceCusum
from .sprt import ThesisSPRT, WaldSPRT

_CLASSES: dict[str, type[Detector]] = {
    cls.name: cls for cls in (ThesisSPRT, WaldSPRT, Cusum, VarianceCusum)
}

#: Registry keys, in a stable order.
DETECTOR_NAMES: tuple[str, ...] = tuple(_CLASSES)


def hyperparameter_names(name: str) -> tuple[str, ...]:
    """The hyperparameters the detector ``name`` accepts."""
    cls = _detector_class(name)
    return tuple(p for p in inspect.signature(cls.__init__).parameters if p != "self")


def _detector_class(name: str) -> type[Detector]:
    if name not in _CLASSES:
        raise ParameterError("detector", name, f"one of {', '.join(DETECTOR_NAMES)}")
    return _CLASSES[name]


def make_detector(name: str, **hyperparameters: Any) -> Detector:
    """A new detector ``name`` with the given hyperparameters (validated).

    Raises
    ------
    ParameterError
        Unknown name (the message lists :data:`DETECTOR_NAMES`), unknown
        hyperparameter (the message lists the allowed ones), or a value that
        is not allowed.
    """
    cls = _detector_class(name)
    allowed = hyperparameter_names(name)
    for key, value in hyperparameters.items():
        if key not in allowed:
            raise ParameterError(key, value, f"a hyperparameter of {name}: {', '.join(allowed)}")
    return cls(**hyperparameters)
