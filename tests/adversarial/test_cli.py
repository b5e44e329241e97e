"""Every command of the command line against hostile input.

A refused run: exit status 2 (1 only for an internal fault, with the path of its log),
exactly one line on stderr and no traceback, the inputs' bytes unchanged, no output under
the final name and no temporary leftovers beside it. Mutated files (hypothesis) go
through ``info`` and ``extract``; every other case is a row of a table.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from microtopo import PointCloud
from microtopo.io import write_points
from tests.learn.helpers import BLOCK, small_dataset

from ._helpers import (
    Result,
    assert_refused,
    cli,
    examples,
    leftovers,
    mutate,
    sample_cloud,
    snapshot,
    write_samples,
)
from .test_readers import GENERATED, SAMPLES

FUZZED = sorted(n for n in SAMPLES if not n.startswith(("mesh", "scan.e57")))


def _hostile_run(
    tmp: Path, name: str, data: bytes, command: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """Run ``command`` on ``data`` saved as ``name``: a complete output, or a refusal that
    keeps the contract."""
    src = tmp / ("in" + (".xyz.gz" if name.endswith(".xyz.gz") else Path(name).suffix))
    src.write_bytes(data)
    out = tmp / "out"
    argv = [command[0], src, *(["-o", out] if command[0] != "info" else []), *command[1:]]
    result = cli(argv, capsys)
    if result.code == 0:
        assert src.read_bytes() == data
        if out.exists():
            assert (out / "metadata.json").is_file()
    else:
        assert_refused(result, inputs={src: data}, outputs=[out])


@pytest.mark.parametrize("name", FUZZED)
@examples(10)
@given(
    edits=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), max_size=5),
    cut=st.one_of(st.none(), st.floats(0, 1)),
    head=st.booleans(),
)
def test_mutated_files_through_info_and_extract(
    name: str,
    edits: list[tuple[float, int]],
    cut: float | None,
    head: bool,
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:
    data = mutate(SAMPLES[name], edits, cut, head)
    for command in (["info", "-q"], ["extract", "--sigma", "0.3", "-q"]):
        _hostile_run(tmp_path_factory.mktemp("m"), name, data, command, capsys)


# --------------------------------------------------------------------------- the tables


def _xyz(rows: np.ndarray) -> bytes:
    return "".join(" ".join(repr(v) for v in r) + "\n" for r in rows.tolist()).encode()


def _cloud_file(tmp: Path, name: str, cloud: PointCloud) -> Path:
    return write_points(tmp / name, cloud)


GRID = sample_cloud(20).xyz


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The hostile input files of the tables (built once, checked unchanged after every
    case)."""
    tmp = tmp_path_factory.mktemp("hostile")
    files = {f"sample-{k}": v for k, v in write_samples(tmp / "samples").items()}
    nan = GRID.copy()
    nan[5] = [np.nan, 0, 0]
    edge_on = np.c_[np.zeros(len(GRID)), GRID[:, 0], GRID[:, 1]]
    one_class = sample_cloud(20, labels=False)
    texts = {
        "nan.xyz": _xyz(nan),
        "inf.xyz": _xyz(np.where(np.arange(len(GRID))[:, None] == 7, np.inf, GRID)),
        "collinear.xyz": _xyz(np.c_[np.arange(50.0), 2 * np.arange(50.0), np.zeros(50)]),
        "identical.xyz": _xyz(np.ones((50, 3))),
        "almost-identical.xyz": _xyz(np.r_[np.zeros((100, 3)), np.eye(3)[:2]]),
        "edge-on.xyz": _xyz(edge_on),
        "two.xyz": b"0 0 0\n1 1 1\n",
        "empty.xyz": b"# no points\n",
        "truncated.ply": GENERATED["scan.ply"][:-100],
        "not-a-model.joblib": b"\x80\x04garbage",
        "degenerate.obj": b"".join(f"v {x} {y} 0\n".encode() for x, y in GRID[:10, :2])
        + b"f 1 1 1\n" * 1000,
        "huge.xyz": _xyz(np.c_[GRID[:, :2], np.where(np.arange(len(GRID)) % 2, 1e308, -1e308)]),
    }
    for name, data in texts.items():
        (tmp / name).write_bytes(data)
        files[name] = tmp / name
    files["grid.ply"] = _cloud_file(tmp, "grid.ply", sample_cloud(20))
    files["one-class.ply"] = _cloud_file(
        tmp, "one-class.ply", PointCloud(one_class.xyz, labels=np.ones(len(GRID), int))
    )
    files["no-colour.ply"] = _cloud_file(tmp, "no-colour.ply", PointCloud(GRID, units="mm"))
    single = tmp / "single-class-set"
    single.mkdir()
    for k in range(2):
        _cloud_file(single, f"s{k}.ply", PointCloud(GRID + k, labels=np.ones(len(GRID), int)))
    files["single-class-set"] = single
    (tmp / "empty-folder").mkdir()
    files["empty-folder"] = tmp / "empty-folder"
    files["points.npz"] = _cloud_file(tmp, "points.npz", sample_cloud(20))
    (tmp / "loop-a").symlink_to(tmp / "loop-b")
    (tmp / "loop-b").symlink_to(tmp / "loop-a")
    files["loop-a"] = tmp / "loop-a"
    corrupt = tmp / "corrupt-maps"
    corrupt.mkdir()
    (corrupt / "metadata.json").write_text(
        '{"grid": {"origin": [0, 0], "resolution": 1, "rows": 2, "cols": 2}}'
    )
    (corrupt / "maps.npz").write_bytes(b"\x80\x04 not a zip")
    files["corrupt-maps"] = corrupt
    return files


#: (command line with {placeholders}, what the message must say). ``{out}`` is the output
#: (it must not appear), ``{name}`` an input of :func:`inputs`.
CASES: dict[str, tuple[str, str]] = {
    # extract: bad data
    "extract nan": ("extract {nan.xyz} -o {out}", "NaN or infinite"),
    "extract coordinates of 1e308": ("extract {huge.xyz} -o {out}", "overflow"),
    "extract up of 1e308": ("extract {grid.ply} -o {out} --up 1e308,1e308,1e308", "moderate"),
    "extract a link loop": ("extract {loop-a} -o {out}", "leads nowhere"),
    "extract a mesh of degenerate faces": ("extract {degenerate.obj} -o {out}", "pixel centre"),
    "features a corrupt maps.npz": ("features {corrupt-maps} -o {out}.npz", "not a readable"),
    "synth spacing 1e-300": ("synth {out} --spacing 1e-300", "spacing of at least"),
    "extract inf": ("extract {inf.xyz} -o {out}", "NaN or infinite"),
    "extract collinear": ("extract {collinear.xyz} -o {out}", "collinear"),
    "extract identical": ("extract {identical.xyz} -o {out}", "identical"),
    "extract edge-on from up": ("extract {edge-on.xyz} -o {out}", "edge-on.*--up"),
    "extract two points": ("extract {two.xyz} -o {out}", "3 points"),
    "extract no points": ("extract {empty.xyz} -o {out}", "empty"),
    "extract truncated": ("extract {truncated.ply} -o {out}", "truncated|bytes"),
    "extract cylinder on 3 places": (
        "extract {almost-identical.xyz} -o {out} --support cylinder",
        "cylinder",
    ),
    "extract quadric on 3 places": (
        "extract {almost-identical.xyz} -o {out} --support quadric",
        "quadric|grid",
    ),
    "extract patches, identical": ("extract {identical.xyz} -o {out} --patches auto", "identical"),
    # extract: extreme options
    "extract resolution 1e-9": ("extract {grid.ply} -o {out} --resolution 1e-9", "pixels"),
    "extract resolution 1e-300": ("extract {grid.ply} -o {out} --resolution 1e-300", "pixels"),
    "extract resolution 1e9": ("extract {grid.ply} -o {out} --resolution 1e9", "resolution"),
    "extract sigma 1e-9": ("extract {grid.ply} -o {out} --sigma 1e-9", "sigma"),
    "extract sigma 1e9": ("extract {grid.ply} -o {out} --sigma 1e9", "sigma"),
    "extract window 1e-6": ("extract {grid.ply} -o {out} --window 1e-6", "sigma"),
    "extract sigmas, one absurd": ("extract {grid.ply} -o {out} --sigma 0.3,1e9", "sigma"),
    "extract sigma -1": ("extract {grid.ply} -o {out} --sigma -1", "finite number > 0"),
    "extract up 0,0,0": ("extract {grid.ply} -o {out} --up 0,0,0", "up"),
    "extract up nan": ("extract {grid.ply} -o {out} --up nan,0,1", "up"),
    "extract tile size 17": ("extract {grid.ply} -o {out} --tile-size 17", "multiple of 16"),
    "extract chunk size 0": ("extract {grid.ply} -o {out} --chunk-size 0", "integer >= 1"),
    "extract chunk size 1": ("extract {grid.ply} -o {out} --chunk-size 1", ">= 100 points"),
    "extract workers 1000": ("extract {grid.ply} -o {out} --workers 1000", "per core"),
    "extract unreachable scheduler": (
        "extract {grid.ply} -o {out} --scheduler tcp://127.0.0.1:1",
        "cannot reach a Dask scheduler",
    ),
    "extract workers 0": ("extract {grid.ply} -o {out} --workers 0", "integer >= 1"),
    "extract mesh out of core": (
        "extract {sample-mesh.obj} -o {out} --chunk-size 100",
        "mesh",
    ),
    "extract unknown format": ("extract {grid.ply} -o {out} --format bogus", "unknown format"),
    "extract unknown gaussian": (
        "extract {grid.ply} -o {out} --chunk-size 100 --gaussian iir",
        "invalid choice",
    ),
    "extract points out of core": (
        "extract {grid.ply} -o {out} --tile-size 16 --points",
        "--points",
    ),
    # extract: bad paths
    "extract missing input": ("extract {grid.ply}.missing -o {out}", "does not exist"),
    "extract folder as input": ("extract {empty-folder} -o {out}", "folder"),
    "extract output is a file": ("extract {grid.ply} -o {two.xyz}", "not a folder"),
    "extract output parent missing": ("extract {grid.ply} -o {out}/a/b", "does not exist"),
    "extract output holds the input": (
        "extract {grid.ply} -o {grid.ply}/.. --overwrite",
        "would replace the input",
    ),
    "extract output is the input": ("extract {grid.ply} -o {grid.ply} --overwrite", "replace"),
    # demo
    "demo output is a file": ("demo -o {two.xyz}", "not a folder"),
    "demo no points": ("demo -o {out} --n-points 0", "integer >= 1"),
    # info
    "info missing": ("info {grid.ply}.missing", "does not exist"),
    "info truncated": ("info {truncated.ply}", "truncated|bytes"),
    "info unknown suffix": ("info {not-a-model.joblib}", "suffix"),
    # synth
    "synth points -5": ("synth {out} --points -5", ">= 1"),
    "synth difficulty 5": ("synth {out} --difficulty 5", "difficulty"),
    "synth spacing 0": ("synth {out} --spacing 0", "spacing"),
    "synth spacing nan": ("synth {out} --spacing nan", "spacing"),
    "synth label fraction 2": ("synth {out} --label-fraction 2", "label_fraction"),
    "synth no surfaces": ("synth {out} --surfaces 0", "surfaces"),
    "synth 1e15 points": ("synth {out} --points 1e15", "per surface"),
    "synth too few points": ("synth {out} --points 10", "points"),
    "synth output is a file": ("synth {two.xyz}", "not a folder"),
    # features
    "features missing": ("features {grid.ply}.missing -o {out}.npz", "does not exist"),
    "features folder without maps": ("features {empty-folder} -o {out}.npz", "maps.npz"),
    "features block 1e9": ("features {grid.ply} -o {out}.npz --block 1e9", "block"),
    "features bogus feature": ("features {grid.ply} -o {out}.npz --feature bogus", "feature"),
    "features colour without colours": (
        "features {no-colour.ply} -o {out}.npz --representation color",
        "colour",
    ),
    "features inverted value range": (
        "features {grid.ply} -o {out}.npz --value-range 1,0",
        "LO < HI",
    ),
    "features output parent missing": ("features {grid.ply} -o {out}/a/f.npz", "does not exist"),
    "features output is the input": (
        "features {points.npz} -o {points.npz} --overwrite",
        "would replace the input",
    ),
    "features output exists": ("features {grid.ply} -o {points.npz}", "exists"),
    # evaluate
    "evaluate empty folder": ("evaluate {empty-folder} -o {out}", "no point-cloud file"),
    "evaluate single class": (
        "evaluate {single-class-set} -o {out} --methods depth:ghs --block 1",
        "only class",
    ),
    "evaluate one fold": ("evaluate {single-class-set} -o {out} --folds 1", "folds"),
    "evaluate missing": ("evaluate {out}.missing -o {out}", "not|exist"),
    "evaluate output is the data set": (
        "evaluate {single-class-set} -o {single-class-set} --overwrite",
        "would replace the input",
    ),
    # train
    "train single class (file)": (
        "train {one-class.ply} -o {out}.joblib --model blocks --block 1",
        "only class",
    ),
    "train single class (set)": ("train {single-class-set} -o {out}.joblib", "only"),
    "train output is a folder": ("train {one-class.ply} -o {empty-folder}", "folder"),
    "train output exists": ("train {one-class.ply} -o {two.xyz}", "exists"),
    "train output is the input": (
        "train {one-class.ply} -o {one-class.ply} --overwrite",
        "would replace the input",
    ),
    "train output is the data set": (
        "train {single-class-set} -o {single-class-set} --overwrite",
        "would replace the input",
    ),
    "train a surface named twice": (
        "train {single-class-set} -o {out}.joblib --surfaces 0 0",
        "named twice",
    ),
    "train learning rate nan": (
        "train {one-class.ply} -o {out}.joblib --learning-rate nan",
        "finite number > 0",
    ),
    "classify output is the model": (
        "classify {not-a-model.joblib} {grid.ply} -o {not-a-model.joblib} --overwrite",
        "would replace the input",
    ),
    "classify stride nan": (
        "classify {not-a-model.joblib} {grid.ply} -o {out} --stride nan",
        "finite number > 0",
    ),
    "features min valid nan": ("features {grid.ply} -o {out}.npz --min-valid nan", "fraction"),
    "features value range nan": ("features {grid.ply} -o {out}.npz --value-range nan,1", "LO < HI"),
    "evaluate buffer nan": ("evaluate {single-class-set} -o {out} --buffer nan", "finite number"),
    "synth difficulty nan": ("synth {out} --difficulty nan", "difficulty"),
    "extract cutoff nan": ("extract {grid.ply} -o {out} --cutoff nan", "cutoff"),
    # classify
    "classify corrupt model": ("classify {not-a-model.joblib} {grid.ply} -o {out}", "model"),
    "classify a scan as model": ("classify {grid.ply} {grid.ply} -o {out}", "model"),
    "classify missing model": ("classify {out}.joblib {grid.ply} -o {out}", "exist|not found"),
    "classify threshold 2": (
        "classify {not-a-model.joblib} {grid.ply} -o {out} --threshold 2",
        "probability",
    ),
}


def _argv(template: str, files: dict[str, Path], out: Path) -> list[str]:
    names = {**{k: str(v) for k, v in files.items()}, "out": str(out)}
    fill = re.compile(r"\{([^}]+)\}")
    return [fill.sub(lambda m: names[m[1]], part) for part in template.split()] + ["-q"]


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_case(
    case: str, inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    template, phrase = CASES[case]
    out = tmp_path / "out"
    before = snapshot(*inputs.values())
    argv = _argv(template, inputs, out)
    try:
        result = cli(argv, capsys)
    except SystemExit as exc:  # a usage error, from argparse
        result = Result(int(exc.code or 0), "", capsys.readouterr().err)
    outputs = [out, out.with_name("out.npz"), out.with_name("out.joblib"), out / "a"]
    assert_refused(result, inputs=before, outputs=outputs, match=phrase)


# ---------------------------------------------------- successes that must stay successes


@pytest.mark.parametrize(
    ("case", "make"),
    [
        ("duplicate points", lambda xyz: np.repeat(xyz, 4, axis=0)),
        ("1e9 offset", lambda xyz: xyz + 1e9),
        ("-1e9 offset and duplicates", lambda xyz: np.r_[xyz, xyz] - 1e9),
    ],
)
def test_offsets_and_duplicates_give_the_same_maps(
    case: str,
    make: Callable[[np.ndarray], np.ndarray],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A scan far from the origin, or with every point repeated: the same topography."""
    import tifffile

    maps = {}
    for name, xyz in (("ref", GRID), (case, make(GRID))):
        src = write_points(tmp_path / f"{len(maps)}.ply", PointCloud(xyz))
        out = tmp_path / f"out{len(maps)}"
        result = cli(
            ["extract", src, "-o", out, "--resolution", "0.1", "--sigma", "0.3", "-q"], capsys
        )
        assert result.code == 0, result.err
        maps[name] = tifffile.imread(out / "topography.tif")
    ref, got = maps["ref"], maps[case]
    assert ref.shape == got.shape
    scale = np.nanmax(np.abs(ref))
    assert np.nanmax(np.abs(ref - got)) <= 1e-5 * scale


def test_single_class_labels_extract_fine(
    inputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    result = cli(["extract", inputs["one-class.ply"], "-o", out, "--sigma", "0.3", "-q"], capsys)
    assert result.code == 0 and result.err == ""
    assert (out / "labels.tif").is_file() and leftovers(tmp_path) == []


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A small trained model and a scan it can classify."""
    root = tmp_path_factory.mktemp("model")
    data = small_dataset(root / "set", surfaces=2, seed=3)
    path = root / "model.joblib"
    argv = ["train", data, "-o", path, "--model", "blocks", "--block", BLOCK,
            "--n-estimators", "5", "-q"]  # fmt: skip
    from microtopo.cli import main

    assert main([str(a) for a in argv]) == 0
    return path, data / "surface_01.ply"


def test_classify_the_model_as_its_own_scan(
    model: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = model
    before = snapshot(path)
    result = cli(["classify", path, path, "-o", tmp_path / "out", "-q"], capsys)
    assert_refused(result, inputs=before, outputs=[tmp_path / "out"], match="suffix|format")


@pytest.mark.parametrize(
    ("transform", "extra", "phrase"),
    [
        ("metres", ["--units", "m"], "unit"),
        ("coarse", [], "spacing|resolution"),
        ("tiny", [], "block|small|smaller"),
    ],
)
def test_classify_refuses_scans_the_model_cannot_describe(
    model: tuple[Path, Path],
    transform: str,
    extra: list[str],
    phrase: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from microtopo.io import read_points

    path, scan = model
    cloud = read_points(scan)
    if transform == "coarse":
        cloud = cloud.subset(np.arange(0, len(cloud), 9))
    elif transform == "tiny":
        cloud = cloud.subset(np.flatnonzero(cloud.xyz[:, 0] < cloud.xyz[:, 0].min() + 0.5))
    src = write_points(tmp_path / "scan.ply", PointCloud(cloud.xyz, rgb=cloud.rgb))
    before = snapshot(src, path)
    out = tmp_path / "out"
    result = cli(["classify", path, src, "-o", out, *extra, "-q"], capsys)
    assert_refused(result, inputs=before, outputs=[out], match=phrase)
