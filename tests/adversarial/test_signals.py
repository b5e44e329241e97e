"""Interrupted runs: SIGINT, SIGTERM and SIGKILL during ``extract`` (in memory and
streamed) and ``synth``, and a Dask worker killed during a job.

What an interruption leaves (see ``docs/reliability.md``): the previous outputs (with
``--overwrite``) or none, never a mix; no temporary files after SIGINT or SIGTERM (exit
status 130 or 143, one line); after SIGKILL, temporary names tagged with the dead
process, which the next run removes; a streamed run reruns cleanly.

The runs are child processes in which one library function stalls after doing its work
(``_stall.py``), so that the signal arrives at a known point of the job.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from microtopo.io import write_points

from ._helpers import (
    HANG_SECONDS,
    REPO,
    KillOnce,
    cli,
    leftovers,
    sample_cloud,
    snapshot,
    wait_for,
)

SIGMA = ["--sigma", "0.3", "-q"]


@pytest.fixture(scope="module")
def scan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_points(tmp_path_factory.mktemp("scan") / "scan.ply", sample_cloud(40))


def stalled(target: str, marker: Path, args: list[object]) -> subprocess.Popen[str]:
    """``microtopo ARGS`` in a child where ``target`` stalls after its first call."""
    return subprocess.Popen(
        [sys.executable, "-m", "tests.adversarial._stall", target, str(marker), *map(str, args)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def interrupt(proc: subprocess.Popen[str], marker: Path, sig: int) -> tuple[int, list[str]]:
    """Wait until the child reaches the stall, signal it; its status and stderr lines."""
    try:
        wait_for(marker.exists, proc, "stall")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=HANG_SECONDS)
    finally:
        if proc.poll() is None:  # it did not end: do not leave it behind
            proc.kill()
            proc.wait()
    return proc.returncode, [ln for ln in err.splitlines() if ln.strip()]


def _outputs(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): b for p, b in snapshot(folder).items()}


@pytest.mark.parametrize(
    ("mode", "target"),
    [
        ("in memory, writing", "microtopo.viz._render:write_png"),
        ("streamed, aggregating", "microtopo.scale._stream:aggregate_band"),
        ("streamed, writing", "microtopo.viz._render:write_png"),
    ],
)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_extract_interrupted(
    mode: str,
    target: str,
    sig: int,
    scan: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out"
    stream = ["--tile-size", "16"] if mode.startswith("streamed") else []
    assert cli(["extract", scan, "-o", out, *stream, *SIGMA], capsys).code == 0
    previous = _outputs(out)
    marker = tmp_path / "stalled"
    proc = stalled(target, marker, ["extract", scan, "-o", out, "--overwrite", *stream, *SIGMA])
    code, lines = interrupt(proc, marker, sig)
    name = signal.Signals(sig).name
    assert code == 128 + sig and lines == [
        f"microtopo extract: interrupted by {name}; no partial output left"
    ]
    assert _outputs(out) == previous
    assert leftovers(tmp_path) == []


def test_a_streamed_run_reruns_cleanly_after_an_interruption(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["extract", scan, "-o", out, "--tile-size", "16", *SIGMA]
    marker = tmp_path / "stalled"
    code, _ = interrupt(
        stalled("microtopo.scale._stream:aggregate_band", marker, args), marker, signal.SIGTERM
    )
    assert code == 143 and not out.exists() and leftovers(tmp_path) == []
    assert cli(args, capsys).code == 0
    reference = tmp_path / "reference"
    assert cli(["extract", scan, "-o", reference, "--tile-size", "16", *SIGMA], capsys).code == 0
    assert _outputs(out).keys() == _outputs(reference).keys()
    for name in ("depth.tif", "topography.tif", "count.tif"):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


def test_killed_outright_the_next_run_cleans_up(
    scan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGKILL runs no cleanup: the half-written output stays under its temporary name
    (the previous outputs untouched) until the next run writing there removes it."""
    out = tmp_path / "out"
    stream = ["--tile-size", "16"]
    assert cli(["extract", scan, "-o", out, *SIGMA], capsys).code == 0
    previous = _outputs(out)
    marker = tmp_path / "stalled"
    proc = stalled(
        "microtopo.viz._render:write_png",
        marker,
        ["extract", scan, "-o", out, "--overwrite", *stream, *SIGMA],
    )
    code, _ = interrupt(proc, marker, signal.SIGKILL)
    assert code == -signal.SIGKILL and _outputs(out) == previous
    left = leftovers(tmp_path)
    assert len(left) == 2 and {n.split("-")[0] for n in left} == {".out.partial", ".microtopo"}
    assert all(f"-{proc.pid}-" in n for n in left)
    assert cli(["extract", scan, "-o", out, "--overwrite", *stream, *SIGMA], capsys).code == 0
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_synth_interrupted(sig: int, tmp_path: Path) -> None:
    out = tmp_path / "set"
    marker = tmp_path / "stalled"
    proc = stalled(
        "microtopo.io:write_ply",
        marker,
        ["synth", out, "--surfaces", "2", "--points", "20000", "-q"],
    )
    code, lines = interrupt(proc, marker, sig)
    assert code == 128 + sig and len(lines) == 1 and "interrupted" in lines[0]
    assert not out.exists() and leftovers(tmp_path) == []


def test_an_unstaged_interruption_never_leaves_a_mix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGINT as soon as the outputs start being written, in a real run: the run either
    finished first (exit 0, the new outputs complete) or was interrupted (130, the
    previous outputs; or the new ones when the signal came during their swap into place)
    -- the files under the final name are one set or the other."""
    scan = write_points(tmp_path / "scan.ply", sample_cloud(300, labels=False))
    out = tmp_path / "out"
    assert cli(["extract", scan, "-o", out, "--sigma", "2", "-q"], capsys).code == 0
    previous = _outputs(out)
    proc = subprocess.Popen(
        [sys.executable, "-m", "microtopo", "extract", str(scan), "-o", str(out), "--sigma", "3",
         "--overwrite", "-q"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wait_for(lambda: any(".out.partial-" in n for n in leftovers(tmp_path)), proc, "outputs")
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=HANG_SECONDS)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    now = _outputs(out)
    meta = json.loads(now["metadata.json"])
    # finished first; or interrupted during the swap, which holds the signal until the
    # new outputs are in place (exit 130 with them: docs/reliability.md); or before it
    if proc.returncode == 0 or (proc.returncode == 130 and meta["sigma"] == 3):
        assert meta["sigma"] == 3 and sorted(meta["files"]) == sorted(now)
    else:
        assert proc.returncode == 130 and now == previous
    assert leftovers(tmp_path) == []


# ----------------------------------------------------------------------------- Dask


@pytest.fixture
def dask_scan(tmp_path: Path) -> Path:
    return write_points(tmp_path / "scan.ply", sample_cloud(40))


def _extract_dask(client: object, scan: Path, out: Path) -> Path:
    from microtopo.scale import ScaleOptions, extract_dask

    options = ScaleOptions(sigma=0.3, chunk_size=400, tile_size=16)
    return extract_dask(scan, out, options, client=client)


def test_a_killed_dask_worker_is_replaced_and_the_job_completes(
    process_cluster: object, dask_scan: Path, tmp_path: Path
) -> None:
    reference = _extract_dask(process_cluster, dask_scan, tmp_path / "reference")
    plugin = KillOnce("bucket_task", str(tmp_path / "killed"))
    process_cluster.register_plugin(plugin, name="kill-once")  # type: ignore[attr-defined]
    try:
        out = _extract_dask(process_cluster, dask_scan, tmp_path / "out")
    finally:
        process_cluster.unregister_worker_plugin("kill-once")  # type: ignore[attr-defined]
    assert (tmp_path / "killed").exists()  # a worker did die
    for name in ("depth.tif", "topography.tif", "valleys.tif", "count.tif"):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    assert leftovers(tmp_path) == []


def test_dask_workers_that_keep_dying_give_a_clean_error(
    process_cluster: object, dask_scan: Path, tmp_path: Path
) -> None:
    from microtopo.errors import ResourceError

    scheduler = process_cluster.cluster.scheduler  # type: ignore[attr-defined]
    allowed, scheduler.allowed_failures = scheduler.allowed_failures, 0
    plugin = KillOnce("bucket_task", str(tmp_path / "killed"))
    process_cluster.register_plugin(plugin, name="kill-once")  # type: ignore[attr-defined]
    out = tmp_path / "out"
    try:
        with pytest.raises(ResourceError, match=r"Dask workers died .* nothing was written"):
            _extract_dask(process_cluster, dask_scan, out)
    finally:
        process_cluster.unregister_worker_plugin("kill-once")  # type: ignore[attr-defined]
        scheduler.allowed_failures = allowed
    assert not out.exists() and leftovers(tmp_path) == []
