"""write_tiff from tiles encoded elsewhere (encode_tiles) is byte for byte write_tiff from
the tiles as arrays and from the whole map: every codec, float, integer and colour maps,
edge tiles, one-column maps (whose tiles as arrays used to be filtered along the wrong
axis by tifffile, a file that read back wrong)."""

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtopo.io.tiff import COMPRESSIONS, TILE, encode_tiles, read_tiff, write_tiff


class _Tiles:
    """A map as a TileSource: its tiles as arrays, or encoded by encode_tiles."""

    def __init__(self, values: np.ndarray, compression: str | None = None) -> None:
        self.values, self.compression = values, compression
        self.encoded = compression is not None
        self.rows, self.cols = values.shape[:2]
        self.channels = values.shape[2] if values.ndim == 3 else 1
        self.dtype = values.dtype

    def tiles(self, size: int) -> Iterator[Any]:
        for r0 in range(0, self.rows, size):
            band = self.values[r0 : r0 + size]
            if self.compression is not None:
                yield from encode_tiles(band, self.compression)
            else:
                for c0 in range(0, self.cols, size):
                    yield band[:, c0 : c0 + size]


def _maps(rng: np.random.Generator) -> dict[str, np.ndarray]:
    depth = rng.standard_normal((TILE + 37, 2 * TILE + 5))
    depth[rng.random(depth.shape) < 0.2] = np.nan
    return {
        "float64 with NaN, edge tiles": depth,
        "float32, one column": rng.standard_normal((TILE + 3, 1)).astype(np.float32),
        "float32, one row": rng.standard_normal((1, TILE + 9)).astype(np.float32),
        "int32 counts": rng.integers(0, 40, (TILE + 1, TILE - 7)).astype(np.int32),
        "int16 labels": rng.integers(-1, 5, (33, TILE + 2)).astype(np.int16),
        "uint8 hillshade": rng.integers(0, 255, (TILE + 3, 70)).astype(np.uint8),
        "uint8 colour": rng.integers(0, 255, (TILE + 11, TILE + 13, 3)).astype(np.uint8),
    }


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_pre_encoded_tiles_give_the_same_file(tmp_path: Path, compression: str) -> None:
    rng = np.random.default_rng(0)
    tags = [(33550, "d", 3, (0.5, 0.5, 0.0), True)]
    for k, (name, values) in enumerate(_maps(rng).items()):
        kwargs: dict[str, Any] = {"description": {"map": name}, "compression": compression}
        kwargs.update(extratags=tags, nodata=-1 if values.dtype.kind == "i" else None)
        write_tiff(tmp_path / f"{k}.a.tif", _Tiles(values), **kwargs)
        write_tiff(tmp_path / f"{k}.b.tif", _Tiles(values, compression), **kwargs)
        whole = tmp_path / f"{k}.c.tif"
        write_tiff(whole, values, **kwargs)
        a, b = (tmp_path / f"{k}.a.tif").read_bytes(), (tmp_path / f"{k}.b.tif").read_bytes()
        assert a == b, name
        assert whole.read_bytes() == a, name
        back, _ = read_tiff(tmp_path / f"{k}.b.tif")  # a one-column map read back wrong
        assert np.array_equal(back, values.astype(back.dtype), equal_nan=True), name


def test_a_band_taller_than_a_tile_row_is_cut_to_it() -> None:
    band = np.arange(3 * TILE * 4, dtype=np.float32).reshape(3 * TILE, 4)
    assert encode_tiles(band) == encode_tiles(band[:TILE])


@settings(max_examples=60, deadline=None)
@given(
    rows=st.integers(1, 9),
    cols=st.integers(1, 40),
    seed=st.integers(0, 2**32 - 1),
    specials=st.booleans(),
)
def test_the_float_predictor_is_tifffiles(rows: int, cols: int, seed: int, specials: bool) -> None:
    """encode_tiles' own floating-point predictor (ten times faster) gives the bytes of
    tifffile's (imagecodecs' ``floatpred_encode``): any width, NaN, infinities, signed
    zeros, subnormals, every bit pattern."""
    import tifffile

    from microtopo.io.tiff import _float_predictor

    rng = np.random.default_rng(seed)
    tile = rng.integers(0, 2**32, (rows, cols, 1), dtype=np.uint32).view(np.float32)
    if specials:
        pick = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e-45, -1e-40, 3.4e38], np.float32)
        tile = np.where(rng.random(tile.shape) < 0.5, rng.choice(pick, tile.shape), tile)
    tile = tile.astype(np.float32)
    before = tile.copy()
    ours = _float_predictor(tile)
    theirs = tifffile.TIFF.PREDICTORS[3](tile, axis=-2)
    assert ours.tobytes() == np.ascontiguousarray(theirs).tobytes()
    assert tile.tobytes() == before.tobytes()  # the input is left as it was
