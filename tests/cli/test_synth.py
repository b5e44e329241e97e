"""``microtopo synth`` end to end: outputs, determinism, progress, and bad arguments."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from microtopo.cli import main
from microtopo.datasets import PLY_PROPERTIES
from microtopo.io import read_ply_header, read_points

SMALL = ["--points", "40000", "--surfaces", "2"]


def synth(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(["synth", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def test_writes_the_data_set(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "synth"
    code, stdout, stderr = synth([out, *SMALL, "--seed", "3", "--quiet"], capsys)
    assert code == 0
    assert stdout == "" and stderr == ""
    assert sorted(p.name for p in out.iterdir()) == [
        "dataset.json",
        "surface_00.ply",
        "surface_01.ply",
    ]
    info = json.loads((out / "dataset.json").read_text())
    assert info["n_points"] == 40_000 and info["n_surfaces"] == 2 and info["seed"] == 3
    assert info["difficulty"] == 0.5
    assert abs(info["label_fraction"] - 0.166) < 0.02
    for surface in info["surfaces"]:
        path = out / surface["file"]
        vertex = read_ply_header(path).element("vertex")
        assert vertex is not None
        assert tuple(p.name for p in vertex.properties) == PLY_PROPERTIES
        cloud = read_points(path)
        assert len(cloud) == surface["n_points"] == 20_000
        assert cloud.labels is not None and cloud.rgb is not None
        assert int(cloud.labels.sum()) == surface["n_engraved"]
        assert surface["meta"]["spacing"] < 0.1


def test_same_seed_same_bytes_other_seed_differs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = {}
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        assert synth([tmp_path / name, *SMALL, "--seed", seed, "-q"], capsys)[0] == 0
        runs[name] = {p.name: p.read_bytes() for p in (tmp_path / name).iterdir()}
    assert runs["a"] == runs["b"]
    assert runs["a"]["surface_00.ply"] != runs["c"]["surface_00.ply"]


def test_progress_per_surface(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, stderr = synth([tmp_path / "out", *SMALL, "--difficulty", "0.2"], capsys)
    assert code == 0
    assert "[1/2] surface_00.ply" in stderr and "[2/2] surface_01.ply" in stderr
    assert "wrote 2 surfaces" in stderr


def test_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    code, _, stderr = synth([out, *SMALL, "-q"], capsys)
    assert code == 2
    assert len(stderr.strip().splitlines()) == 1 and "--overwrite" in stderr
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    code, _, _ = synth([out, *SMALL, "-q", "--overwrite"], capsys)
    assert code == 0 and (out / "dataset.json").is_file() and not (out / "notes.txt").exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--points", "0"], "points"),
        (["--points", "500"], "at least 4,408 points"),
        (["--surfaces", "0"], "surfaces"),
        (["--difficulty", "1.5"], "difficulty"),
        (["--difficulty", "-1"], "difficulty"),
        (["--spacing", "1e-9"], "spacing"),
        (["--spacing", "0"], "spacing"),
        (["--label-fraction", "0.95"], "label_fraction"),
        (["--seed", "-1"], "seed"),
    ],
)
def test_bad_arguments(
    args: list[str], words: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code, _stdout, stderr = synth([out, "--points", "40000", *args], capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("microtopo synth: error: ") and words in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_unparseable_number_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["synth", str(tmp_path / "out"), "--points", "lots"])
    assert exc.value.code == 2
    assert "expected a whole number" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_points_accept_underscores_and_exponents(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, _ = synth([tmp_path / "out", "--points", "2e4", "--surfaces", "1", "-q"], capsys)
    assert code == 0
    assert json.loads((tmp_path / "out" / "dataset.json").read_text())["n_points"] == 20_000
