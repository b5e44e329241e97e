"""synthetic_scan: ground truth, realism checks, determinism and parameter validation."""

from __future__ import annotations

import dataclasses
import doctest
import importlib
import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

import microtopo
from microtopo import InputError, PointCloud
from microtopo.datasets import NATURAL_CODES, ScanParams, synthetic_scan

N = 60_000
SIZE = (18.0, 18.0)


@pytest.fixture(scope="module")
def scan() -> PointCloud:
    return synthetic_scan(seed=3, n_points=N, size=SIZE, return_masks=True)


def local_frame(cloud: PointCloud) -> np.ndarray:
    """The points in the patch's own frame (u, v, height), from the recorded pose."""
    pose = cloud.meta["pose"]
    rot, offset = np.array(pose["rotation"]), np.array(pose["translation"])
    return (cloud.xyz - offset) @ rot


def test_arrays_types_and_units(scan: PointCloud) -> None:
    assert len(scan) == N
    assert scan.xyz.dtype == np.float64 and scan.xyz.shape == (N, 3)
    assert scan.rgb is not None and scan.rgb.dtype == np.uint8 and scan.rgb.shape == (N, 3)
    assert scan.labels is not None and set(np.unique(scan.labels).tolist()) == {0, 1}
    assert scan.units == "mm"
    assert scan.normals is None
    assert set(scan.fields) == {"natural", "relief"}
    assert scan.fields["natural"].dtype == np.uint8
    assert set(np.unique(scan.fields["natural"]).tolist()) <= set(NATURAL_CODES)


def test_without_masks_only_the_core_attributes() -> None:
    cloud = synthetic_scan(seed=0, n_points=5_000, size=(6.0, 6.0))
    assert cloud.rgb is not None and cloud.labels is not None
    assert cloud.normals is None and dict(cloud.fields) == {}


def test_meta_records_every_parameter_and_is_json(scan: PointCloud) -> None:
    meta = scan.meta
    json.dumps(meta, allow_nan=False)
    assert meta["params"] == ScanParams.from_difficulty(0.5).to_dict()
    for key in (
        "seed",
        "n_points",
        "size",
        "spacing",
        "difficulty",
        "label_fraction_target",
        "label_fraction",
        "n_engraved",
        "mean_spacing",
        "nn_spacing_median",
        "pose",
        "figures",
        "natural_features",
        "microtopo_version",
    ):
        assert key in meta, key
    assert meta["seed"] == 3 and meta["n_points"] == N and meta["size"] == list(SIZE)
    assert meta["n_engraved"] == int(scan.labels.sum())
    assert meta["label_fraction"] == pytest.approx(scan.labels.mean())
    assert meta["figures"] and all(f["kind"] and f["technique"] for f in meta["figures"])


def test_same_seed_same_arrays_other_seed_differs() -> None:
    kw = {"n_points": 8_000, "size": (7.0, 7.0)}
    a, b = synthetic_scan(seed=5, **kw), synthetic_scan(seed=5, **kw)
    c = synthetic_scan(seed=6, **kw)
    assert np.array_equal(a.xyz, b.xyz)
    assert np.array_equal(a.rgb, b.rgb)
    assert np.array_equal(a.labels, b.labels)
    assert json.dumps(a.meta) == json.dumps(b.meta)
    assert not np.array_equal(a.xyz, c.xyz)
    assert not np.array_equal(a.labels, c.labels)


def test_noise_level_does_not_move_the_figures() -> None:
    kw = {"seed": 2, "n_points": 8_000, "size": (7.0, 7.0)}
    base = ScanParams.from_difficulty(0.5)
    a = synthetic_scan(params=base, **kw)
    b = synthetic_scan(params=dataclasses.replace(base, noise=0.02), **kw)
    assert np.array_equal(a.labels, b.labels)
    assert a.meta["figures"] == b.meta["figures"]
    assert not np.array_equal(a.xyz, b.xyz)


@pytest.mark.parametrize("target", [0.05, 0.166, 0.3])
def test_realised_label_fraction_is_close_to_the_target(target: float) -> None:
    cloud = synthetic_scan(seed=1, n_points=40_000, size=(14.0, 14.0), label_fraction=target)
    assert abs(cloud.labels.mean() - target) < 0.01


def test_label_fraction_tight_on_a_large_patch() -> None:
    cloud = synthetic_scan(seed=4, n_points=200_000, size=(30.0, 30.0))
    assert abs(cloud.meta["label_fraction"] - 0.166) < 0.004


def test_no_engravings_when_the_fraction_is_zero() -> None:
    cloud = synthetic_scan(seed=1, n_points=5_000, size=(6.0, 6.0), label_fraction=0.0)
    assert not cloud.labels.any() and cloud.meta["figures"] == []


def test_spacing_in_the_plane(scan: PointCloud) -> None:
    local = local_frame(scan)
    nominal = math.sqrt(SIZE[0] * SIZE[1] / N)
    assert scan.meta["spacing"] == pytest.approx(nominal)
    assert nominal < 0.1
    tree = cKDTree(local[:, :2])
    sample = np.random.default_rng(0).choice(N, 3_000, replace=False)
    dist, _ = tree.query(local[sample, :2], k=2)
    median = float(np.median(dist[:, 1]))
    # a jittered grid: much more regular than Poisson sampling (median 0.47 * nominal)
    assert 0.6 * nominal < median < 0.9 * nominal
    assert np.quantile(dist[:, 1], 0.01) > 0.1 * nominal
    assert scan.meta["nn_spacing_median"] == pytest.approx(median, rel=0.1)
    assert scan.meta["mean_spacing"] == pytest.approx(nominal, rel=0.05)
    # the points cover the patch, minus a few holes
    assert np.all(np.abs(local[:, 0]) < SIZE[0] / 2 + 0.1)
    assert np.all(np.abs(local[:, 1]) < SIZE[1] / 2 + 0.1)


def test_spacing_wins_over_n_points() -> None:
    cloud = synthetic_scan(seed=0, n_points=123, size=(10.0, 8.0), spacing=0.1)
    assert len(cloud) == 8_000
    assert cloud.meta["spacing"] == pytest.approx(0.1)


def test_pose_keeps_up_on_plus_z() -> None:
    for seed in range(6):
        cloud = synthetic_scan(seed=seed, n_points=4_000, size=(6.0, 6.0))
        pose = cloud.meta["pose"]
        rot = np.array(pose["rotation"])
        assert np.allclose(rot.T @ rot, np.eye(3)) and np.linalg.det(rot) == pytest.approx(1.0)
        assert pose["tilt_deg"] <= 35.0 + 1e-9
        assert np.all(np.abs(pose["translation"]) <= 1000.0)
        # the fitted plane of the points faces +z within 60 degrees
        centred = cloud.xyz - cloud.xyz.mean(0)
        normal = np.linalg.svd(centred, full_matrices=False)[2][2]
        assert abs(normal[2]) > math.cos(math.radians(60))
        # heights in the patch frame are millimetres, not the offset
        assert np.abs(local_frame(cloud)[:, 2]).max() < 10.0


def test_natural_depressions_outside_the_labels(scan: PointCloud) -> None:
    natural, relief, labels = scan.fields["natural"], scan.fields["relief"], scan.labels
    outside = labels == 0
    assert np.count_nonzero((natural > 0) & outside) > 0.005 * N
    # label-0 points far below the unfeatured surface: depth alone cannot find engravings
    assert np.count_nonzero((relief > 0.2) & outside) > 0.002 * N
    assert np.count_nonzero((natural == 2) & outside) > 0  # pits
    assert scan.meta["natural_fraction"] == pytest.approx(
        np.count_nonzero((natural > 0) & outside) / N
    )
    # the engraved points are depressed too
    assert np.median(relief[labels == 1]) > 0.02


def test_cracks_are_natural_rock() -> None:
    params = dataclasses.replace(
        ScanParams(), crack_density=60.0, pit_density=0.0, spall_density=0.0
    )
    cloud = synthetic_scan(
        seed=0, n_points=20_000, size=(10.0, 10.0), params=params, return_masks=True
    )
    crack = cloud.fields["natural"] == 1
    assert cloud.meta["natural_features"]["cracks"] > 0
    assert np.count_nonzero(crack & (cloud.labels == 0)) > 100
    assert set(np.unique(cloud.fields["natural"]).tolist()) == {0, 1}
    assert cloud.fields["relief"][crack].max() > 0.2


def test_engraved_regions_are_deeper_after_extraction() -> None:
    margins, natural_share = [], []
    for seed in range(4):
        cloud = synthetic_scan(seed=seed, n_points=N, size=SIZE)
        maps = microtopo.extract(cloud)
        topo, labels = maps.topography, maps.raster.labels
        ok = np.isfinite(topo)
        engraved, natural = topo[ok & (labels == 1)], topo[ok & (labels == 0)]
        assert engraved.size > 0.1 * ok.sum()
        margins.append(engraved.mean() - natural.mean())
        # yet depth alone does not solve it: natural valleys deeper than 0.15 mm exist,
        # and a good share of the deepest 5 % of the pixels are natural rock
        assert np.count_nonzero(natural > 0.15) > 20
        deepest = ok & (topo > np.quantile(topo[ok], 0.95))
        natural_share.append((labels[deepest] == 0).mean())
    assert min(margins) > 0.002  # mm, on every surface (some hold only eroded figures)
    assert np.mean(margins) > 0.01
    assert min(natural_share) > 0.1 and np.mean(natural_share) > 0.25


def test_colour_carries_some_but_not_all_of_the_signal(scan: PointCloud) -> None:
    bright = scan.rgb.astype(float).mean(axis=1)
    one, zero = bright[scan.labels == 1], bright[scan.labels == 0]
    effect = abs(one.mean() - zero.mean()) / bright.std()
    assert 0.02 < effect < 1.0
    assert np.ptp(bright) > 50  # shading and albedo vary
    # neither colour nor label is constant within the other
    assert one.std() > 5 and zero.std() > 5


def test_difficulty_scales_the_hard_parts() -> None:
    easy, hard = ScanParams.from_difficulty(0.0), ScanParams.from_difficulty(1.0)
    assert easy.noise == pytest.approx(0.005) and hard.noise == pytest.approx(0.02)
    assert easy.eroded_fraction < hard.eroded_fraction
    assert easy.crack_density < hard.crack_density
    assert easy.lighter_prob > hard.lighter_prob
    kw = {"seed": 7, "n_points": 30_000, "size": (14.0, 14.0), "return_masks": True}
    a, b = synthetic_scan(difficulty=0.0, **kw), synthetic_scan(difficulty=1.0, **kw)
    assert b.meta["natural_fraction"] > a.meta["natural_fraction"]

    def features(cloud: PointCloud) -> int:
        return sum(cloud.meta["natural_features"][k] for k in ("cracks", "pits", "spalls"))

    assert features(b) > features(a)


def test_default_params_are_difficulty_one_half() -> None:
    default, half = ScanParams().to_dict(), ScanParams.from_difficulty(0.5).to_dict()
    assert default.keys() == half.keys()
    for key, value in default.items():
        assert np.allclose(value, half[key], rtol=1e-12, atol=0), key


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_points": 0}, "at least 100"),
        ({"n_points": -5}, "at least 100"),
        ({"n_points": 2.5}, "integer"),
        ({"n_points": "many"}, "integer"),
        ({"n_points": 10**12}, "at most"),
        ({"n_points": 1_000}, "spacing"),
        ({"size": (0.0, 10.0)}, "width"),
        ({"size": (10.0, -3.0)}, "height"),
        ({"size": (10.0,)}, "pair"),
        ({"size": (math.nan, 10.0)}, "finite"),
        ({"spacing": 1e-9}, "needs"),
        ({"spacing": 0.0}, "> 0"),
        ({"spacing": -0.1}, "> 0"),
        ({"spacing": 3.0}, "spacing"),
        ({"difficulty": -0.1}, "difficulty"),
        ({"difficulty": 1.5}, "difficulty"),
        ({"difficulty": math.nan}, "difficulty"),
        ({"label_fraction": 0.9}, "label_fraction"),
        ({"label_fraction": -0.1}, "label_fraction"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"params": {"noise": 0.1}}, "ScanParams"),
    ],
)
def test_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        synthetic_scan(**kwargs)


@pytest.mark.parametrize(
    "change",
    [
        {"noise": -1.0},
        {"bend": (5.0, 1.0)},
        {"eroded_fraction": 1.5},
        {"waves": -1},
        {"max_tilt": 80.0},
        {"engraving_width": (0.0, 5.0)},
        {"jitter": 0.7},
        {"technique_weights": (0.0, 0.0, 0.0)},
        {"noise": math.inf},
    ],
)
def test_bad_scan_params(change: dict) -> None:
    with pytest.raises(InputError, match="ScanParams"):
        dataclasses.replace(ScanParams(), **change)


def test_default_scan_is_the_demo_surface() -> None:
    from microtopo.datasets._synthetic import resolve_density

    n, width, height, spacing = resolve_density(1_000_000, (70.0, 70.0), None)
    assert (n, width, height) == (1_000_000, 70.0, 70.0)
    assert spacing == pytest.approx(0.07)


@pytest.mark.parametrize(
    "name",
    [
        "microtopo.datasets",
        "microtopo.datasets._params",
        "microtopo.datasets._synthetic",
        "microtopo.datasets._dataset",
    ],
)
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    assert result.attempted > 0


@settings(max_examples=15, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32),
    width=st.floats(3.0, 20.0),
    height=st.floats(3.0, 20.0),
    spacing=st.floats(0.05, 0.3),
    difficulty=st.floats(0.0, 1.0),
    fraction=st.floats(0.0, 0.4),
)
def test_any_valid_parameters_give_a_consistent_scan(
    seed: int, width: float, height: float, spacing: float, difficulty: float, fraction: float
) -> None:
    n = round(width * height / spacing**2)
    assume(2_000 <= n <= 30_000)
    cloud = synthetic_scan(
        seed=seed, n_points=n, size=(width, height), difficulty=difficulty, label_fraction=fraction
    )
    assert len(cloud) == n and np.isfinite(cloud.xyz).all()
    assert set(np.unique(cloud.labels).tolist()) <= {0, 1}
    # within ~0.2 %, or half the smallest cup-mark (1.5 mm across) on a tiny patch
    smallest_cup = math.pi * 0.75**2 / (width * height)
    assert abs(cloud.labels.mean() - fraction) < 0.015 + 0.6 * smallest_cup
    json.dumps(cloud.meta, allow_nan=False)
