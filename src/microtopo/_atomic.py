"""Write outputs under a temporary name and rename them into place when complete.

A failed or interrupted job therefore leaves either the previous outputs or none, never a
half-written file or folder under the final name. Existing outputs are replaced only when
``overwrite=True``.

Temporary names are hidden and say whose they are: ``.NAME.partial-HOST-PID-XXXX`` (the
output being written), ``.NAME.old-HOST-PID-XXXX`` (the previous output, for the instant of
the swap). A job that fails or is interrupted (SIGINT, SIGTERM: see
:mod:`microtopo._signals`) removes its own; one killed outright (SIGKILL, out of memory)
cannot, and the next job writing ``NAME`` removes those of processes of this host that no
longer run (:func:`remove_stale`), putting back previous outputs that a kill caught between
the two renames of the swap. File-system errors (a full disk, a read-only folder) raise
:class:`~microtopo.errors.MicrotopoIOError` naming the output and the reason.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import shutil
import socket
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from ._signals import signals_deferred
from .errors import MicrotopoError, MicrotopoIOError

log = logging.getLogger("microtopo")

__all__ = [
    "atomic_file",
    "atomic_output_dir",
    "check_inputs_kept",
    "check_output_dir",
    "check_output_file",
    "io_error",
    "remove_stale",
    "temp_prefix",
]

_REASONS = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EROFS: "the file system is read-only",
}


def io_error(action: str, path: str | os.PathLike[str], exc: OSError) -> MicrotopoIOError:
    """A one-line :class:`MicrotopoIOError` for an ``OSError`` met while doing ``action``
    (``"write"``, ``"read"``...) on ``path``."""
    code = exc.errno if isinstance(exc.errno, int) else -1
    reason = _REASONS.get(code) or exc.strerror or str(exc)
    name = errno.errorcode.get(code)
    detail = ", ".join(str(x) for x in (name, exc.filename) if x)
    fix = {
        errno.ENOSPC: "free space there or choose another output",
        errno.EDQUOT: "free space there or choose another output",
        errno.EROFS: "choose an output on a writable file system",
    }.get(
        code,
        "check the path and its permissions"
        + ("" if action == "read" else ", or choose another output"),
    )
    return MicrotopoIOError(
        f"cannot {action} {path}: {reason}{f' ({detail})' if detail else ''}; {fix}"
    )


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9.]", "_", socket.gethostname()) or "host"


def temp_prefix(stem: str) -> str:
    """``stem`` + ``HOST-PID-``: the prefix of a temporary name of this process."""
    return f"{stem}{_host()}-{os.getpid()}-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, but belongs to someone else
        return True
    return True


def _stale(parent: Path, stem: str) -> list[Path]:
    """Entries of ``parent`` named by :func:`temp_prefix` (``stem``) for processes of this
    host that no longer run."""
    pattern = re.compile(re.escape(stem) + r"(?P<host>[^-]+)-(?P<pid>\d+)-[^-]+")
    host = _host()
    try:
        names = sorted(os.listdir(parent))
    except OSError:
        return []
    out = []
    for name in names:
        m = pattern.fullmatch(name)
        if m and m["host"] == host and not _alive(int(m["pid"])):
            out.append(parent / name)
    return out


def remove_stale(parent: Path, stem: str) -> list[Path]:
    """Remove what killed jobs left in ``parent`` under names made with ``stem``; returns
    the removed paths."""
    removed = _stale(parent, stem)
    for path in removed:
        log.info("removing %s, left by an interrupted job", path)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()
    return removed


def _recover(out: Path) -> None:
    """Clean up after jobs killed while writing ``out``: previous outputs caught between
    the two renames of a swap go back in place; temporary folders are removed."""
    parent = out.absolute().parent
    for old in _stale(parent, f".{out.name}.old-"):
        kept = old / out.name
        if not out.exists() and kept.is_dir():
            log.warning("putting back %s, left aside by an interrupted job", out)
            with contextlib.suppress(OSError):
                os.replace(kept, out)
    remove_stale(parent, f".{out.name}.old-")
    remove_stale(parent, f".{out.name}.partial-")


#: Characters the temporary name adds to an output's name (".NAME.partial-HOST-PID-XXXXXXXX").
_TEMP_NAME_EXTRA = len(".partial-") + 1 + 24 + 16


def _check_path(path: str | os.PathLike[str]) -> Path:
    """Refuse, before any work, an output path that cannot be written: empty, a dangling
    link, a name too long for its folder's file system or a path too long for the system
    (with the temporary name)."""
    if not str(os.fspath(path)).strip():
        raise MicrotopoIOError("the output path is empty; give a folder or file name with -o")
    out = Path(path)
    if out.name in ("", ".", ".."):  # "-o ." has no name of its own to rename
        out = Path(os.path.realpath(out))
    parent = out.absolute().parent
    try:
        path_max = os.pathconf("/", "PC_PATH_MAX")
    except (OSError, ValueError):
        path_max = 4096
    size = len(os.fsencode(str(out.absolute()))) + _TEMP_NAME_EXTRA
    if size >= path_max:  # before any look at it: the system refuses such paths outright
        raise MicrotopoIOError(
            f"output path {str(out)[:40]}...{str(out)[-20:]} is {size - _TEMP_NAME_EXTRA} bytes "
            f"long; this system allows {path_max} per path (microtopo needs {_TEMP_NAME_EXTRA} "
            "more for the temporary name): choose a shorter output path"
        )
    try:
        name_max = os.pathconf(parent if parent.is_dir() else "/", "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    if len(os.fsencode(out.name)) + _TEMP_NAME_EXTRA > name_max:
        raise MicrotopoIOError(
            f"output name {out.name[:40]}... is {len(os.fsencode(out.name))} bytes long; this "
            f"file system allows {name_max} per name (microtopo needs {_TEMP_NAME_EXTRA} more "
            "for the temporary name): choose a shorter output name"
        )
    if out.is_symlink() and not out.exists():
        raise MicrotopoIOError(
            f"output {out} is a link to {os.readlink(out)}, which does not exist (or is a link "
            "loop); remove the link or choose another output"
        )
    return out


def check_output_dir(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Validate that ``path`` can become an output folder; returns it as a Path.

    An existing non-empty folder is refused unless ``overwrite``; a file in the way is
    always refused. What killed jobs left beside ``path`` is cleaned up first.
    """
    out = _check_path(path)
    parent = out.absolute().parent
    if parent.is_dir():
        _recover(out)
    if out.exists() and not out.is_dir():
        raise MicrotopoIOError(f"output {out} exists and is not a folder; choose another -o path")
    try:
        non_empty = out.is_dir() and any(out.iterdir())
    except OSError as exc:
        raise io_error("look into the output folder", out, exc) from None
    if non_empty and not overwrite:
        raise MicrotopoIOError(
            f"output folder {out} already exists and is not empty; "
            "pass --overwrite (overwrite=True) to replace it, or choose another folder"
        )
    _check_parent(out, parent, "create")
    return out


def _check_parent(out: Path, parent: Path, action: str) -> None:
    if not parent.is_dir():
        what = "is a file, not a folder" if parent.exists() else "does not exist"
        raise MicrotopoIOError(f"cannot {action} {out}: its parent {parent} {what}")
    if not os.access(parent, os.W_OK):
        raise MicrotopoIOError(f"cannot {action} {out}: its parent folder {parent} is not writable")


def check_inputs_kept(
    output: str | os.PathLike[str],
    inputs: list[str | os.PathLike[str]],
    *,
    listed: Sequence[str | os.PathLike[str]] = (),
) -> None:
    """Refuse an output that is one of the ``inputs`` or a folder holding one: replacing it
    (``--overwrite``) would destroy the input; and one inside a ``listed`` folder (an input
    folder of maps: one run's output, whose next ``--overwrite`` would take the file with
    it). Links are followed."""
    out = Path(os.path.realpath(output))  # realpath: a link loop is not an error here
    for src in inputs:
        s = Path(os.path.realpath(src))
        if s == out or out in s.parents:
            raise MicrotopoIOError(
                f"the output {output} would replace the input {src}; choose an output that is "
                "neither the input nor a folder holding it"
            )
    for folder in listed:
        if Path(os.path.realpath(folder)) in out.parents:
            raise MicrotopoIOError(
                f"the output {output} lies inside the input maps folder {folder} (the next "
                "extract --overwrite of it would delete it); choose an output outside it"
            )


@contextlib.contextmanager
def atomic_output_dir(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``.

    On any exception the temporary folder is removed and ``path`` is left as it was; an
    ``OSError`` (a full disk...) becomes a :class:`MicrotopoIOError`.
    """
    out = check_output_dir(path, overwrite=overwrite)
    parent = out.absolute().parent
    old: list[Path] = []
    made: list[Path] = []  # the temporary folder, once made

    def discard() -> None:
        for folder in made:
            shutil.rmtree(folder, ignore_errors=True)

    try:
        # the folder is made and known to the cleanup at once: an interruption just after
        # mkdtemp (a loaded machine descheduling the job there) left it behind
        with signals_deferred():
            try:
                made.append(
                    Path(tempfile.mkdtemp(prefix=temp_prefix(f".{out.name}.partial-"), dir=parent))
                )
            except OSError as exc:
                raise io_error("write", out, exc) from None
        yield made[0]
        with signals_deferred():  # an interruption waits until the swap is done
            _swap(made[0], out, old, overwrite=overwrite)
    except MicrotopoError:
        discard()
        raise
    except OSError as exc:
        discard()
        raise io_error("write", out, exc) from exc
    except BaseException:
        discard()
        raise
    finally:
        for folder in old:
            shutil.rmtree(folder, ignore_errors=True)


def _swap(tmp: Path, out: Path, old: list[Path], *, overwrite: bool) -> None:
    """Rename ``tmp`` to ``out``; a previous ``out`` is first moved into a new folder,
    appended to ``old`` (to be removed).

    ``overwrite`` is checked again here, at the moment of the swap: an ``out`` that another
    run completed while this one was working is not replaced without it (of two concurrent
    runs to one folder, one wins and the other fails with a message, never both "succeed").
    """
    if out.exists():
        if not overwrite and (not out.is_dir() or any(out.iterdir())):
            raise _appeared(out)
        aside = Path(tempfile.mkdtemp(prefix=temp_prefix(f".{out.name}.old-"), dir=tmp.parent))
        old.append(aside)
        os.replace(out, aside / out.name)
        try:
            os.replace(tmp, out)
        except BaseException:
            os.replace(aside / out.name, out)  # put the previous outputs back
            raise
    else:
        try:
            os.replace(tmp, out)
        except OSError as exc:  # created and filled between the check and the rename
            if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
                raise _appeared(out) from None
            raise
    os.chmod(out, 0o777 & ~_umask())


def _appeared(out: Path, what: str = "output folder") -> MicrotopoIOError:
    return MicrotopoIOError(
        f"{what} {out} was written by another run while this one was working; it was "
        "kept and this run's outputs were discarded: pass --overwrite to replace it, or "
        f"choose another {what.split()[-1]}"
    )


def _place_new(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` to ``out`` only if ``out`` does not exist, checked at that moment (a
    hard link fails on an existing name): of two runs writing one new file, the second
    fails instead of replacing the first one's file."""
    try:
        os.link(tmp, out)
    except FileExistsError:
        raise _appeared(out, "output file") from None
    except OSError as exc:  # a file system without hard links: check, then rename
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK, errno.EXDEV):
            raise
        if out.exists():
            raise _appeared(out, "output file") from None
        os.replace(tmp, out)
    else:
        tmp.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_file(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Validate that ``path`` can become an output file; returns it as a Path."""
    out = _check_path(path)
    parent = out.absolute().parent
    if out.is_dir():
        raise MicrotopoIOError(f"cannot write {out}: it is a folder; give a file name")
    if out.exists() and not out.is_file():  # --overwrite would put a file in its place
        raise MicrotopoIOError(
            f"output {out} is not a regular file (a pipe, device or socket): microtopo writes "
            "files and would replace it; choose another output"
        )
    if out.exists() and not overwrite:
        raise MicrotopoIOError(
            f"{out} already exists; pass --overwrite (overwrite=True) to replace it"
        )
    _check_parent(out, parent, "write")
    return out


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary file name beside ``path``; on success it is renamed to ``path``.

    On any exception the temporary file is removed; an ``OSError`` becomes a
    :class:`MicrotopoIOError`.
    """
    out = check_output_file(path, overwrite=overwrite)
    parent = out.absolute().parent
    stem = f".{out.name}.partial-"
    remove_stale(parent, stem)
    try:
        fd, name = tempfile.mkstemp(prefix=temp_prefix(stem), dir=parent)
    except OSError as exc:
        raise io_error("write", out, exc) from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        if overwrite:
            os.replace(tmp, out)
        else:
            _place_new(tmp, out)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if isinstance(exc, OSError) and not isinstance(exc, MicrotopoError):
            raise io_error("write", out, exc) from exc
        raise


def check_readable(path: str | os.PathLike[str]) -> Path:
    """Return ``path`` as a Path, or raise MicrotopoIOError if it cannot be read as a file."""
    p = Path(path)
    try:
        if p.is_symlink() and not p.exists():
            raise MicrotopoIOError(
                f"input {p} is a link that leads nowhere (to a missing file, or a loop of "
                "links); check the path"
            )
        if not p.exists():
            raise MicrotopoIOError(f"input file {p} does not exist; check the path")
        if p.is_dir():
            raise MicrotopoIOError(
                f"input {p} is a folder, not a file; give the path of a point-cloud file"
            )
        if not p.is_file():  # a FIFO, a device, a socket: reading it could block forever
            raise MicrotopoIOError(
                f"input {p} is not a regular file (a pipe, device or socket); write the data "
                "to a file first and give its path"
            )
        if not os.access(p, os.R_OK):
            raise MicrotopoIOError(f"input file {p} is not readable; check its permissions")
    except OSError as exc:
        if isinstance(exc, MicrotopoIOError):
            raise
        raise MicrotopoIOError(f"cannot access input file {p}: {exc}") from exc
    return p
