"""Every docstring example of the public modules runs and prints what it says."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import imuflow

MODULES = sorted(
    m.name
    for m in pkgutil.iter_modules(imuflow.__path__, "imuflow.")
    if not m.name.rsplit(".", 1)[-1].startswith("_") or m.name.endswith("__main__")
)


def test_public_modules_are_found():
    assert "imuflow.rotation" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    result = doctest.testmod(module, optionflags=flags, extraglobs={"np": importlib.import_module("numpy")})
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
