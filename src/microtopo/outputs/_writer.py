"""The files of an output folder, written on all cores with progress per file.

Every writer of an output folder (single-scale maps, multi-scale stacks, out-of-core
tiles' previews) lists its files as jobs and runs them here: a thread per core, since the
TIFF codecs, zlib and the numpy rendering release the GIL. The bytes of each file do not
depend on the order the jobs run in.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from .._progress import Progress

__all__ = ["FileJobs", "JobKind"]

#: What a file is to the writing order (:meth:`FileJobs.run`).
JobKind = Literal["figure", "file", "preview"]
_ORDER: dict[str, int] = {"figure": 0, "file": 1, "preview": 2}

#: Seconds an interrupted run waits for the files being written to finish (their threads
#: are daemons: whatever is still running then dies with the process, and the temporary
#: folder is removed either way).
INTERRUPT_GRACE = 2.0


class FileJobs:
    """Files to write into the folder ``tmp``: ``add(name, write)``, then :meth:`run`.

    ``write(path)`` writes one file. :meth:`run` returns the names written (in the order
    they were added) and records each file's seconds in :attr:`seconds`.

    The files are begun in the order of their ``kind``, each kind in the order added: a
    figure first (one file that takes several times as long as any other: begun last, it
    would end alone on one core), then the full-size files, then the previews (a preview
    drawn from a value its full-size file computes, such as the hillshade, then finds it
    made instead of waiting for it on the other core). Measured on the 12.3 M-pixel maps:
    the writing 0.4-1 s faster than in the order added (benchmarks/results.md).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> jobs = FileJobs(pathlib.Path(tempfile.mkdtemp()))
    >>> jobs.add("a.txt", lambda p: p.write_text("a"))
    >>> jobs.run(quiet=True)
    ['a.txt']
    """

    def __init__(self, tmp: Path) -> None:
        self.tmp = Path(tmp)
        self.jobs: list[tuple[str, Callable[[Path], object], JobKind]] = []
        self.seconds: dict[str, float] = {}

    def add(self, name: str, write: Callable[[Path], object], kind: JobKind = "file") -> None:
        """Add the file ``name``, written by ``write(path)``; ``kind`` says when it is begun
        (see the class)."""
        self.jobs.append((name, write, kind))

    def run(self, *, quiet: bool = False, workers: int | None = None) -> list[str]:
        """Write every file (``workers`` threads, default one per core).

        The first error is raised once the files being written are finished, the rest not
        begun; an interruption (SIGINT, SIGTERM) waits at most :data:`INTERRUPT_GRACE`.
        """
        names = [name for name, _, _ in self.jobs]
        todo: queue.SimpleQueue[tuple[str, Callable[[Path], object]]] = queue.SimpleQueue()
        for name, write, _ in sorted(self.jobs, key=lambda job: _ORDER[job[2]]):  # stable
            todo.put((name, write))
        self.jobs = []
        done: queue.SimpleQueue[tuple[str, BaseException | None]] = queue.SimpleQueue()
        stop = threading.Event()

        def worker() -> None:
            while not stop.is_set():
                try:
                    name, write = todo.get_nowait()
                except queue.Empty:
                    return
                t0 = time.perf_counter()
                try:
                    write(self.tmp / name)
                except BaseException as exc:  # handed to the main thread
                    done.put((name, exc))
                    continue
                self.seconds[name] = time.perf_counter() - t0
                done.put((name, None))

        n_threads = max(1, min(len(names), workers or os.cpu_count() or 1))
        threads = [threading.Thread(target=worker, daemon=True) for _ in range(n_threads)]
        progress = Progress(len(names), quiet=quiet)
        for thread in threads:
            thread.start()
        try:
            for _ in names:
                while True:  # a timed wait, so that signals are handled promptly
                    try:
                        name, exc = done.get(timeout=0.5)
                        break
                    except queue.Empty:
                        continue
                if exc is not None:
                    raise exc
                progress.step(f"wrote {name}")
        except KeyboardInterrupt:
            stop.set()
            for thread in threads:
                thread.join(INTERRUPT_GRACE / n_threads)
            raise
        except BaseException:
            stop.set()
            for thread in threads:
                thread.join()
            raise
        progress.done()
        return names
