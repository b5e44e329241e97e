"""Progress reporting: a bar on a terminal, log lines elsewhere, nothing with ``quiet``."""

from __future__ import annotations

import logging
import sys
import time
from typing import TextIO

log = logging.getLogger("microtopo")

__all__ = ["BarAwareHandler", "Progress"]

#: The bar on the terminal now (drawn and not finished), which log lines must clear first.
_active: Progress | None = None


class Progress:
    """Report the stages of a job.

    Parameters
    ----------
    total : int
        Number of stages the job will announce with :meth:`step`.
    quiet : bool
        Report nothing.
    stream : file, optional
        Where the bar goes (default ``sys.stderr``); a bar is drawn only on a terminal.

    Examples
    --------
    >>> p = Progress(2, quiet=True)
    >>> p.step("reading"); p.step("writing"); p.done()
    """

    def __init__(self, total: int, *, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.total = max(int(total), 1)
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.count = 0
        self.start = time.perf_counter()
        self.line = ""

    def step(self, label: str) -> None:
        """Announce that the next stage, ``label``, begins."""
        self.count = min(self.count + 1, self.total)
        if self.quiet:
            return
        if self.tty:
            width = 24
            filled = int(width * (self.count - 1) / self.total)
            bar = "#" * filled + "-" * (width - filled)
            elapsed = time.perf_counter() - self.start
            self.line = f"[{bar}] {self.count}/{self.total} {label:<32.32} {elapsed:6.1f}s"
            self.stream.write("\r" + self.line)
            self.stream.flush()
            global _active
            _active = self
        else:
            log.info("[%d/%d] %s", self.count, self.total, label)

    def done(self) -> None:
        """Finish the bar."""
        if self.quiet or not self.tty:
            return
        elapsed = time.perf_counter() - self.start
        bar = "#" * 24
        self.stream.write(f"\r[{bar}] {self.total}/{self.total} {'done':<32} {elapsed:6.1f}s\n")
        self.stream.flush()
        global _active
        if _active is self:
            _active = None

    def redraw(self) -> None:
        """Draw the bar again (after a log line took its place)."""
        self.stream.write("\r" + self.line)
        self.stream.flush()


class BarAwareHandler(logging.StreamHandler):
    """A log handler for the terminal: a log line clears the progress bar, is printed
    above it, and the bar is drawn again below (instead of the two running together)."""

    def emit(self, record: logging.LogRecord) -> None:
        bar = _active
        if bar is None or bar.stream is not self.stream:
            super().emit(record)
            return
        self.stream.write("\r\033[K")  # clear the bar's line
        super().emit(record)
        bar.redraw()
