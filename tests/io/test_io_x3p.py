"""X3P output: round trip through SurfaceTopography's reader (the reference third-party
reader), units in metres, deterministic bytes, refusals, and ``extract --x3p``."""

from __future__ import annotations

import hashlib
import re
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import microtopo
from microtopo.cli import main
from microtopo.errors import InputError
from microtopo.io.x3p import write_x3p


def _surfacetopography_read(path: Path) -> tuple[np.ndarray, tuple[float, float], str]:
    """Heights (image order, NaN = missing), pixel sides and unit, as SurfaceTopography
    reads the file."""
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from SurfaceTopography import open_topography

        topo = open_topography(str(path)).default_channel.topography()
        heights = np.ma.filled(np.ma.asarray(topo.heights(), dtype=np.float64), np.nan)
        (nx, ny), (sx, sy) = topo.nb_grid_pts, topo.physical_sizes
        return heights.T[::-1], (sx / nx, sy / ny), str(topo.unit)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_round_trip_through_surfacetopography(tmp_path: Path, dtype: type) -> None:
    rng = np.random.default_rng(0)
    z: np.ndarray = rng.standard_normal((30, 47)).astype(dtype)
    z[3, 5] = z[29, 0] = np.nan
    path = write_x3p(tmp_path / "a.x3p", z, pixel_size=2.5, units="mm")
    heights, (dx, dy), unit = _surfacetopography_read(path)
    assert unit == "m"
    assert dx == pytest.approx(2.5e-3, rel=1e-12) and dy == pytest.approx(2.5e-3, rel=1e-12)
    assert heights.shape == z.shape
    assert np.array_equal(np.isnan(heights), np.isnan(z))  # row 0 stays at the top
    expected = (z * dtype(1e-3)).astype(np.float64)
    assert np.array_equal(heights[np.isfinite(z)], expected[np.isfinite(z)])


def test_checksums_and_determinism(tmp_path: Path) -> None:
    z = np.arange(12.0, dtype=np.float32).reshape(3, 4)
    a = write_x3p(tmp_path / "a.x3p", z, pixel_size=1.0, units="um")
    b = write_x3p(tmp_path / "b.x3p", z, pixel_size=1.0, units="um")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as zf:
        xml = zf.read("main.xml")
        data = zf.read("bindata/data.bin")
        checksum = zf.read("md5checksum.hex").decode()
    assert hashlib.md5(data).hexdigest().upper() in xml.decode()
    assert checksum.split()[0] == hashlib.md5(xml).hexdigest()
    assert np.array_equal(np.frombuffer(data, "<f4").reshape(3, 4), z[::-1] * np.float32(1e-6))
    assert re.search(r"<SizeX>4</SizeX><SizeY>3</SizeY>", xml.decode())


def test_unknown_unit_and_bad_input_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="metres"):
        write_x3p(tmp_path / "a.x3p", np.zeros((2, 2)), pixel_size=1.0, units=None)
    with pytest.raises(InputError, match="2D"):
        write_x3p(tmp_path / "a.x3p", np.zeros(4), pixel_size=1.0, units="mm")
    assert not (tmp_path / "a.x3p").exists()


def test_extract_x3p_writes_the_sl_surface_and_the_levelled_heights(tmp_path: Path) -> None:
    x = np.arange(120) * 0.5
    z = np.add.outer(0.01 * np.arange(90), np.sin(2 * np.pi * x / 6.0))
    src = tmp_path / "map.npy"
    np.save(src, z)
    out = tmp_path / "out"
    args = ["extract", str(src), "-o", str(out), "--pixel-size", "0.5", "--units", "um"]
    assert main([*args, "--cutoff", "12um", "--x3p", "-q"]) == 0
    topo, (dx, _), unit = _surfacetopography_read(out / "topography.x3p")
    depth, _, _ = _surfacetopography_read(out / "height.x3p")
    import tifffile

    t = tifffile.imread(out / "topography.tif")
    d = tifffile.imread(out / "depth.tif")
    assert unit == "m" and dx == pytest.approx(0.5e-6)
    assert np.allclose(topo, -t * np.float32(1e-6), rtol=0, atol=1e-15)
    assert np.allclose(depth, -d * 1e-6, rtol=1e-6, atol=0)  # the TIFF holds float32


def test_extract_x3p_without_a_unit_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    src = tmp_path / "cloud.npy"
    np.save(src, np.c_[g, np.zeros(len(g))])
    out = tmp_path / "out"
    assert main(["extract", str(src), "-o", str(out), "--sigma", "0.4", "--x3p", "-q"]) == 2
    assert not out.exists()


def test_x3p_of_a_height_map_reads_back_as_the_same_map(tmp_path: Path) -> None:
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    z = np.random.default_rng(4).standard_normal((20, 25))
    path = write_x3p(tmp_path / "m.x3p", z, pixel_size=0.25, units="um")
    hm = microtopo.read_height_map(path)
    assert hm.units == "m" and hm.pixel_size == pytest.approx(0.25e-6)
    assert np.allclose(hm.heights, z * 1e-6, rtol=1e-15, atol=0)
