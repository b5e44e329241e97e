"""Write outputs under a temporary name and rename them into place when complete.

A failed or interrupted job therefore leaves either the previous outputs or none, never a
half-written file or folder under the final name. Existing outputs are replaced only when
``overwrite=True``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..errors import MicrotopoIOError

__all__ = ["atomic_file", "atomic_output_dir", "check_output_dir"]


def check_output_dir(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Validate that ``path`` can become an output folder; returns it as a Path.

    An existing non-empty folder is refused unless ``overwrite``; a file in the way is
    always refused.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise MicrotopoIOError(f"output {out} exists and is not a folder; choose another -o path")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise MicrotopoIOError(
            f"output folder {out} already exists and is not empty; "
            "pass --overwrite (overwrite=True) to replace it, or choose another folder"
        )
    parent = out.absolute().parent
    if not parent.is_dir():
        raise MicrotopoIOError(f"cannot create {out}: its parent folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise MicrotopoIOError(f"cannot create {out}: its parent folder {parent} is not writable")
    return out


@contextlib.contextmanager
def atomic_output_dir(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``.

    On any exception the temporary folder is removed and ``path`` is left as it was.
    """
    out = check_output_dir(path, overwrite=overwrite)
    parent = out.absolute().parent
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    try:
        yield tmp
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            os.replace(out, old / out.name)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
        os.chmod(out, 0o777 & ~_umask())
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary file name beside ``path``; on success it is renamed to ``path``."""
    out = Path(path)
    if out.exists() and not overwrite:
        raise MicrotopoIOError(
            f"{out} already exists; pass --overwrite (overwrite=True) to replace it"
        )
    if not out.absolute().parent.is_dir():
        raise MicrotopoIOError(f"cannot write {out}: folder {out.absolute().parent} does not exist")
    fd, name = tempfile.mkstemp(prefix=f".{out.name}.partial-", dir=out.absolute().parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
