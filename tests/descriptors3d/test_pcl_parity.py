"""microtopo's descriptors against real PCL 1.13 output (fixtures of tools/pcl_reference).

The fixtures hold PCL's PFH, FPFH, SPFH, SHOT (and its frame), 3DSC and normals on a rough
height field with duplicates, a far cluster and an isolated point, and on an exact plane
(see tools/pcl_reference/README.md). PCL computes in float32, microtopo in float64: the
tolerances are float32 rounding, measured and then loosened about 3x. 3DSC is compared bin
for bin with the x-axis PCL drew (``sc_xaxis``) as the reference, and summed over azimuth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microtopo import descriptors3d

DATA = Path(__file__).parent / "data"
FIXTURES = ["pcl_heightfield", "pcl_plane"]
#: Largest |microtopo - PCL| measured on both fixtures, per descriptor: PFH 1.7e-3 and
#: FPFH/SPFH 6.1e-5 (0-100 scale: PCL's float32 sums), SHOT 6.6e-7, its frame 6.4e-6.
ATOL = {"pfh": 5e-3, "fpfh": 2e-4, "spfh": 2e-4, "shot": 2e-6}
#: 3DSC, relative to each descriptor's largest bin: 2.5e-7 measured.
SC_RTOL = 1e-6


def load(name: str) -> dict[str, np.ndarray]:
    with np.load(DATA / f"{name}.npz") as f:
        return {k: f[k] for k in f.files}


def inputs(fx: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    return (
        fx["xyz"].astype(np.float64),
        fx["normals"].astype(np.float64),
        fx["query"].astype(np.int64),
        float(fx["radius"]),
    )


def assert_close_with_nans(ours: np.ndarray, pcl: np.ndarray, atol: float) -> None:
    """Equal NaN patterns, and the finite values within ``atol``."""
    assert np.array_equal(np.isnan(ours), np.isnan(pcl))
    ok = ~np.isnan(pcl)
    np.testing.assert_allclose(ours[ok], pcl[ok], rtol=0, atol=atol)


@pytest.mark.parametrize("name", FIXTURES)
@pytest.mark.parametrize("descriptor", ["pfh", "fpfh", "spfh", "shot"])
def test_histograms_match_pcl(name: str, descriptor: str) -> None:
    fx = load(name)
    pts, nrm, q, radius = inputs(fx)
    ours = getattr(descriptors3d, descriptor)(pts, nrm, radius=radius, indices=q)
    assert_close_with_nans(ours, fx[descriptor].astype(np.float64), ATOL[descriptor])


@pytest.mark.parametrize("name", FIXTURES)
def test_shot_frame_matches_pcl(name: str) -> None:
    fx = load(name)
    pts, _, q, radius = inputs(fx)
    ours = descriptors3d.shot_lrf(pts, radius=radius, indices=q).reshape(len(q), 9)
    assert_close_with_nans(ours, fx["shot_rf"].astype(np.float64), 5e-5)


@pytest.mark.parametrize("name", FIXTURES)
def test_shape_context_matches_pcl(name: str) -> None:
    fx = load(name)
    pts, nrm, q, radius = inputs(fx)
    kw = {
        "radius": radius,
        "min_radius": float(fx["sc_min_radius"]),
        "density_radius": float(fx["sc_density_radius"]),
        "indices": q,
    }
    # bin for bin, measured from PCL's (random) x-axis of every query
    ours = descriptors3d.shape_context(pts, nrm, reference=fx["sc_xaxis"].astype(float), **kw)
    pcl = fx["sc"].astype(np.float64)
    scale = np.abs(pcl).max(axis=1, keepdims=True)
    assert (np.abs(ours - pcl) <= SC_RTOL * scale).all()
    # summed over azimuth: independent of the x-axis, so of microtopo's default reference
    summed = descriptors3d.shape_context(pts, nrm, **kw).reshape(len(q), 12, 165).sum(axis=1)
    assert (np.abs(summed - fx["sc_azsum"]) <= SC_RTOL * scale).all()


def test_normals_match_pcl() -> None:
    """PCL NormalEstimation at normal_radius gave the fixture's normals (except the far
    cluster and the isolated point, replaced by hand: see the fixture README)."""
    fx = load("pcl_heightfield")
    pts = fx["xyz"].astype(np.float64)
    ours = descriptors3d.estimate_normals(pts, radius=float(fx["normal_radius"]))
    keep = np.ones(len(pts), dtype=bool)
    keep[np.r_[fx["cluster"], fx["isolated"]]] = False
    np.testing.assert_allclose(ours[keep], fx["normals"][keep], rtol=0, atol=1e-5)
    assert np.isnan(ours[fx["isolated"]]).all()  # PCL: NaN with fewer than 3 neighbours


def test_fixture_special_points() -> None:
    """The behaviours the fixture pins down: an isolated point has zero PFH/FPFH/3DSC and
    NaN SHOT; both copies of a duplicated point get the same descriptors."""
    fx = load("pcl_heightfield")
    pts, nrm, q, radius = inputs(fx)
    where = {int(p): i for i, p in enumerate(q)}
    iso = [where[int(fx["isolated"][0])]]
    pfh = descriptors3d.pfh(pts, nrm, radius=radius, indices=q)
    shot = descriptors3d.shot(pts, nrm, radius=radius, indices=q)
    assert not pfh[iso].any() and np.isnan(shot[iso]).all()
    assert np.isnan(shot[[where[int(c)] for c in fx["cluster"]]]).all()
    for a, b in fx["duplicates"]:
        np.testing.assert_array_equal(pfh[where[int(a)]], pfh[where[int(b)]])
        np.testing.assert_array_equal(shot[where[int(a)]], shot[where[int(b)]])
