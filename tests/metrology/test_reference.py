"""T against surfalize's own ISO 16610-61 Gaussian and its ISO 25178-2 parameters, on the
real instrument height maps (read by SurfaceTopography)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import microtopo

pytestmark = pytest.mark.realdata

RAW = (
    Path(__file__).resolve().parents[3]
    / "shared"
    / "data"
    / "real"
    / ("metrology-surfacetopography/raw")
)
if not RAW.is_dir():  # the worktrees sit beside shared/
    RAW = Path("/work/shared/data/real/metrology-surfacetopography/raw")
FILES = sorted(p.name for p in RAW.iterdir()) if RAW.is_dir() else []
#: Files the reader refuses, and why (none: every file SurfaceTopography reads is read).
NOT_READ: dict[str, str] = {}
#: Parameters that must agree within 1 % with surfalize on the same S-L surface.
AGREE = ("Sa", "Sq", "Ssk", "Sku", "Sdq")


def _surfalize():  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pytest.importorskip("surfalize", reason="surfalize (reference) not installed")


def _core(measured: np.ndarray, sigma_px: float) -> np.ndarray:
    from scipy import ndimage

    dist = ndimage.distance_transform_edt(np.pad(measured, 1))[1:-1, 1:-1]
    return measured & (dist >= 3 * sigma_px)


#: Maps whose S-L surface is so small against their form (mnt-2: polished silicon, rms
#: 0.14 % of the levelled heights) that the recursive Gaussian's kernel error (5e-4 of its
#: peak) shows: correlation 0.99927 there. ``"auto"`` filters such maps exactly.
RECURSIVE_FLOOR = {"mnt-2.mnt": 0.999}


def _extract_all(method: str) -> dict[str, microtopo.TopographyMaps]:
    if not FILES:
        pytest.skip(f"real data not found: {RAW}")
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    out = {}
    for name in FILES:
        if name in NOT_READ:
            continue
        hm = microtopo.read_height_map(RAW / name)
        cutoff = min(hm.shape) * hm.pixel_size / 5
        out[name] = microtopo.extract(hm, cutoff=cutoff, gaussian_method=method)  # type: ignore[arg-type]
    return out


@pytest.fixture(scope="module")
def extracted() -> dict[str, microtopo.TopographyMaps]:
    return _extract_all("auto")


@pytest.fixture(scope="module")
def extracted_recursive() -> dict[str, microtopo.TopographyMaps]:
    return _extract_all("recursive")


def test_every_file_is_read_by_the_cli_path() -> None:
    """read_surface (what ``microtopo info/extract`` call) reads every file: the gzipped
    text matrix and the non-square X3P (resampled onto its finer pitch) too."""
    if not FILES:
        pytest.skip(f"real data not found: {RAW}")
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    assert not NOT_READ
    for name in FILES:
        surface = microtopo.read_surface(RAW / name)
        assert isinstance(surface, microtopo.HeightMap), name
    matrix = microtopo.read_surface(RAW / "matrix-2.txt.gz")
    assert isinstance(matrix, microtopo.HeightMap)
    assert matrix.shape == (650, 650) and matrix.pixel_size == pytest.approx(3.69862e-7)
    x3p = microtopo.read_surface(RAW / "x3p-2.x3p")
    assert isinstance(x3p, microtopo.HeightMap)
    info = x3p.meta["resampled"]
    assert (info["pixel_x"], info["pixel_y"]) == pytest.approx((1.27657e-7, 3.14582e-7), rel=1e-5)
    assert x3p.pixel_size == pytest.approx(info["pixel_x"])
    assert x3p.shape == (1 + int(649 * info["pixel_y"] / info["pixel_x"]), 650)


def test_auto_filters_the_real_maps_exactly(
    extracted: dict[str, microtopo.TopographyMaps],
) -> None:
    assert {m.gaussian_method for m in extracted.values()} == {"exact"}


@pytest.mark.parametrize("method", ["auto", "recursive"])
@pytest.mark.parametrize("name", [n for n in FILES if n not in NOT_READ])
def test_topography_is_the_iso_high_pass(
    name: str,
    method: str,
    extracted: dict[str, microtopo.TopographyMaps],
    extracted_recursive: dict[str, microtopo.TopographyMaps],
) -> None:
    """Correlation >= 0.9999 with surfalize's Gaussian high-pass at lambda_c = 1/5 of the
    shorter side, on pixels >= 3 sigma from the borders and holes. surfalize's filter
    (``GaussianFilter``, its own kernel: scipy's, truncated at 4 sigma) is applied as a
    normalised convolution G(D M) / G(M) with its ``constant`` end effects, as microtopo
    treats borders and holes (its default ``reflect`` mirrors the map across the border,
    which differs from ours in the tail beyond 3 sigma: 0.9947 on mnt-2, whose form is 700
    times its roughness)."""
    surfalize = _surfalize()
    from surfalize.filter import GaussianFilter

    maps = (extracted if method == "auto" else extracted_recursive)[name]
    heights = -maps.depth  # the levelled height map
    measured = np.isfinite(heights)
    core = _core(measured, maps.sigma_px)
    if core.sum() < 1000:
        pytest.skip(f"{name}: fewer than 1000 pixels are 3 sigma from the holes")
    px = maps.resolution

    lowpass = GaussianFilter(maps.cutoff, "lowpass", endeffect_mode="constant")

    def low(values: np.ndarray) -> np.ndarray:
        return lowpass(surfalize.Surface(values, px, px)).data  # type: ignore[no-any-return]

    reference = heights - low(np.where(measured, heights, 0.0)) / low(measured * 1.0)
    r = np.corrcoef(maps.sl_surface[core], reference[core])[0, 1]
    floor = RECURSIVE_FLOOR.get(name, 0.9999) if method == "recursive" else 0.9999
    assert r >= floor, f"{name}: correlation {r:.8f}"


@pytest.mark.parametrize("name", [n for n in FILES if n not in NOT_READ])
def test_parameters_agree_with_surfalize(
    name: str, extracted: dict[str, microtopo.TopographyMaps]
) -> None:
    """Sa, Sq, Ssk, Sku, Sdq within 1 % of surfalize's on the same S-L surface (maps
    without holes: surfalize cannot compute parameters on missing points)."""
    surfalize = _surfalize()
    maps = extracted[name]
    surface = maps.sl_surface.astype(np.float64)
    if not np.isfinite(surface).all():
        pytest.skip(f"{name} has non-measured pixels, which surfalize refuses")
    ours = maps.parameters()
    ref = surfalize.Surface(surface.copy(), maps.resolution, maps.resolution)
    for key in AGREE:
        theirs = getattr(ref, key)()
        assert ours[key] == pytest.approx(theirs, rel=0.01), key
