"""The docstring examples of the point readers and writers run and pass."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "microtopo.io",
    "microtopo.io._common",
    "microtopo.io._registry",
    "microtopo.io.numpy_formats",
    "microtopo.io.ply",
    "microtopo.io.xyz",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    assert result.attempted > 0
