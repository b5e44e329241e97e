"""Memory: every large allocation is estimated first, and refused (or streamed) with a
message before anything is allocated.

``MICROTOPO_MEMORY_LIMIT`` caps the available memory, so the refusals are tested with
small fake limits; ``tracemalloc`` (numpy reports its buffers to it) shows that nothing
large was allocated before the refusal. A scan far larger than memory is a sparse file
(its apparent size costs no disk), read in a child process whose address space is capped,
so that a missing check fails the test instead of the machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from microtopo.errors import InputError, ResourceError
from microtopo.io import write_points
from microtopo.raster import available_memory
from microtopo.scale import ScaleOptions
from microtopo.scale._stream import fit_memory
from microtopo.types import GridSpec

from ._helpers import REPO, assert_refused, cli, sample_cloud, snapshot

LIMIT = "MICROTOPO_MEMORY_LIMIT"


@pytest.fixture(scope="module")
def scan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """900 points over 3 x 3 mm."""
    return write_points(tmp_path_factory.mktemp("scan") / "scan.ply", sample_cloud(30))


@pytest.mark.parametrize(
    ("text", "expected"),
    [("4G", 4 * 2**30), ("512MiB", 512 * 2**20), ("300m", 300 * 2**20), ("1e6", 10**6)],
)
def test_the_limit_variable(text: str, expected: int, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(LIMIT, text)
    assert available_memory() == expected


@pytest.mark.parametrize("text", ["abc", "-1G", "0", "G", "nan"])
def test_a_bad_limit_is_refused(
    text: str,
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(LIMIT, text)
    with pytest.raises(InputError, match=LIMIT):
        available_memory()
    result = cli(["extract", scan, "-o", tmp_path / "out", "-q"], capsys)
    assert_refused(result, inputs=snapshot(scan), outputs=[tmp_path / "out"], match=LIMIT)


EIGHT_SIGMAS = ",".join(str(0.01 * k) for k in range(1, 9))

#: (memory limit, arguments after the scan, what the message says, most bytes allocated
#: before the refusal: far below what the refused allocation needs).
REFUSALS = {
    "grid": ("256M", ["extract", "--resolution", "0.0015"], "grid of .* does not fit", 16),
    "multi-scale stack": (
        "100M",
        ["extract", "--resolution", "0.0045", "--sigma", EIGHT_SIGMAS],
        "8 scales .* need about 9[0-9.]+ MB for the maps but 100.0 MB",
        40,  # the raster (64 B per pixel) is made first; the stack would be 100 MB
    ),
    "tile rows of a streamed grid": (
        "128M",
        ["extract", "--resolution", "0.0015", "--tile-size", "1024"],
        "tiles across the [0-9,]+-pixel-wide grid",
        16,
    ),
    "feature table": (
        "1M",
        ["features", "--stride", "0.1", "--block", "1"],
        "blocks x .* need",
        16,
    ),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_refused_before_allocating(
    case: str,
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    limit, args, phrase, most_mb = REFUSALS[case]
    monkeypatch.setenv(LIMIT, limit)
    out = tmp_path / ("out.npz" if args[0] == "features" else "out")
    tracemalloc.start()
    try:
        result = cli([args[0], scan, "-o", out, *args[1:], "-q"], capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert_refused(result, inputs=snapshot(scan), outputs=[out], match=phrase)
    assert peak < most_mb * 2**20, peak


def test_chunks_too_large_for_memory_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(LIMIT, "1G")
    grid = GridSpec(u0=0.0, v0=0.0, resolution=1.0, rows=100, cols=100)
    with pytest.raises(ResourceError, match=r"a chunk of points: 14\.0 GB"):
        fit_memory(ScaleOptions(chunk_size=10**8), grid, 3.0, n_points=10**9)


def test_the_band_budget_shrinks_to_the_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(LIMIT, "100M")
    grid = GridSpec(u0=0.0, v0=0.0, resolution=1.0, rows=100, cols=100)
    options = fit_memory(ScaleOptions(chunk_size=1000), grid, 3.0, n_points=10**6)
    assert options.band_budget == int(0.4 * 100 * 2**20)


def test_too_large_for_memory_is_streamed(
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """In memory the scan would need 170 B per point, more than the limit allows;
    streamed it fits, and that is what happens, with a log line saying so."""
    monkeypatch.setenv(LIMIT, str(200 * 900))
    out = tmp_path / "out"
    result = cli(["extract", scan, "-o", out, "--sigma", "0.3"], capsys)
    assert result.code == 0, result.err
    assert "streaming out of core" in result.err
    assert json.loads((out / "metadata.json").read_text())["scale"]["mode"] == "streaming"


def test_a_streamed_grid_too_large_to_hold_skips_maps_npz(
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Tiles and bands fit in 4 MB (the band budget shrinks to it), the whole maps of a
    90 000-pixel grid for maps.npz do not: the TIFFs are written, maps.npz is not, and
    the metadata and a warning say why."""
    monkeypatch.setenv(LIMIT, "4M")
    out = tmp_path / "out"
    argv = ["extract", scan, "-o", out, "--resolution", "0.01", "--sigma", "0.05"]
    argv += ["--gaussian", "exact"]  # the recursive filter's wider halo would not fit 4 MB
    argv += ["--tile-size", "64", "--npz", "-q"]
    result = cli(argv, capsys)
    assert result.code == 0, result.err
    assert "maps.npz not written: holding the maps whole needs" in result.err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scale"]["npz"].startswith("not written") and "maps.npz" not in meta["files"]
    assert (out / "topography.tif").is_file() and not (out / "maps.npz").exists()


#: Run commands on a sparse 2e9-point PLY (24 GB apparent, no disk used) in a child whose
#: address space is capped at 4 GiB: a reader or extraction that tried to hold the scan
#: would fail there with a MemoryError, not take the machine down.
HUGE = textwrap.dedent(
    """
    import json, resource, sys
    from pathlib import Path
    resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))
    from microtopo.cli import main
    path = Path(sys.argv[1]) / "huge.ply"
    n = 2_000_000_000
    header = (f"ply\\nformat binary_little_endian 1.0\\nelement vertex {n}\\n"
              "property float x\\nproperty float y\\nproperty float z\\nend_header\\n").encode()
    with open(path, "wb") as f:
        f.write(header)
        f.truncate(len(header) + 12 * n)
    out = {}
    for args in json.loads(sys.argv[2]):
        import contextlib, io
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = main([args[0], str(path), *args[1:], "-q"])
        out[" ".join(args)] = [code, err.getvalue()]
    print(json.dumps(out))
    """
)


def test_a_scan_far_larger_than_memory(tmp_path: Path) -> None:
    commands = [
        ["info"],
        ["extract", "-o", str(tmp_path / "a"), "--support", "cylinder"],
        ["extract", "-o", str(tmp_path / "b"), "--patches", "auto"],
        ["extract", "-o", str(tmp_path / "c"), "--multiscale"],
        ["features", "-o", str(tmp_path / "d.npz")],
        ["train", "-o", str(tmp_path / "e.joblib")],
    ]
    run = subprocess.run(
        [sys.executable, "-c", HUGE, str(tmp_path), json.dumps(commands)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
        env={**__import__("os").environ, LIMIT: "2G"},
    )
    assert run.returncode == 0, run.stderr
    results = json.loads(run.stdout)
    for args in commands:
        code, err = results[" ".join(args)]
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1, (args, err)
        assert "MemoryError" not in err and "not enough memory" not in err, err
        assert np.any([w in err for w in ("whole needs about", "points need about")]), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge.ply"]


@pytest.mark.parametrize("members", [1, 2], ids=["trailer", "counted"])
def test_gzip_text_beyond_the_memory_budget_is_refused_before_it_is_parsed(
    members: int,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The size of gzip text is not known before it is read: a small .xyz.gz that expands
    past the budget is refused before parsing (issue 21). One
    member: its trailer tells the size; a small second member hides it (as a file beyond
    4 GiB does), and the bytes are counted."""
    import gzip

    import microtopo.io.xyz as xyz

    path = tmp_path / "big.xyz.gz"
    with gzip.open(path, "wt", compresslevel=1) as f:
        block = "".join(f"{k % 97} {k % 89} {k % 7}.5\n" for k in range(20_000))
        for _ in range(10):  # 200 k lines, 2.8 MB of text in 0.75 MB of gzip
            f.write(block)
    if members == 2:
        with open(path, "ab") as f:
            f.write(gzip.compress(b"1 2 3\n"))

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("parsed before the size was checked")

    monkeypatch.setattr(xyz.np, "loadtxt", never)
    assert path.stat().st_size < 1_000_000
    monkeypatch.setenv(LIMIT, "2M")
    result = cli(["info", path], capsys)
    assert result.code == 2 and "expands to more than" in result.err
    assert "--chunk-size" in result.err and len(result.err.strip().splitlines()) == 1
