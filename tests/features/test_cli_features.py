"""``microtopo features`` end to end, from an extraction folder and from a point cloud."""

from __future__ import annotations

import json

import numpy as np
import pytest

import microtopo
from microtopo import PointCloud
from microtopo.cli import main
from microtopo.features import block_features, representation
from microtopo.io import write_points
from tests.conftest import grid_cloud


@pytest.fixture(scope="module")
def cloud():
    xyz = grid_cloud(90, 0.1, lambda x, y: 0.02 * np.sin(4 * x) * np.cos(3 * y), jitter=0.3)
    return PointCloud(xyz, labels=(xyz[:, 0] > 4.5).astype(int), units="mm")


def test_features_from_an_extract_folder_match_the_library(cloud, tmp_path):
    maps = microtopo.extract(cloud, resolution=0.1, sigma=0.6)
    folder = maps.save(tmp_path / "maps")
    out = tmp_path / "f.npz"
    argv = ["features", str(folder), "-o", str(out), "--feature", "ghs+sf", "--block", "1.5", "-q"]
    assert main(argv) == 0
    with np.load(out) as z:
        X, labels = z["X"], z["labels"]
        meta = json.loads(str(z["metadata"]))
    ref = block_features(representation(maps, "etm"), feature="ghs+sf", block=1.5)
    assert np.allclose(X, ref.X, atol=1e-6) and np.array_equal(labels, ref.labels)
    assert meta["representation"] == "etm" and meta["n_kept"] == len(ref)
    assert main(argv) == 2  # exists: refused without --overwrite
    assert main([*argv, "--overwrite"]) == 0


def test_features_from_a_point_cloud(cloud, tmp_path):
    path = tmp_path / "scan.ply"
    write_points(path, cloud)
    out = tmp_path / "lbp"
    argv = [
        "features",
        str(path),
        "-o",
        str(out),
        "--representation",
        "depth",
        "--feature",
        "lbp",
        "--block",
        "1.0",
        "--resolution",
        "0.1",
        "--window",
        "36",
        "-q",
    ]
    assert main(argv) == 0
    with np.load(tmp_path / "lbp.npz") as z:
        assert np.allclose(z["X"].sum(axis=1), 1.0)


def test_bad_feature_is_a_clean_error(cloud, tmp_path, capsys):
    folder = microtopo.extract(cloud, resolution=0.1, sigma=0.6).save(tmp_path / "m")
    assert (
        main(["features", str(folder), "-o", str(tmp_path / "x.npz"), "--feature", "wavelets"]) == 2
    )
    assert "unknown feature" in capsys.readouterr().err
