"""Every docstring example of the public modules runs and passes."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import microtopo

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(microtopo.__path__, prefix="microtopo.")
    if not m.name.endswith("_kernels") and ".cli" not in m.name and "__main__" not in m.name
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    if name in NEED_EXAMPLES:  # a check that would pass for a module without any
        assert result.attempted > 0, f"{name} has public names but no example ran"


#: Public modules (no leading underscore, not a package ``__init__`` re-exporting its
#: submodules) with public names: each must hold at least one example.
NEED_EXAMPLES = [
    name
    for name in MODULES
    if not any(part.startswith("_") for part in name.split("."))
    and not hasattr(importlib.import_module(name), "__path__")
    and getattr(importlib.import_module(name), "__all__", None)
]


def test_the_example_check_covers_the_public_modules() -> None:
    assert len(NEED_EXAMPLES) >= 20 and "microtopo.outputs.maps" in NEED_EXAMPLES


def test_public_functions_have_examples() -> None:
    missing = []
    for name in (
        "read_points",
        "write_points",
        "fit_plane",
        "estimate_spacing",
        "rasterize",
        "extract",
        "masked_gaussian",
        "as_cloud",
    ):
        doc = getattr(microtopo, name).__doc__ or ""
        if ">>>" not in doc:
            missing.append(name)
    assert not missing, f"public functions without a runnable example: {missing}"
