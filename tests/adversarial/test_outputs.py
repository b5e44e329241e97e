"""Outputs and the file system: a full disk (simulated: a writer that fails with ENOSPC
after leaving a partial file), a read-only or unreadable output folder, an empty one, a
rename that fails half-way, and what killed jobs leave behind.

Always: a one-line error naming the output and the reason, no partial output under the
final name, previous outputs intact (``--overwrite``), no temporary leftovers.
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import microtopo._atomic as atomic
from microtopo.errors import MicrotopoIOError
from microtopo.io import write_points

from ._helpers import assert_refused, cli, dead_pid, leftovers, sample_cloud, snapshot

SIGMA = ["--sigma", "0.3", "-q"]


@pytest.fixture(scope="module")
def scan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_points(tmp_path_factory.mktemp("scan") / "scan.ply", sample_cloud(30))


def disk_full_after(calls: int) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Wrap a writer so that its call number ``calls + 1`` leaves a partial file (when it
    is given a path) and fails as a full disk does."""

    def wrap(original: Callable[..., Any]) -> Callable[..., Any]:
        seen = []

        def faulty(*args: Any, **kwargs: Any) -> Any:
            seen.append(1)
            if len(seen) <= calls:
                return original(*args, **kwargs)
            path = next((a for a in args if isinstance(a, str | os.PathLike)), None)
            if path is not None:
                Path(path).write_bytes(b"half a file")
            raise OSError(
                errno.ENOSPC, os.strerror(errno.ENOSPC), None if path is None else str(path)
            )

        return faulty

    return wrap


def _resolve(target: str) -> tuple[Any, str]:
    """The object holding ``a.b.c.name`` (a module, or a class in one) and ``name``."""
    import importlib

    parts = target.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            owner: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:-1]:
            owner = getattr(owner, attr)
        return owner, parts[-1]
    raise AssertionError(target)


#: (function that fails, how many calls succeed first, command line after the input)
FULL_DISK = {
    "extract, a TIFF": ("microtopo.outputs.maps.write_tiff", 2, ["extract"]),
    "extract, a PNG": ("microtopo.viz._render.write_png", 1, ["extract"]),
    "extract, maps.npz": ("microtopo.outputs.maps.write_arrays", 0, ["extract", "--npz"]),
    "extract, points.ply": ("microtopo.io.ply.write_ply", 0, ["extract", "--points"]),
    "extract --multiscale": ("microtopo.outputs.maps.write_tiff", 1, ["extract", "--multiscale"]),
    "streaming, scratch": (
        "microtopo.scale._store.BucketWriter.append",
        0,
        ["extract", "--tile-size", "16"],
    ),
    "streaming, a tiled TIFF": (
        "microtopo.io.tiff.write_tiff",
        3,
        ["extract", "--tile-size", "16"],
    ),
    "features": ("microtopo.io.numpy_formats.write_arrays", 0, ["features"]),
}


@pytest.mark.parametrize("case", sorted(FULL_DISK))
@pytest.mark.parametrize("previous", [False, True], ids=["new", "overwrite"])
def test_full_disk(
    case: str,
    previous: bool,
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    target, calls, command = FULL_DISK[case]
    out = tmp_path / ("out.npz" if command[0] == "features" else "out")
    extra = ["--window", "6", "-q"] if command[0] == "features" else SIGMA
    argv = [command[0], scan, "-o", out, *command[1:], *extra]
    old: dict[Path, bytes] | None = None
    if previous:
        assert cli(argv, capsys).code == 0
        old = snapshot(out)
        argv.append("--overwrite")
    owner, name = _resolve(target)
    monkeypatch.setattr(owner, name, disk_full_after(calls)(getattr(owner, name)))
    result = cli(argv, capsys)
    assert_refused(
        result,
        inputs=snapshot(scan),
        outputs=[out],
        previous=old,
        match=r"cannot write .*: the disk is full .*free space",
    )


def test_synth_on_a_full_disk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import microtopo.io

    monkeypatch.setattr(microtopo.io, "write_ply", disk_full_after(1)(microtopo.io.write_ply))
    out = tmp_path / "set"
    result = cli(["synth", out, "--surfaces", "2", "--points", "20000", "-q"], capsys)
    assert_refused(result, inputs={}, outputs=[out], match="disk is full")


def test_read_only_output_folder(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders; the simulated cases below cover it")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        result = cli(["extract", scan, "-o", folder / "out", *SIGMA], capsys)
        assert_refused(result, inputs=snapshot(scan), outputs=[folder / "out"], match="writable")
    finally:
        folder.chmod(0o755)


def test_output_folder_not_writable_simulated(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    real = os.access

    def access(path: Any, mode: int, **kw: Any) -> bool:
        return False if Path(path) == tmp_path and mode == os.W_OK else real(path, mode, **kw)

    monkeypatch.setattr(os, "access", access)
    for argv in (["extract", scan, "-o", tmp_path / "out", *SIGMA],
                 ["features", scan, "-o", tmp_path / "f.npz", "-q"],
                 ["synth", tmp_path / "out", "-q"]):  # fmt: skip
        result = cli(argv, capsys)
        assert_refused(result, inputs=snapshot(scan), outputs=[tmp_path / "out"], match="writable")


def test_permission_denied_while_writing(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The folder looked writable but creating the temporary output is refused (an ACL,
    a read-only mount): the reason, not a traceback."""

    def mkdtemp(*a: Any, **k: Any) -> str:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(tmp_path))

    monkeypatch.setattr(atomic.tempfile, "mkdtemp", mkdtemp)
    result = cli(["extract", scan, "-o", tmp_path / "out", *SIGMA], capsys)
    assert_refused(
        result, inputs=snapshot(scan), outputs=[tmp_path / "out"], match="permission denied"
    )


def test_unreadable_output_folder(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    real = Path.iterdir

    def iterdir(self: Path) -> Any:
        if self == out:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return real(self)

    monkeypatch.setattr(Path, "iterdir", iterdir)
    result = cli(["extract", scan, "-o", out, *SIGMA], capsys)
    assert result.code == 2 and len(result.lines) == 1
    assert "cannot look into the output folder" in result.err and "permission denied" in result.err
    assert out.is_dir()


def test_an_empty_output_folder_is_used(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    assert cli(["extract", scan, "-o", out, *SIGMA], capsys).code == 0
    assert (out / "metadata.json").is_file() and leftovers(tmp_path) == []


def test_a_rename_that_fails_puts_the_previous_outputs_back(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    assert cli(["extract", scan, "-o", out, *SIGMA], capsys).code == 0
    old = snapshot(out)
    real = os.replace

    def replace(src: Any, dst: Any) -> None:
        if Path(dst) == out and ".partial-" in str(src):
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    result = cli(["extract", scan, "-o", out, "--overwrite", *SIGMA], capsys)
    assert_refused(result, inputs=snapshot(scan), outputs=[out], previous=old, match="cannot write")


def _left_by(pid: int, monkeypatch: pytest.MonkeyPatch, stem: str) -> str:
    """A temporary name as process ``pid`` of this host would have made it."""
    with monkeypatch.context() as m:
        m.setattr(atomic.os, "getpid", lambda: pid)
        return atomic.temp_prefix(stem) + "k1ll3d"


def test_what_killed_jobs_left_is_cleaned_up(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGKILL runs no cleanup; the next job writing beside its leftovers removes them --
    but not those of a job still running."""
    dead = dead_pid()
    stale = [
        tmp_path / _left_by(dead, monkeypatch, ".out.partial-"),
        tmp_path / _left_by(dead, monkeypatch, ".microtopo-scratch-"),
    ]
    alive = tmp_path / _left_by(os.getppid(), monkeypatch, ".out.partial-")
    for folder in [*stale, alive]:
        folder.mkdir()
        (folder / "depth.tif").write_bytes(b"half a file")
    assert (
        cli(["extract", scan, "-o", tmp_path / "out", "--tile-size", "16", *SIGMA], capsys).code
        == 0
    )
    assert leftovers(tmp_path) == [alive.name]
    assert (tmp_path / "out" / "metadata.json").is_file()


def test_outputs_set_aside_by_a_killed_swap_come_back(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A kill between the two renames of a swap leaves the previous outputs aside and
    nothing under the final name: the next job puts them back first."""
    out = tmp_path / "out"
    assert cli(["extract", scan, "-o", out, *SIGMA], capsys).code == 0
    old = snapshot(out)
    aside = tmp_path / _left_by(dead_pid(), monkeypatch, ".out.old-")
    aside.mkdir()
    out.rename(aside / "out")
    with pytest.raises(MicrotopoIOError, match="--overwrite"):
        atomic.check_output_dir(out)
    assert {p.relative_to(out): b for p, b in snapshot(out).items()} == {
        p.relative_to(out): b for p, b in old.items()
    }
    assert leftovers(tmp_path) == []


def test_a_folder_another_run_completed_meanwhile_is_kept(tmp_path: Path) -> None:
    """--overwrite is checked again at the swap: of two runs to one folder without it, the
    one that finishes second fails and leaves the first one's outputs as they were."""
    out = tmp_path / "out"
    refused = pytest.raises(MicrotopoIOError, match="written by another run")
    with refused, atomic.atomic_output_dir(out) as tmp:
        (tmp / "mine.txt").write_text("second run")
        out.mkdir()  # the other run's swap, while this one was writing
        (out / "theirs.txt").write_text("first run")
    assert sorted(p.name for p in out.iterdir()) == ["theirs.txt"]
    assert leftovers(tmp_path) == [] and (out / "theirs.txt").read_text() == "first run"
    with atomic.atomic_output_dir(out, overwrite=True) as tmp:  # --overwrite replaces it
        (tmp / "mine.txt").write_text("third run")
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]


def test_a_file_another_run_completed_meanwhile_is_kept(tmp_path: Path) -> None:
    """The same for an output file (features, train, a points file): placed only if its
    name is still free at that moment."""
    out = tmp_path / "f.npz"
    refused = pytest.raises(MicrotopoIOError, match=r"output file .* written by another run")
    with refused, atomic.atomic_file(out) as tmp:
        tmp.write_text("second run")
        out.write_text("first run")  # the other run's rename, while this one was writing
    assert out.read_text() == "first run" and leftovers(tmp_path) == []
    with atomic.atomic_file(out, overwrite=True) as tmp:  # --overwrite replaces it
        tmp.write_text("third run")
    assert out.read_text() == "third run" and leftovers(tmp_path) == []


def test_two_concurrent_extractions_one_wins(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The CLI view of the same: the run that swaps second exits 2 with one line."""
    import microtopo.outputs._writer as writer

    out = tmp_path / "out"
    other = tmp_path / "other"
    assert cli(["extract", scan, "-o", other, *SIGMA], capsys).code == 0
    original = writer.FileJobs.run

    def run_then_the_other_run_finishes(self: writer.FileJobs, **kw: object) -> list[str]:
        names = original(self, **kw)  # type: ignore[arg-type]
        if not out.exists():
            shutil.copytree(other, out)
        return names

    monkeypatch.setattr(writer.FileJobs, "run", run_then_the_other_run_finishes)
    result = cli(["extract", scan, "-o", out, *SIGMA], capsys)
    assert result.code == 2 and "written by another run" in result.err
    assert len(result.err.strip().splitlines()) == 1

    def named(files: dict[Path, bytes]) -> dict[str, bytes]:
        return {path.name: data for path, data in files.items()}

    assert named(snapshot(out)) == named(snapshot(other))  # the first run's files, intact
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("case", ["empty", "dangling link", "name too long", "path too long"])
def test_an_output_path_that_cannot_be_written_is_refused_before_any_work(
    case: str,
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import microtopo.topography as topography

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the work started")

    monkeypatch.setattr(topography, "extract", never)
    if case == "empty":
        out, phrase = "", "the output path is empty"
    elif case == "dangling link":
        out, phrase = str(tmp_path / "link"), "which does not exist"
        os.symlink(tmp_path / "nowhere" / "maps", out)
    elif case == "name too long":
        out, phrase = str(tmp_path / ("x" * 250)), "choose a shorter output name"
    else:  # beyond PATH_MAX: before, exit 1 (an OSError from the first look at it)
        out, phrase = str(tmp_path.joinpath(*["d" * 200] * 22, "out")), "shorter output path"
    result = cli(["extract", scan, "-o", out, *SIGMA], capsys)
    assert result.code == 2 and phrase in result.err
    assert len(result.err.strip().splitlines()) == 1
    assert leftovers(tmp_path) == []


def test_no_output_replaces_a_file_the_command_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The inputs are the files read, not only the paths named (issue 21): a data set's
    surfaces (wherever dataset.json puts them), a maps folder's files; a demo folder that
    holds other files is not taken for a previous demo."""
    import json

    ds = tmp_path / "ds"
    assert cli(["synth", ds, "--surfaces", "2", "--points", "20000", "-q"], capsys).code == 0
    maps = tmp_path / "maps"
    assert cli(["extract", ds / "surface_00.ply", "-o", maps, *SIGMA], capsys).code == 0
    elsewhere = tmp_path / "ev"
    elsewhere.mkdir()
    info = json.loads((ds / "dataset.json").read_text())
    info["files"] = [f"../ds/{name}" for name in info["files"]]
    (elsewhere / "dataset.json").write_text(json.dumps(info))
    demo = tmp_path / "demo"
    assert cli(["demo", "-o", demo, "--n-points", "20000", "-q"], capsys).code == 0
    (demo / "notes.txt").write_text("the user's own file")
    before = snapshot(ds, maps, elsewhere, demo)
    cases = [
        ["train", ds, "-o", ds / "surface_00.ply", "--overwrite", "-q"],
        ["features", maps, "-o", maps / "topography.tif", "--overwrite", "-q"],
        ["evaluate", elsewhere, "-o", ds, "--overwrite", "-q"],
        ["demo", "-o", demo, "--n-points", "20000", "-q"],
    ]
    for argv in cases:
        result = cli(argv, capsys)
        assert result.code == 2, argv
        assert len(result.err.strip().splitlines()) == 1, result.err
    assert snapshot(ds, maps, elsewhere, demo) == before


def test_an_interruption_just_after_the_staging_folder_is_made_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGINT landing right after mkdtemp returns (a loaded machine descheduling the job
    there): the folder was made but not yet known to the cleanup, and was left behind."""
    import signal
    import tempfile

    real = tempfile.mkdtemp

    def mkdtemp_then_sigint(*args: Any, **kwargs: Any) -> str:
        made = real(*args, **kwargs)
        signal.raise_signal(signal.SIGINT)  # the default handler: KeyboardInterrupt
        return made

    monkeypatch.setattr(atomic.tempfile, "mkdtemp", mkdtemp_then_sigint)
    with pytest.raises(KeyboardInterrupt), atomic.atomic_output_dir(tmp_path / "out") as tmp:
        (tmp / "a.txt").write_text("never")
    assert leftovers(tmp_path) == [] and not (tmp_path / "out").exists()
