"""Docstring examples that show numbers run, and give those numbers (doctest)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import hydrofdi


def _modules() -> list[str]:
    return sorted(m.name for m in pkgutil.walk_packages(hydrofdi.__path__, "hydrofdi."))


@pytest.mark.parametrize("name", _modules())
def test_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
