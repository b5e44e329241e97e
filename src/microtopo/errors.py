"""The microtopo exception tree.

Every error that microtopo raises on purpose is a :class:`MicrotopoError`. Each subclass
also inherits the matching built-in exception, so ``except ValueError`` or
``except OSError`` in user code keeps working. Messages say what was wrong, what was got
and how to fix it; the command-line interface prints them as a single line and exits
with status 2.
"""

from __future__ import annotations

__all__ = [
    "FileFormatError",
    "InputError",
    "MicrotopoError",
    "MicrotopoIOError",
    "MissingDependencyError",
    "ResourceError",
]


class MicrotopoError(Exception):
    """Base class of every error raised by microtopo on purpose.

    Examples
    --------
    >>> import numpy as np, microtopo
    >>> try:
    ...     microtopo.extract(np.zeros((2, 3)))
    ... except ValueError as exc:  # an InputError is also a ValueError
    ...     print(type(exc).__name__, isinstance(exc, MicrotopoError))
    InputError True
    """


class InputError(MicrotopoError, ValueError):
    """Bad data or parameters: empty or degenerate clouds, non-finite values, absurd options."""


class FileFormatError(MicrotopoError, ValueError):
    """A file that cannot be parsed: unknown format, corrupt or truncated data, bad header."""


class MicrotopoIOError(MicrotopoError, OSError):
    """A file-system problem: missing input, unwritable or already existing output."""


class MissingDependencyError(MicrotopoError, ImportError):
    """An optional dependency is needed but not installed; the message gives the install line."""


class ResourceError(MicrotopoError, MemoryError):
    """A job would need more memory than is available; the message gives the size and the fix."""
