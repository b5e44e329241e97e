"""Shared by the adversarial suite: hypothesis settings, hostile files, and the contract a
refused run must keep (one line, the right exit status, the input untouched, no output
and no temporary leftovers)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from microtopo import PointCloud
from microtopo.cli import main
from tests.conftest import REAL_DATA, grid_cloud

REPO = Path(__file__).resolve().parents[2]

#: Reproducible and database-less: CI sees the same examples on every run.
SETTINGS = settings(
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=20,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

#: Generous upper bound for one hostile case (a hang shows as a failure, not a stuck CI).
HANG_SECONDS = 60


def examples(n: int) -> settings:
    """:data:`SETTINGS` with ``n`` examples."""
    return settings(SETTINGS, max_examples=n)


# --------------------------------------------------------------------------- clouds


def relief(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A gentle slope with a pit and ripples: every map has something to show."""
    pit = -0.3 * np.exp(-((x - 2) ** 2 + (y - 2) ** 2) / 0.1)
    return 0.02 * x + pit + 0.01 * np.sin(7 * x)


def sample_cloud(side: int = 40, *, labels: bool = True) -> PointCloud:
    """A small labelled, coloured scan in mm (``side``² points, 0.1 mm spacing)."""
    xyz = grid_cloud(side, 0.1, relief, jitter=0.2)
    rng = np.random.default_rng(0)
    lab = (np.hypot(xyz[:, 0] - 2, xyz[:, 1] - 2) < 0.5).astype(int) if labels else None
    rgb = rng.integers(0, 255, (len(xyz), 3), dtype=np.uint8)
    return PointCloud(xyz, rgb=rgb, labels=lab, units="mm")


def write_samples(folder: Path, cloud: PointCloud | None = None) -> dict[str, Path]:
    """The same small scan in every readable format; keys are the file names."""
    from microtopo.io import write_points

    cloud = sample_cloud(12) if cloud is None else cloud
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    for name in ("scan.ply", "scan.xyz", "scan.csv", "scan.xyz.gz", "scan.npz", "scan.las"):
        out[name] = write_points(folder / name, cloud)
    out["scan.laz"] = write_points(folder / "scan.laz", PointCloud(cloud.xyz, rgb=cloud.rgb))
    from microtopo.io import write_ply

    out["ascii.ply"] = write_ply(folder / "ascii.ply", cloud, binary=False)
    np.save(folder / "scan.npy", cloud.xyz)
    out["scan.npy"] = folder / "scan.npy"
    xyz = cloud.xyz
    head = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {len(xyz)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(xyz)}\n"
    )
    rows = "".join(f"{x} {y} {z}\n" for x, y, z in xyz.tolist())
    (folder / "ascii.pcd").write_text(head + "DATA ascii\n" + rows)
    (folder / "binary.pcd").write_bytes(
        (head + "DATA binary\n").encode() + xyz.astype("<f4").tobytes()
    )
    out["ascii.pcd"], out["binary.pcd"] = folder / "ascii.pcd", folder / "binary.pcd"
    # a mesh: two triangles per grid cell of a 12 x 12 grid
    side = round(len(xyz) ** 0.5)
    ij = np.arange(side * side).reshape(side, side)
    a, b, c, d = ij[:-1, :-1], ij[:-1, 1:], ij[1:, :-1], ij[1:, 1:]
    tris = np.r_[np.c_[a.ravel(), b.ravel(), d.ravel()], np.c_[a.ravel(), d.ravel(), c.ravel()]]
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in xyz.tolist()]
    lines += [f"f {p + 1} {q + 1} {r + 1}" for p, q, r in tris.tolist()]
    (folder / "mesh.obj").write_text("\n".join(lines) + "\n")
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("c", "<f4", 9), ("a", "<u2")])
    rec["c"] = xyz[tris].reshape(len(tris), 9)
    (folder / "mesh.stl").write_bytes(
        b"binary stl".ljust(80, b"\0") + np.uint32(len(tris)).tobytes() + rec.tobytes()
    )
    out["mesh.obj"], out["mesh.stl"] = folder / "mesh.obj", folder / "mesh.stl"
    try:
        import pye57
    except ImportError:
        return out
    e57 = pye57.E57(str(folder / "scan.e57"), mode="w")
    e57.write_scan_raw({"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2]})
    e57.close()
    out["scan.e57"] = folder / "scan.e57"
    return out


#: Small real files (name -> path in the real data folder), when the folder is there.
REAL_FILES = {
    "simple.las": "lidar-laspy-testdata/simple.las",
    "roi.ply": "lithic-usewear-confocal/lithic_tool_roi.ply",
    "sphere.ply": "montbego-rockart-3dhop/4_3_16D_sphere.ply",
    "face.npz": "shrec18-relief-patterns/face.npz",
}


def real_samples() -> dict[str, bytes]:
    """The bytes of :data:`REAL_FILES` that exist (none without the real data)."""
    out = {}
    for name, rel in REAL_FILES.items():
        path = REAL_DATA / rel
        if path.is_file():
            out[name] = path.read_bytes()
    return out


def mutate(data: bytes, edits: list[tuple[float, int]], cut: float | None, head: bool) -> bytes:
    """``data`` with bytes replaced (``edits``: relative position, new byte), near the start
    when ``head`` (headers are where parsing branches), and truncated at ``cut``."""
    out = bytearray(data)
    span = min(len(out), 400) if head else len(out)
    for where, value in edits:
        if span:
            out[int(where * span) % len(out)] = value
    if cut is not None:
        out = out[: int(cut * len(out))]
    return bytes(out)


# ------------------------------------------------------------------------ the contract


def snapshot(*paths: Path) -> dict[Path, bytes]:
    """Every file under ``paths`` (files or folders) with its bytes."""
    files: dict[Path, bytes] = {}
    for p in paths:
        if p.is_file():
            files[p] = p.read_bytes()
        elif p.is_dir():
            files.update({f: f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()})
    return files


_LEFTOVER = re.compile(r"^\..*\.(partial|old)-|^\.microtopo-scratch-")


def leftovers(folder: Path) -> list[str]:
    """Temporary names (partial outputs, set-aside outputs, scratch) in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if _LEFTOVER.search(p.name))


@dataclass
class Result:
    code: int
    out: str
    err: str

    @property
    def lines(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.strip()]


def cli(args: list[Any], capsys: pytest.CaptureFixture[str]) -> Result:
    """Run the command line in this process."""
    capsys.readouterr()
    with no_hang():
        code = main([str(a) for a in args])
    got = capsys.readouterr()
    return Result(code, got.out, got.err)


def cli_process(
    args: list[Any],
    *,
    env: Mapping[str, str] | None = None,
    timeout: float = HANG_SECONDS,
    cwd: Path = REPO,
) -> Result:
    """Run ``python -m microtopo ARGS`` in ``cwd``, stdin empty (killed, and the test
    failed, if it hangs)."""
    src = str(REPO / "src")
    path = os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p)
    run = subprocess.run(
        [sys.executable, "-m", "microtopo", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": path, **(env or {})},
    )
    return Result(run.returncode, run.stdout, run.stderr)


def assert_refused(
    result: Result,
    *,
    inputs: Mapping[Path, bytes],
    outputs: Sequence[Path] = (),
    previous: Mapping[Path, bytes] | None = None,
    code: int = 2,
    match: str | None = None,
) -> None:
    """The contract of a refused run: exit ``code`` (2 bad input, 1 internal fault with a
    log), exactly one line on stderr without a traceback, the inputs' bytes unchanged, no
    output under its final name (or exactly the ``previous`` outputs), no leftovers."""
    assert result.code == code, result.err
    assert len(result.lines) == 1, result.err
    line = result.lines[0]
    assert "Traceback" not in result.err
    if code == 1:
        log = Path(line.split("traceback in ")[1].split(";")[0])
        assert log.is_file(), line
        log.unlink()
    if match is not None:
        assert re.search(match, line, re.IGNORECASE), line
    assert snapshot(*inputs) == dict(inputs), "an input was modified"
    for out in outputs:
        if previous is None:
            assert not out.exists(), f"{out} was written"
        else:
            assert snapshot(out) == dict(previous), f"{out} is not the previous output"
        if out.parent.is_dir():
            assert leftovers(out.parent) == [], leftovers(out.parent)


@contextmanager
def no_hang(seconds: float = HANG_SECONDS) -> Iterator[None]:
    """Fail (instead of hanging) if the block runs for more than ``seconds``."""

    def fail(signum: int, frame: Any) -> None:
        raise AssertionError(f"still running after {seconds} s: a hang")

    previous = signal.signal(signal.SIGALRM, fail)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def wait_for(condition: Callable[[], bool], proc: subprocess.Popen[Any], what: str) -> None:
    """Poll until ``condition()`` holds; fail if ``proc`` ends or it takes too long."""
    deadline = time.monotonic() + HANG_SECONDS
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (status {proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"no {what} after {HANG_SECONDS} s")
        time.sleep(0.02)


def dead_pid() -> int:
    """The id of a process that has ended (for names left by a killed job)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


try:
    from distributed import WorkerPlugin
except ImportError:  # without dask.distributed the tests that use it are skipped
    WorkerPlugin = object


class KillOnce(WorkerPlugin):  # type: ignore[misc,valid-type]
    """A Dask worker plugin: the worker that starts the first task whose key contains
    ``key_part`` dies at once (``os._exit``), as a worker killed by the system does; the
    ``marker`` file makes it happen once for the whole cluster."""

    def __init__(self, key_part: str, marker: str) -> None:
        self.key_part = key_part
        self.marker = marker

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        if finish == "executing" and self.key_part in str(key):
            try:
                fd = os.open(self.marker, os.O_CREAT | os.O_EXCL)
            except FileExistsError:
                return
            os.close(fd)
            os._exit(1)
