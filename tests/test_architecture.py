"""The package's layers hold: no package uses another's private names.

The layers themselves (which package may import which) are import-linter contracts in
``pyproject.toml``, checked by ``lint-imports`` in ``.ci/run`` and here when it is
installed. This test adds what import-linter does not check: an import from another
package names only its public modules and names (the top-level private modules such as
``microtopo._atomic`` are the shared private layer, open to every package).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import microtopo

SRC = Path(microtopo.__file__).parent


def _package_of(parts: tuple[str, ...]) -> str:
    """The package (first component below microtopo) a module path belongs to."""
    return parts[0] if parts else ""


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _imports(path: Path) -> list[tuple[int, tuple[str, ...], list[str]]]:
    """(line, imported module's components below microtopo, imported names) of a file."""
    rel = path.relative_to(SRC).with_suffix("").parts
    here = rel[:-1]  # the package a relative import starts from (of a module or __init__)
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)] if node.level > 1 else here
                target = (*base, *(node.module.split(".") if node.module else ()))
            elif node.module and node.module.split(".")[0] == "microtopo":
                target = tuple(node.module.split(".")[1:])
            else:
                continue
            found.append((node.lineno, target, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "microtopo":
                    found.append((node.lineno, tuple(alias.name.split(".")[1:]), []))
    return found


def private_cross_package_imports() -> list[str]:
    """Every import of another package's private module or name, as ``file:line: what``."""
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).with_suffix("").parts
        own = _package_of(rel) if len(rel) > 1 else rel[0]
        for line, target, names in _imports(path):
            if not target or _package_of(target) == own:
                continue
            if len(target) == 1 and _private(target[0]):
                continue  # microtopo._atomic, ._jit, ...: the shared private layer
            modules = [p for p in target[1:] if _private(p)]
            where = f"{path.relative_to(SRC.parent)}:{line}"
            if modules:
                bad.append(f"{where}: microtopo.{'.'.join(target)}")
            elif len(target) >= 1:
                # ``from ..pkg import _name`` (a private module or name of another package)
                for name in names:
                    if _private(name):
                        bad.append(f"{where}: {name} from microtopo.{'.'.join(target)}")
    return bad


def test_no_package_imports_another_packages_private_names() -> None:
    bad = private_cross_package_imports()
    assert not bad, "private names used across packages:\n" + "\n".join(bad)


def test_the_layers_hold() -> None:
    pytest.importorskip("importlinter", reason="import-linter (the test extra) not installed")
    root = SRC.parent.parent
    if not (root / "pyproject.toml").exists():
        pytest.skip("not a source checkout (the contracts live in pyproject.toml)")
    code = "import sys, importlinter.cli as c; sys.exit(c.lint_imports(no_cache=True))"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
