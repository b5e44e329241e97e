"""Writing the outputs of an out-of-core extraction from the scratch grids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microtopo.scale._output import _Previewed
from microtopo.scale._store import DerivedGrid, RawGrid


@pytest.mark.parametrize("step", [1, 3, 7, 16])
def test_the_preview_is_taken_from_the_tiles_as_they_pass(tmp_path: Path, step: int) -> None:
    """The tiles are the grid's in TIFF order, and the preview kept on the way is every
    step-th row and column of the grid, whatever the phase of the bands."""
    rng = np.random.default_rng(0)
    values = rng.standard_normal((53, 41)).astype(np.float32)
    grid = RawGrid(tmp_path / "g.f32", 53, 41, np.float32)
    grid.write(0, values)
    negated = DerivedGrid(lambda x: -x, [grid], np.float32)
    for source, want in ((grid, values), (negated, -values)):
        previewed = _Previewed(source, step)
        tiles = list(previewed.tiles(16))
        expected = [
            want[r : r + 16, c : c + 16] for r in range(0, 53, 16) for c in range(0, 41, 16)
        ]
        assert len(tiles) == len(expected)
        for got, exp in zip(tiles, expected, strict=True):
            np.testing.assert_array_equal(got, exp)
        np.testing.assert_array_equal(previewed.preview(), want[::step, ::step])


def test_a_truncated_file_of_encoded_tiles_is_an_error_not_a_short_tiff(tmp_path: Path) -> None:
    """The client copies the tiles a worker encoded; a file that holds fewer bytes than
    the worker said (a truncated scratch file) stops the job instead of writing a TIFF
    whose tiles are cut."""
    import threading

    from microtopo.errors import MicrotopoError
    from microtopo.scale._output import _Encoded

    grid = RawGrid(tmp_path / "g.f32", 4, 4, np.float32)
    (tmp_path / "row").write_bytes(b"x" * 10)
    encoded = _Encoded(grid, iter([(str(tmp_path / "row"), [6, 6], None)]), threading.Event())
    tiles = encoded.tiles(512)
    assert next(tiles) == b"x" * 6
    with pytest.raises(MicrotopoError, match="fewer bytes than its encoded tiles"):
        next(tiles)
