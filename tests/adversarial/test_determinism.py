"""Determinism: two runs with the same inputs and options write byte-identical TIFF, NPZ,
PLY, LAS and PNG files -- in memory (one or several scales, curved supports, patches),
streamed, and on Dask with two worker processes (``--workers 2``), whose maps are also
the bytes of the streamed run.

(``microtopo synth`` and ``evaluate --jobs 2``: tests/cli/test_synth.py and
tests/cli/test_evaluate.py.)
"""

from __future__ import annotations

from pathlib import Path

import pytest

from microtopo.io import write_points

from ._helpers import cli, sample_cloud

COMPARED = (".tif", ".npz", ".ply", ".las", ".png")


@pytest.fixture(scope="module")
def scan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_points(tmp_path_factory.mktemp("scan") / "scan.ply", sample_cloud(40))


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.suffix in COMPARED}


def twice(
    args: list[object], tmp: Path, capsys: pytest.CaptureFixture[str], suffix: str = ""
) -> dict[str, bytes]:
    """Run ``args`` (``{out}`` marks the output, a folder or a file ending in ``suffix``)
    twice; the files both runs wrote, checked identical."""
    tmp.mkdir(exist_ok=True)
    runs = []
    for k in range(2):
        out = tmp / f"run{k}{suffix}"
        argv = [out if a == "{out}" else a for a in args]
        result = cli(argv, capsys)
        assert result.code == 0, result.err
        runs.append(_files(out) if out.is_dir() else {suffix: out.read_bytes()})
    assert runs[0].keys() == runs[1].keys() and runs[0]
    for name in runs[0]:
        assert runs[0][name] == runs[1][name], name
    return runs[0]


@pytest.mark.parametrize(
    "options",
    [
        ["--points", "--figure"],
        ["--points-format", "las"],
        ["--sigma", "0.2,0.4"],
        ["--support", "quadric"],
        ["--patches", "auto"],
        ["--aggregate", "median", "--gaussian", "exact"],
    ],
    ids=lambda o: " ".join(o),
)
def test_in_memory(
    options: list[str], scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sigma = [] if options[0] == "--sigma" else ["--sigma", "0.3"]
    argv = ["extract", scan, "-o", "{out}", *sigma, *options, "--npz", "-q"]
    got = twice(argv, tmp_path, capsys)
    assert {"depth.tif", "topography.tif", "maps.npz"} <= got.keys()


def test_features(scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["features", scan, "-o", "{out}", "--feature", "ghs+sf+lbp", "--block", "1", "-q"]
    assert list(twice(args, tmp_path, capsys, suffix=".npz")) == [".npz"]


def test_streamed_and_dask_with_two_workers(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("distributed", reason="dask.distributed is not installed")
    common = ["extract", scan, "-o", "{out}", "--sigma", "0.3", "--tile-size", "16"]
    streamed = twice([*common, "--chunk-size", "500", "-q"], tmp_path / "s", capsys)
    on_dask = twice(
        [*common, "--chunk-size", "500", "--workers", "2", "-q"], tmp_path / "d", capsys
    )
    assert on_dask.keys() == streamed.keys()
    for name in streamed:
        assert on_dask[name] == streamed[name], name
