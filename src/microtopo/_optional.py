"""Optional dependencies: imported when used, else one error with the install command."""

from __future__ import annotations

import importlib
from typing import Any

from .errors import MissingDependencyError

__all__ = ["import_optional"]


def import_optional(name: str, hint: str, *, needed_by: str | None = None) -> Any:
    """Import the optional module ``name``, or raise MissingDependencyError saying who
    needs it and the install line ``hint``.

    Examples
    --------
    >>> import_optional("json", "it ships with Python").__name__
    'json'
    """
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        who = f"{needed_by} needs {name}" if needed_by else f"{name} is needed"
        raise MissingDependencyError(
            f"{who}, which is not installed ({exc}); install it with: {hint}"
        ) from None
