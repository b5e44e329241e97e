"""Point sources of the out-of-core paths (``scale/_source.py``)."""

from __future__ import annotations

import pytest

from microtopo.scale._source import prefetched


def test_prefetched_keeps_order_raises_and_stops() -> None:
    closed = []

    def items(fail_at: int | None):
        try:
            for k in range(6):
                if k == fail_at:
                    raise OSError(f"bad item {k}")
                yield k
        finally:
            closed.append(True)

    assert list(prefetched(items(None))) == list(range(6))
    with pytest.raises(OSError, match="bad item 3"):
        list(prefetched(items(3)))
    for k in prefetched(items(None)):  # the caller stops early: the producer too
        if k == 1:
            break
    assert closed == [True, True, True]
