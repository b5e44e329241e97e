"""The command line end to end: outputs per the contract, and every bad input."""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest
import tifffile

from microtopo import PointCloud
from microtopo.cli import main
from microtopo.io import read_points, write_points
from tests.conftest import grid_cloud

CONTRACT_TIFFS = ("depth", "smoothed", "topography", "valleys", "peaks", "count")
METADATA_KEYS = (
    "microtopo_version",
    "input",
    "n_points",
    "plane",
    "resolution",
    "sigma",
    "window_px",
    "grid",
    "units",
    "aggregate",
    "log_floor",
    "timings",
)


def pit(x, y):
    return -0.3 * np.exp(-((x - 3) ** 2 + (y - 3) ** 2) / 0.1) + 0.01 * np.sin(7 * x)


@pytest.fixture
def scan(tmp_path: Path) -> Path:
    xyz = grid_cloud(60, 0.1, pit, jitter=0.2)
    rng = np.random.default_rng(0)
    cloud = PointCloud(
        xyz,
        rgb=rng.integers(0, 255, (len(xyz), 3), dtype=np.uint8),
        labels=(np.hypot(xyz[:, 0] - 3, xyz[:, 1] - 3) < 0.4).astype(int),
        units="mm",
    )
    return write_points(tmp_path / "scan.ply", cloud)


def run_cli(args, capsys):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_extract_writes_the_output_contract(scan, tmp_path, capsys):
    out = tmp_path / "maps"
    code, stdout, err = run_cli(
        ["extract", scan, "-o", out, "--sigma", "0.5", "--points", "--figure", "--quiet"], capsys
    )
    assert code == 0, err
    for name in CONTRACT_TIFFS:
        arr = tifffile.imread(out / f"{name}.tif")
        assert arr.shape == (int(arr.shape[0]), int(arr.shape[1]))
        assert arr.dtype == (np.int32 if name == "count" else np.float32)
        assert (out / f"{name}.png").stat().st_size > 0
    meta = json.loads((out / "metadata.json").read_text())
    for key in METADATA_KEYS:
        assert key in meta
    for key in ("origin", "e1", "e2", "normal"):
        assert len(meta["plane"][key]) == 3
    assert set(meta["grid"]) >= {"rows", "cols", "origin"}
    assert meta["units"] == "mm" and meta["n_points"] == 3600
    assert meta["sigma"] == pytest.approx(0.5)
    assert meta["window_px"] == pytest.approx(6 * 0.5 / meta["resolution"])
    assert meta["input"] == str(scan)
    assert not (out / "maps.npz").exists() and meta["outputs"]["npz"] is False  # on request
    assert tifffile.imread(out / "color.tif").shape == (*meta_shape(meta), 3)
    pts = read_points(out / "points.ply")
    assert len(pts) == 3600
    assert {"topography", "valleys", "peaks", "quality"} <= set(pts.fields)
    np.testing.assert_array_equal(pts.fields["quality"], pts.fields["topography"])  # MeshLab
    header = (out / "points.ply").read_bytes()[:2000].split(b"end_header")[0].decode()
    assert "property float quality" in header
    assert pts.labels is not None and pts.rgb is not None
    assert (out / "overview.png").stat().st_size > 10_000
    assert sorted(meta["files"]) == sorted(p.name for p in out.iterdir())
    assert stdout == ""


def meta_shape(meta: dict) -> tuple[int, int]:
    return (meta["grid"]["rows"], meta["grid"]["cols"])


def test_npz_on_request_holds_the_maps_of_the_tiffs(scan, tmp_path, capsys):
    out = tmp_path / "maps"
    code, _, err = run_cli(["extract", scan, "-o", out, "--npz", "-q"], capsys)
    assert code == 0, err
    with np.load(out / "maps.npz") as npz:
        assert {"depth", "topography", "valleys", "peaks", "count", "rgb", "labels"} <= set(npz)
        for name in CONTRACT_TIFFS:
            tif = tifffile.imread(out / f"{name}.tif")
            assert np.allclose(npz[name], tif, equal_nan=True, atol=1e-6), name
        assert np.array_equal(npz["rgb"], tifffile.imread(out / "color.tif"))


@pytest.mark.parametrize("codec", ["zstd", "deflate", "lzw", "none"])
def test_every_codec_gives_the_same_tiled_maps(codec, scan, tmp_path, capsys):
    out = tmp_path / codec
    code, _, err = run_cli(["extract", scan, "-o", out, "--compression", codec, "-q"], capsys)
    assert code == 0, err
    reference = tmp_path / "reference"
    assert (
        run_cli(["extract", scan, "-o", reference, "--compression", "none", "-q"], capsys)[0] == 0
    )
    for name in CONTRACT_TIFFS:
        with tifffile.TiffFile(out / f"{name}.tif") as tif:
            page = tif.pages.first
            assert page.is_tiled and page.tilewidth == page.tilelength == 512
            want = {"zstd": 50000, "deflate": 8, "lzw": 5, "none": 1}[codec]
            assert page.compression == want
            got = page.asarray()
        assert np.array_equal(got, tifffile.imread(reference / f"{name}.tif"), equal_nan=True)
    assert (
        json.loads((out / "metadata.json").read_text())["outputs"]["tiff"]["compression"] == codec
    )


def test_outputs_and_preview_size_choose_the_files(scan, tmp_path, capsys):
    out = tmp_path / "some"
    argv = ["extract", scan, "-o", out, "--outputs", "topography,valleys", "--preview-size", "16"]
    code, _, err = run_cli([*argv, "-q"], capsys)
    assert code == 0, err
    meta = json.loads((out / "metadata.json").read_text())
    assert sorted(meta["files"]) == sorted(
        ["metadata.json", "topography.tif", "topography.png", "valleys.tif", "valleys.png"]
    )
    step = meta["outputs"]["png_step"]
    rows, cols = meta_shape(meta)
    assert max(rows, cols) > 16 and step == -(-max(rows, cols) // 16)
    from PIL import Image

    with Image.open(out / "valleys.png") as png:
        assert png.mode == "P" and png.size == (
            len(range(0, cols, step)),
            len(range(0, rows, step)),
        )
    full = tmp_path / "full"
    assert run_cli(["extract", scan, "-o", full, "--preview-size", "full", "-q"], capsys)[0] == 0
    with Image.open(full / "valleys.png") as png:
        assert png.size == (cols, rows)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--outputs", "topography,slope"], "the outputs must name maps among"),
        (["--compression", "gzip"], "invalid choice"),
        (["--preview-size", "0"], "--preview-size"),
        (["--fill", "0"], "--fill"),
        (["--fill", "65"], "fill must be a radius of 1 to 64 pixels"),
        (["--plane-method", "level"], "invalid choice"),
    ],
)
def test_bad_output_options_exit_2_before_any_work(argv, message, scan, tmp_path, capsys):
    out = tmp_path / "never"
    try:
        code, _, err = run_cli(["extract", scan, "-o", out, *argv], capsys)
    except SystemExit as exc:  # a usage error, from argparse
        code, err = int(exc.code or 0), capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_terrain_mode_and_fill_from_the_command_line(scan, tmp_path, capsys):
    out = tmp_path / "dem"
    argv = ["extract", scan, "-o", out, "--plane-method", "horizontal", "--fill", "2", "-q"]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["plane"]["normal"] == [0.0, 0.0, 1.0] and meta["plane"]["method"] == "horizontal"
    assert meta["fill"]["radius_px"] == 2
    assert {"height.tif", "height.png", "hillshade.tif", "hillshade.png"} <= set(meta["files"])
    depth, height = tifffile.imread(out / "depth.tif"), tifffile.imread(out / "height.tif")
    np.testing.assert_array_equal(height, -depth)


def test_extract_prints_where_and_logs_the_resolution(scan, tmp_path, capsys):
    code, stdout, err = run_cli(["extract", scan, "-o", tmp_path / "m"], capsys)
    assert code == 0
    assert "maps written to" in stdout
    assert "resolution" in err  # the estimated spacing is printed


@pytest.mark.parametrize(
    ("value", "source"), [("nn", "nearest"), ("mean", "mean"), ("0.2", "given")]
)
def test_resolution_option(scan, tmp_path, capsys, value, source):
    out = tmp_path / "m"
    code, _, err = run_cli(["extract", scan, "-o", out, "-q", "--resolution", value], capsys)
    assert code == 0, err
    meta = json.loads((out / "metadata.json").read_text())
    assert source in meta["resolution_source"]


def test_existing_output_needs_overwrite(scan, tmp_path, capsys):
    out = tmp_path / "maps"
    assert run_cli(["extract", scan, "-o", out, "-q"], capsys)[0] == 0
    stamp = (out / "metadata.json").read_text()
    code, _, err = run_cli(["extract", scan, "-o", out, "-q", "--sigma", "0.3"], capsys)
    assert code == 2 and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert (out / "metadata.json").read_text() == stamp
    code, _, _ = run_cli(
        ["extract", scan, "-o", out, "-q", "--sigma", "0.3", "--overwrite"], capsys
    )
    assert code == 0
    assert json.loads((out / "metadata.json").read_text())["sigma"] == pytest.approx(0.3)


def test_input_is_never_modified(scan, tmp_path, capsys):
    before = scan.read_bytes()
    run_cli(["extract", scan, "-o", tmp_path / "m", "-q", "--points"], capsys)
    assert scan.read_bytes() == before


def write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def ply_header(n: int, fmt: str = "binary_little_endian") -> bytes:
    return (
        f"ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n"
    ).encode()


def bad_inputs(tmp: Path) -> dict[str, tuple[Path, list[str], str]]:
    pts = grid_cloud(10, 1.0).astype(np.float32)
    good_body = pts.tobytes()
    cases = {
        "missing file": (tmp / "nope.ply", [], "not found|does not exist|no such"),
        "unknown format": (write_text(tmp / "a.foo", "1 2 3\n"), [], "format"),
        "empty cloud": (write_text(tmp / "e.xyz", "# nothing\n"), [], "empty|no points"),
        "fewer than 3 points": (write_text(tmp / "two.xyz", "0 0 0\n1 1 1\n"), [], "3 points"),
        "nan coordinates": (
            write_text(tmp / "n.xyz", "0 0 0\n1 0 0\nnan 1 0\n0 1 0\n"),
            [],
            "NaN|non-finite",
        ),
        "collinear": (
            write_text(tmp / "l.xyz", "".join(f"{i} {i} 0\n" for i in range(9))),
            [],
            "collinear",
        ),
        "identical": (write_text(tmp / "i.xyz", "1 1 1\n" * 9), [], "identical"),
        "truncated binary ply": (tmp / "t.ply", [], "truncated|bytes"),
        "counts disagree": (tmp / "c.ply", [], "declares|vertices|expected"),
        "absurd resolution": (tmp / "ok.ply", ["--resolution", "1e9"], "resolution"),
        "tiny sigma": (tmp / "ok.ply", ["--sigma", "1e-9"], "sigma"),
        "huge sigma": (tmp / "ok.ply", ["--sigma", "1e9"], "sigma"),
    }
    (tmp / "t.ply").write_bytes(ply_header(100) + good_body[: len(good_body) // 2])
    (tmp / "c.ply").write_bytes(ply_header(150) + good_body)
    (tmp / "ok.ply").write_bytes(ply_header(100) + good_body)
    return cases


CASES = [
    "missing file",
    "unknown format",
    "empty cloud",
    "fewer than 3 points",
    "nan coordinates",
    "collinear",
    "identical",
    "truncated binary ply",
    "counts disagree",
    "absurd resolution",
    "tiny sigma",
    "huge sigma",
]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_gives_one_line_exit_2_and_no_output(case, tmp_path, capsys):
    src = tmp_path / "inputs"
    src.mkdir()
    path, extra, phrase = bad_inputs(src)[case]
    before = {p: p.read_bytes() for p in src.iterdir()}
    out_parent = tmp_path / "outs"
    out_parent.mkdir()
    code, _, err = run_cli(["extract", path, "-o", out_parent / "maps", *extra], capsys)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if "error" in ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert re.search(phrase, lines[0], re.IGNORECASE), lines[0]
    assert list(out_parent.iterdir()) == []  # no output folder, no partial file
    assert {p: p.read_bytes() for p in src.iterdir()} == before


@pytest.mark.parametrize(
    "args",
    [
        ["--resolution", "0"],
        ["--resolution", "median"],
        ["--sigma", "-1"],
        ["--up", "1,2"],
        ["--window", "nan"],
    ],
)
def test_usage_errors_exit_2(args, scan, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["extract", str(scan), "-o", str(tmp_path / "m"), *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert not (tmp_path / "m").exists()


def test_internal_fault_exits_1_with_a_log(scan, tmp_path, capsys, monkeypatch):
    import microtopo.topography as topo

    def boom(*a, **k):
        raise RuntimeError("simulated fault")

    monkeypatch.setattr(topo, "extract_with", boom)
    code, _, err = run_cli(["extract", scan, "-o", tmp_path / "m"], capsys)
    assert code == 1
    assert "simulated fault" in err and "traceback in" in err
    log = Path(err.split("traceback in ")[1].split(";")[0])
    assert "RuntimeError" in log.read_text()
    log.unlink()
    assert not (tmp_path / "m").exists()


def test_info_text_and_json(scan, capsys):
    code, out, _ = run_cli(["info", scan], capsys)
    assert code == 0 and "3,600 points" in out and "spacing" in out and "labels" in out
    code, out, _ = run_cli(["info", scan, "--json"], capsys)
    info = json.loads(out)
    assert info["n_points"] == 3600 and info["format"] == "ply"
    assert set(info["attributes"]) >= {"rgb", "labels"}
    assert info["spacing"] == pytest.approx(0.1, rel=0.1)
    assert info["spacing_nn"] < info["spacing"]
    assert len(info["bounds"]["min"]) == 3


def test_info_bad_input(tmp_path, capsys):
    code, _, err = run_cli(["info", tmp_path / "missing.ply"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert "microtopo" in capsys.readouterr().out


def test_binary_ply_header_helper_is_valid(tmp_path):
    # guard for the fixtures above: the 'ok' file must read back
    pts = grid_cloud(10, 1.0).astype(np.float32)
    p = tmp_path / "ok.ply"
    p.write_bytes(ply_header(100) + pts.tobytes())
    assert len(read_points(p)) == 100
    assert struct.calcsize("<3f") * 100 == len(pts.tobytes())


def test_outputs_are_byte_identical_across_runs(scan, tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert run_cli(["extract", scan, "-o", out, "-q", "--points"], capsys)[0] == 0
    names = sorted(p.name for p in a.iterdir() if p.suffix in (".tif", ".npz", ".ply", ".png"))
    assert len(names) > 10
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_help_says_where_up_comes_from(capsys):
    """--help matches the behaviour (resolve_up): not a bare '+z' (issue 17)."""
    with pytest.raises(SystemExit):
        main(["extract", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "scanner position" in text and "normals" in text and "else +z" in text


def test_scratch_dir_holds_the_out_of_core_band_files(tmp_path, monkeypatch, capsys) -> None:
    import microtopo.scale._stream as stream

    g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
    scan = write_points(tmp_path / "s.ply", PointCloud(np.c_[g, 0.01 * np.sin(9 * g[:, 0])]))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    parents: list[Path] = []
    original = stream.scratch_folder

    def spy(parent: Path) -> Path:
        parents.append(Path(parent))
        return original(parent)

    monkeypatch.setattr(stream, "scratch_folder", spy)
    argv = ["extract", str(scan), "-o", str(tmp_path / "m"), "-q", "--sigma", "0.4"]
    assert main([*argv, "--chunk-size", "1000", "--scratch-dir", str(scratch)]) == 0
    assert parents == [scratch] and list(scratch.iterdir()) == []  # used, then removed
    assert (tmp_path / "m" / "topography.tif").is_file()
    missing = tmp_path / "nowhere"
    code = main([*argv[:3], str(tmp_path / "m2"), "-q", "--chunk-size", "1000",
                 "--scratch-dir", str(missing)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and str(missing) in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m2").exists()
