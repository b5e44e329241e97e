"""The progress bar on a terminal: redrawn in place, log lines printed above it."""

from __future__ import annotations

import io
import logging

from microtopo._progress import BarAwareHandler, Progress


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_line_clears_the_bar_and_the_bar_comes_back_below() -> None:
    term = FakeTerminal()
    logger = logging.getLogger("microtopo.test-progress")
    logger.propagate = False
    handler = BarAwareHandler(term)
    handler.setFormatter(logging.Formatter("%(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        bar = Progress(3, stream=term)
        bar.step("reading")
        logger.info("12 points")
        bar.step("writing")
        bar.done()
    finally:
        logger.removeHandler(handler)
    text = term.getvalue()
    first = text.index("reading")
    assert text.index("\r\033[K12 points\n") > first  # the bar's line cleared, then the log
    after = text[text.index("12 points\n") + len("12 points\n") :]
    assert after.startswith("\r[") and "reading" in after.split("\r")[1]  # redrawn below
    assert "3/3 done" in text.rsplit("\r", 1)[1] and text.endswith("s\n")  # finished in place
    assert "\n" not in text[: text.index("\r\033[K")]  # drawn in place, not appended


def test_not_a_terminal_logs_lines_and_draws_nothing() -> None:
    stream = io.StringIO()
    bar = Progress(2, stream=stream)
    bar.step("reading")
    bar.done()
    assert stream.getvalue() == ""
