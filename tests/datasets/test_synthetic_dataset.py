"""synthetic_dataset / write_synthetic_dataset: the multi-surface benchmark data set."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from microtopo import InputError, MicrotopoIOError, __version__
from microtopo.datasets import (
    PAPER_LABEL_FRACTION,
    PAPER_N_POINTS,
    PLY_PROPERTIES,
    SurfaceSpec,
    synthetic_dataset,
    synthetic_scan,
    write_synthetic_dataset,
)
from microtopo.io import read_ply_header, read_points


def test_defaults_reproduce_the_paper_data_set_size() -> None:
    specs = synthetic_dataset()
    assert len(specs) == 4
    assert sum(s.n_points for s in specs) == PAPER_N_POINTS == 12_300_000
    for s in specs:
        assert isinstance(s, SurfaceSpec)
        spacing = math.sqrt(s.size[0] * s.size[1] / s.n_points)
        assert spacing == pytest.approx(0.07, rel=1e-4) and spacing < 0.1
        assert 0.7 < s.size[0] / s.size[1] < 1.4
    weights = np.array([s.n_points for s in specs])
    targets = np.array([s.label_fraction for s in specs])
    assert np.average(targets, weights=weights) == pytest.approx(PAPER_LABEL_FRACTION)
    assert len(set(targets.tolist())) == 4
    assert np.all(np.abs(targets - 0.166) <= 0.3 * 0.166 + 1e-12)
    assert len({s.seed for s in specs}) == 4
    assert [s.filename for s in specs] == [f"surface_0{i}.ply" for i in range(4)]


def test_specs_are_deterministic_by_seed() -> None:
    assert synthetic_dataset(seed=3) == synthetic_dataset(seed=3)
    assert synthetic_dataset(seed=3) != synthetic_dataset(seed=4)


def test_points_are_split_evenly() -> None:
    specs = synthetic_dataset(n_surfaces=3, n_points=30_002)
    assert [s.n_points for s in specs] == [10_001, 10_001, 10_000]


def test_generate_matches_synthetic_scan() -> None:
    spec = synthetic_dataset(n_surfaces=2, n_points=10_000, seed=1)[1]
    a, b = spec.generate(), synthetic_scan(**spec.kwargs())
    assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.labels, b.labels)
    assert spec.to_dict()["file"] == "surface_01.ply"


def test_overall_label_fraction_is_on_target() -> None:
    specs = synthetic_dataset(n_surfaces=4, n_points=160_000, seed=2)
    engraved = sum(int(s.generate().labels.sum()) for s in specs)
    assert abs(engraved / 160_000 - 0.166) < 0.02


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_surfaces": 0}, "surfaces"),
        ({"n_surfaces": 2.5}, "integer"),
        ({"n_points": 0}, "points"),
        ({"n_points": 500, "n_surfaces": 2}, "at least 2,204 points"),
        ({"spacing": 0.0}, "spacing"),
        ({"spacing": 1e-9}, "spacing of at least"),
        ({"spacing": 2.0}, "at most 1 mm"),
        ({"n_points": 10**10}, "per surface"),
        ({"difficulty": 2.0}, "difficulty"),
        ({"label_fraction": 1.0}, "label_fraction"),
        ({"seed": -3}, "seed"),
    ],
)
def test_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        synthetic_dataset(**kwargs)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("synth") / "data"
    info = write_synthetic_dataset(out, n_surfaces=2, n_points=30_000, seed=5)
    return out, info


def test_folder_layout_and_description(written: tuple[Path, dict]) -> None:
    out, info = written
    assert sorted(p.name for p in out.iterdir()) == [
        "dataset.json",
        "surface_00.ply",
        "surface_01.ply",
    ]
    on_disk = json.loads((out / "dataset.json").read_text())
    assert on_disk == info
    assert info["microtopo_version"] == __version__
    assert info["n_surfaces"] == 2 and info["n_points"] == 30_000 and info["seed"] == 5
    assert info["ply_properties"] == list(PLY_PROPERTIES)
    assert abs(info["label_fraction"] - 0.166) < 0.02
    total = sum(s["n_engraved"] for s in info["surfaces"])
    assert info["label_fraction"] == pytest.approx(total / 30_000)
    for s in info["surfaces"]:
        assert {
            "file",
            "seed",
            "size",
            "n_points",
            "label_fraction",
            "label_fraction_target",
            "meta",
        } <= s.keys()
        assert s["meta"]["params"]["difficulty"] == 0.5


def test_files_read_back_with_exactly_the_expected_properties(written: tuple[Path, dict]) -> None:
    out, info = written
    specs = synthetic_dataset(n_surfaces=2, n_points=30_000, seed=5)
    for spec, surface in zip(specs, info["surfaces"], strict=True):
        path = out / spec.filename
        header = read_ply_header(path)
        assert header.format == "binary_little_endian"
        vertex = next(e for e in header.elements if e.name == "vertex")
        assert tuple(p.name for p in vertex.properties) == PLY_PROPERTIES
        assert [p.type_name for p in vertex.properties] == ["double"] * 3 + ["uchar"] * 3 + ["int"]
        back = read_points(path)
        cloud = spec.generate()
        assert len(back) == surface["n_points"] == len(cloud)
        assert np.array_equal(back.xyz, cloud.xyz)
        assert np.array_equal(back.rgb, cloud.rgb)
        assert np.array_equal(back.labels, cloud.labels)
        assert back.units == "mm"
        assert int(back.labels.sum()) == surface["n_engraved"]


def test_same_arguments_give_identical_bytes(tmp_path: Path, written: tuple[Path, dict]) -> None:
    out, _ = written
    again = tmp_path / "again"
    write_synthetic_dataset(again, n_surfaces=2, n_points=30_000, seed=5)
    for name in ("dataset.json", "surface_00.ply", "surface_01.ply"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    other = tmp_path / "other"
    write_synthetic_dataset(other, n_surfaces=2, n_points=30_000, seed=6)
    assert (other / "surface_00.ply").read_bytes() != (out / "surface_00.ply").read_bytes()


def test_existing_folder_is_kept_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "data"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(MicrotopoIOError, match="overwrite"):
        write_synthetic_dataset(out, n_surfaces=1, n_points=5_000)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    write_synthetic_dataset(out, n_surfaces=1, n_points=5_000, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["dataset.json", "surface_00.ply"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]
