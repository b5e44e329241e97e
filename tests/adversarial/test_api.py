"""The public API against hostile clouds and parameters (hypothesis): degenerate geometry
(collinear, identical, a plane seen edge-on from ``up``, a handful of points), 10^9
offsets, duplicates, extreme scales, resolutions and sigmas, junk arrays.

Every call either succeeds with maps that hold finite values wherever points fell, or
raises a MicrotopoError: never another exception, never a warning (warnings are errors
in this test suite).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import microtopo
from microtopo import PointCloud
from microtopo.errors import MicrotopoError
from microtopo.raster import AGGREGATES
from microtopo.topography import extract_patches, multiscale
from tests.conftest import grid_cloud, rotation

from ._helpers import examples, no_hang, relief


@st.composite
def clouds(draw: st.DrawFn) -> np.ndarray:
    """Small scans made hostile: degenerate shapes, offsets, duplicates, odd scales."""
    side = draw(st.sampled_from([1, 2, 3, 8, 16, 20, 20]))
    xyz = grid_cloud(side, 0.1, relief, jitter=draw(st.sampled_from([0.0, 0.3])))
    shape = draw(st.sampled_from(["plain", "plain", "collinear", "identical", "edge-on", "tilted"]))
    if shape == "collinear":
        xyz = np.c_[xyz[:, 0], 2 * xyz[:, 0], np.zeros(len(xyz))]
    elif shape == "identical":
        xyz = np.repeat(xyz[:1], len(xyz), axis=0)
    elif shape == "edge-on":
        xyz = xyz @ rotation(np.array([1.0, 0, 0]), np.pi / 2).T
    elif shape == "tilted":
        xyz = xyz @ rotation(np.array([1.0, 1, 0]), draw(st.floats(0, 1.5))).T
    xyz = xyz * draw(st.sampled_from([1e-6, 1.0, 1.0, 1e6]))
    xyz = xyz + draw(st.sampled_from([0.0, 0.0, 1e9, -1e9]))
    return np.repeat(xyz, draw(st.integers(1, 3)), axis=0)


LENGTHS = st.one_of(
    st.none(),
    st.none(),
    st.sampled_from([0.0, -1.0, np.nan, np.inf, 1e-300, 1e-9, 1e300]),
    st.floats(1e-3, 10.0),
)


def _survives(call: Callable[[], Any]) -> Any:
    """The result of ``call``, or None when it raised a MicrotopoError."""
    try:
        with no_hang():
            return call()
    except MicrotopoError:
        return None


def _check_maps(maps: Any) -> None:
    data = maps.count > 0
    for name in ("depth", "topography", "smoothed"):
        values = np.asarray(maps.map(name))
        assert np.isfinite(values[data]).all(), name


@examples(100)
@given(
    xyz=clouds(),
    resolution=LENGTHS,
    sigma=LENGTHS,
    aggregate=st.sampled_from([*AGGREGATES, "bogus"]),
    method=st.sampled_from(["auto", "exact", "recursive", "bogus"]),
)
def test_extract(
    xyz: np.ndarray, resolution: float | None, sigma: float | None, aggregate: str, method: str
) -> None:
    maps = _survives(
        lambda: microtopo.extract(
            xyz, resolution=resolution, sigma=sigma, aggregate=aggregate, gaussian_method=method
        )
    )
    if maps is not None:
        _check_maps(maps)


@examples(40)
@given(
    xyz=clouds(),
    up=st.sampled_from([None, (0, 0, 1), (0, 0, -1), (1, 0, 0), (0, 0, 0), (np.nan, 0, 1)]),
    method=st.sampled_from(["lstsq", "robust", "bogus"]),
)
def test_plane_and_spacing(xyz: np.ndarray, up: Any, method: str) -> None:
    plane = _survives(lambda: microtopo.fit_plane(xyz, up=up, method=method))
    if plane is not None:
        assert np.isfinite(plane.normal).all() and abs(np.linalg.norm(plane.normal) - 1) < 1e-9
        for how in ("mean", "nn"):
            spacing = _survives(lambda how=how: microtopo.estimate_spacing(xyz, method=how))
            assert spacing is None or (np.isfinite(spacing) and spacing > 0)


@examples(25)
@given(
    xyz=clouds(),
    sigmas=st.lists(st.sampled_from([0.2, 0.5, 1e-9, 1e9, np.nan, -1.0]), min_size=1, max_size=3),
)
def test_multiscale(xyz: np.ndarray, sigmas: list[float]) -> None:
    ms = _survives(lambda: multiscale(xyz, sigmas=sigmas))
    if ms is not None:
        _check_maps(ms.scale(0))


@examples(20)
@given(xyz=clouds(), support=st.sampled_from(["cylinder", "quadric", "patches", "bogus"]))
def test_curved_supports_and_patches(xyz: np.ndarray, support: str) -> None:
    if support == "patches":
        maps = _survives(lambda: extract_patches(xyz, patches="auto", sigma=0.3))
    else:
        maps = _survives(lambda: microtopo.extract(xyz, support=support, sigma=0.3))
    if maps is not None:
        _check_maps(maps)


JUNK: dict[str, Callable[[], Any]] = {
    "complex": lambda: PointCloud(np.ones((5, 3), dtype=complex)),
    "strings": lambda: PointCloud(np.array([["a", "b", "c"]])),
    "objects": lambda: PointCloud(np.array([[1, None, 2]], dtype=object)),
    "2 columns": lambda: PointCloud(np.ones((5, 2))),
    "3d array": lambda: PointCloud(np.ones((2, 5, 3))),
    "ragged": lambda: PointCloud([[1, 2, 3], [1, 2]]),
    "labels of another length": lambda: PointCloud(np.ones((5, 3)), labels=[0, 1]),
    "fractional labels": lambda: PointCloud(np.ones((5, 3)), labels=[0.5] * 5),
    "nan labels": lambda: PointCloud(np.ones((5, 3)), labels=[np.nan] * 5),
    "rgb of another length": lambda: PointCloud(np.ones((5, 3)), rgb=np.zeros((4, 3))),
    "faces beyond the points": lambda: PointCloud(np.eye(3), faces=[[0, 1, 5]]),
    "nan normals": lambda: microtopo.extract(
        PointCloud(grid_cloud(20, 0.1), normals=np.full((400, 3), np.nan))
    ),
    "a string": lambda: microtopo.extract("not a cloud"),
    "no points": lambda: microtopo.extract(np.zeros((0, 3))),
    "unknown Gaussian": lambda: microtopo.extract(grid_cloud(20, 0.1), gaussian_method="fast"),
}


@pytest.mark.parametrize("case", sorted(JUNK))
def test_junk_arrays_are_refused(case: str) -> None:
    with pytest.raises(MicrotopoError):
        JUNK[case]()
