"""The ``microtopo`` command: a thin shell over the library.

One module per subcommand; each defines ``HELP`` (its one line in ``microtopo --help``),
``add_parser(subparsers)`` and ``run(args) -> int``, and imports the heavy parts of the
library only inside ``run``; only the subcommand named on the command line is built in
full, so ``microtopo --help`` imports no numpy, numba or matplotlib. Errors raised on purpose
(:class:`~microtopo.errors.MicrotopoError`) print one line and exit with status 2; any other
failure prints one line with the path of a log holding the traceback and exits with 1.
SIGINT and SIGTERM interrupt a run cleanly (temporary outputs removed, previous outputs
kept; :mod:`microtopo._signals`): one line, exit status 130 or 143. An output that is an
input, or a folder holding one, is refused before any work.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import logging
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Sequence
from typing import NoReturn

from .._progress import BarAwareHandler
from .._version import __version__
from ..errors import MicrotopoError
from ._common import WARM_UP_THREAD

SUBCOMMANDS = (
    "classify",
    "demo",
    "evaluate",
    "extract",
    "features",
    "info",
    "parameters",
    "synth",
    "train",
)

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2

#: The cyclic garbage collector's thresholds for a command (Python's default: 700, 10,
#: 10). Importing numba and loading its cached kernels makes hundreds of thousands of
#: long-lived objects, which the default thresholds traverse again and again: ~300
#: collections, 0.3-0.6 s of an ``extract`` (measured, ``benchmarks/results.md``); with
#: these, 2 collections (the maps are freed by reference counting either way).
GC_THRESHOLDS = (100_000, 50, 1000)

#: Threads of the BLAS library (OpenBLAS in numpy's and scipy's wheels) in a command,
#: unless the environment sets them: the command's parallel work is its own (kernels in
#: bands, files written on all cores), and BLAS's threads, which spin while they wait,
#: made the small products it does (a (N, 3) x (3, 3) pose, projections) up to 30x slower
#: beside that work or another job: 0.35 s against 0.013 s for 1 M points; ``demo``
#: 0.5-0.7 s less CPU with one thread (measured, ``benchmarks/results.md``).
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (and exit with status 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser: the subcommands in ``commands`` (default: all) with all their
    options, the others with their one-line help only (what ``microtopo --help`` shows;
    some subcommands import parts of the library to list their choices)."""
    parser = _Parser(
        prog="microtopo",
        description="Extract, enhance and classify the micro-topography of 3D scans.",
    )
    parser.add_argument("--version", action="version", version=f"microtopo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        module = importlib.import_module(f".{name}", __name__)
        if commands is None or name in commands:
            module.add_parser(sub)
        else:
            sub.add_parser(name, help=module.HELP)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named on the command line (the first word that is not an option)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in SUBCOMMANDS else None


def _setup_logging(args: argparse.Namespace) -> None:
    level = logging.WARNING if getattr(args, "quiet", False) else logging.INFO
    if getattr(args, "verbose", False):
        level = logging.DEBUG
    logger = logging.getLogger("microtopo")
    logger.handlers.clear()
    handler = BarAwareHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.addFilter(lambda record: record.threadName != WARM_UP_THREAD)
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False


def _one_line(text: object) -> str:
    """``text`` on one line (messages quoting file contents may hold line breaks)."""
    return " ".join(str(text).splitlines())


def _check_inputs_kept(args: argparse.Namespace) -> None:
    """Refuse an output (``-o``, ``OUTDIR``) that is a file the command reads or a folder
    holding one: the inputs named, and what a folder input stands for (a data set's
    surfaces wherever ``dataset.json`` puts them, a maps folder's files), links followed."""
    from .._atomic import check_inputs_kept

    output = getattr(args, "output", None) or getattr(args, "outdir", None)
    inputs = [getattr(args, k, None) for k in ("input", "dataset", "model")]
    if isinstance(output, str):
        named = [i for i in inputs if isinstance(i, str)]
        read = [_files_read(i) for i in named]
        check_inputs_kept(
            output, [f for files, _ in read for f in files], listed=[i for _, i in read if i]
        )


def _files_read(path: str) -> tuple[list[str], str | None]:
    """``path`` and, for a folder, the files a command reads from it; and the folder when
    it is a maps folder, which an output must not go into (it is one run's output: a file
    added there is lost to the next ``extract --overwrite`` of it)."""
    from pathlib import Path

    folder = Path(path)
    if not folder.is_dir():
        return [path], None
    if (folder / "metadata.json").is_file():  # a folder of maps (features, classify)
        return [path, *(str(p) for p in folder.iterdir())], path
    from ..learn import dataset_surfaces

    try:
        surfaces = dataset_surfaces(folder)
    except MicrotopoError:  # not a data set: the command itself says what is wrong
        return [path], None
    return [path, str(folder / "dataset.json"), *(str(s.path) for s in surfaces)], None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Run as the command (``argv`` None: the process's own arguments), it first raises the
    garbage collector's thresholds (:data:`GC_THRESHOLDS`) for the rest of the process,
    gives BLAS one thread (:data:`BLAS_THREADS`, before numpy is loaded; a value the
    environment sets is kept), ``extract`` and ``demo`` load their kernels on a thread
    while the input is read
    (:func:`~microtopo.cli._common.warm_extraction`), and the heap is frozen as the
    command ends (``gc.freeze``: the interpreter's last collection, at exit, would
    traverse every object alive, numba's and LLVM's above all, 0.3-0.5 s); a caller
    passing ``argv`` (tests, notebooks) keeps its own settings and gets no thread that
    outlives the call.
    """
    from .._signals import exit_status, interrupts_raise

    own_process = argv is None
    if own_process:
        gc.set_threshold(*GC_THRESHOLDS)
        for name, value in BLAS_THREADS.items():
            os.environ.setdefault(name, value)

    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_of(argv)
    parser = build_parser([] if command is None else [command])
    args = parser.parse_args(argv)
    args.own_process = own_process
    _setup_logging(args)
    name = f"microtopo {args.command}"
    try:
        with interrupts_raise():
            _check_inputs_kept(args)
            status = int(args.func(args))
        if own_process:  # the process ends here
            gc.freeze()
        return status
    except MicrotopoError as exc:
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        signame = getattr(exc, "name", "SIGINT")
        print(f"{name}: interrupted by {signame}; no partial output left", file=sys.stderr)
        return exit_status(exc)
    except Exception as exc:  # an internal fault: keep the traceback, show one line
        with tempfile.NamedTemporaryFile(
            "w",
            prefix=f"microtopo-{time.strftime('%Y%m%d-%H%M%S')}-",
            suffix=".log",
            delete=False,
        ) as fh:
            traceback.print_exc(file=fh)
        print(
            f"{name}: internal error: {type(exc).__name__}: {_one_line(exc)} "
            f"(traceback in {fh.name}; please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
