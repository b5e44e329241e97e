"""The command line with height maps: the old misread exits 2, ISO cutoff, parameters."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from microtopo.cli import main


@pytest.fixture
def height_map(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    x = np.mgrid[0:120, 0:150][1]
    z = 2.0 + 0.01 * x + 0.3 * np.sin(x / 4.0) + 0.05 * rng.standard_normal(x.shape)
    path = tmp_path / "map.npy"
    np.save(path, z.astype(np.float32))
    return path


def test_2d_array_as_points_exits_2_and_writes_nothing(
    height_map: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["extract", str(height_map), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a point cloud" in err[0] and "--pixel-size" in err[0]
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["map.npy"]


def test_extract_height_map_with_a_cutoff(height_map: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["extract", str(height_map), "-o", str(out), "-q", "--pixel-size", "2", "--units"]
    assert main([*args, "um", "--cutoff", "0.1mm"]) == 0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["cutoff"] == pytest.approx(100.0)
    assert meta["sigma"] == pytest.approx(100.0 * 0.187390625, rel=1e-6)
    assert meta["grid"]["rows"] == 120 and meta["n_points"] == 120 * 150
    assert meta["height_map"]["level"]["dz_dx"] == pytest.approx(
        0.005, rel=0.1
    )  # the sine adds a little


def test_a_cutoff_with_a_unit_needs_the_data_unit(height_map: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["extract", str(height_map), "-o", str(out), "-q", "--pixel-size", "2"]
    assert main([*args, "--cutoff", "100um"]) == 2
    assert not out.exists()


def test_parameters_json_and_csv(height_map: Path, tmp_path: Path) -> None:
    base = ["parameters", str(height_map), "--pixel-size", "2", "--cutoff", "100", "-q"]
    assert main([*base, "-o", str(tmp_path / "p.json")]) == 0
    report = json.loads((tmp_path / "p.json").read_text())
    names = {"Sa", "Sq", "Ssk", "Sku", "Sp", "Sv", "Sz", "Sdq", "Sdr", "Sal", "Str"}
    assert names <= set(report["parameters"])
    assert report["cutoff"] == pytest.approx(100.0)
    assert main([*base, "-o", str(tmp_path / "p.csv")]) == 0
    rows = list(csv.DictReader((tmp_path / "p.csv").read_text().splitlines()))
    sq = next(r for r in rows if r["parameter"] == "Sq")
    assert float(sq["value"]) == pytest.approx(report["parameters"]["Sq"]["value"])
    assert main([*base, "-o", str(tmp_path / "p.json")]) == 2  # no overwrite
