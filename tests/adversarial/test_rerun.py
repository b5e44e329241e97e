"""Cases the hostile re-run of issue 21 found or added (``benchmarks/hostile_rerun.py``),
each as a user types it: ``python -m microtopo`` in a child process, in the folder the user
would be in, stdin empty. The file system is the subject: links, FIFOs, hard links, the
working folder as output, names no shell quotes easily.

A refused run keeps the contract of :func:`._helpers.assert_refused`; a run that must
succeed leaves the inputs byte-identical and nothing but its output.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from microtopo.io import write_points

from ._helpers import assert_refused, cli_process, leftovers, sample_cloud, snapshot

SIGMA = ["--sigma", "0.3", "-q"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from microtopo.datasets import write_synthetic_dataset

    path = tmp_path_factory.mktemp("set") / "ds"
    write_synthetic_dataset(path, n_surfaces=2, n_points=10_000, seed=0)
    return path


@pytest.fixture(scope="module")
def cloud(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = write_points(tmp_path_factory.mktemp("scan") / "scan.ply", sample_cloud(30))
    return path.read_bytes()


def _copy_set(dataset: Path, to: Path) -> Path:
    import shutil

    return Path(shutil.copytree(dataset, to / "ds"))


def _scan(tmp: Path, cloud: bytes, name: str = "scan.ply") -> Path:
    (tmp / name).write_bytes(cloud)
    return tmp / name


# Each case makes its files in the test's folder and returns (argv, folder to run in).
Setup = Callable[[Path, Path, bytes], tuple[list[Any], Path]]


def _member_through_a_linked_parent(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    _copy_set(ds, tmp)
    (tmp / "dl").symlink_to("ds")
    return ["train", "ds", "-o", "dl/surface_00.ply", "--overwrite", "-q"], tmp


def _dot_inside_the_inputs_folder(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    _scan(tmp, cloud)
    return ["extract", "scan.ply", "-o", ".", "--overwrite", *SIGMA], tmp


def _inside_the_maps_folder(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    (tmp / "maps").mkdir()
    (tmp / "maps" / "metadata.json").write_text("{}")
    return ["features", "maps", "-o", "maps/f.npz", "-q"], tmp


def _a_fifo_as_output(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    _scan(tmp, cloud)
    os.mkfifo(tmp / "f.npz")
    return ["features", "scan.ply", "-o", "f.npz", "--overwrite", "-q"], tmp


def _a_fifo_in_the_data_set(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    (_copy_set(ds, tmp) / "surface_01.ply").unlink()
    os.mkfifo(tmp / "ds" / "surface_01.ply")
    return ["train", "ds", "-o", "m.skops", "-q"], tmp


def _a_link_to_a_fifo(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    os.mkfifo(tmp / "f.xyz")
    (tmp / "l.xyz").symlink_to("f.xyz")
    return ["info", "l.xyz", "-q"], tmp


def _stdin(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    return ["info", "/dev/stdin", "-q"], tmp


def _parent_is_a_file(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    _scan(tmp, cloud)
    return ["extract", "scan.ply", "-o", "scan.ply/out", *SIGMA], tmp


def _a_text_file_as_a_height_map(tmp: Path, ds: Path, cloud: bytes) -> tuple[list[Any], Path]:
    pytest.importorskip("SurfaceTopography", reason="the metrology extra is not installed")
    (tmp / "t.sur").write_text("x\n")  # SurfaceTopography takes it for an ASC map
    return ["info", "t.sur", "-q"], tmp


#: name -> (setup, what the one line must say)
REFUSED: dict[str, tuple[Setup, str]] = {
    "a member through a linked parent": (_member_through_a_linked_parent, "replace the input"),
    "-o . inside the input's folder": (_dot_inside_the_inputs_folder, "replace the input"),
    "features inside the maps folder": (_inside_the_maps_folder, "lies inside the input maps"),
    "a FIFO as output": (_a_fifo_as_output, "not a regular file"),
    "a FIFO in the data set": (_a_fifo_in_the_data_set, "not a regular file"),
    "a link to a FIFO": (_a_link_to_a_fifo, "not a regular file"),
    "stdin as input": (_stdin, "not a regular file"),
    "an output whose parent is a file": (_parent_is_a_file, "is a file, not a folder"),
    "a text file taken for a height map": (_a_text_file_as_a_height_map, "cannot read it"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refused(case: str, dataset: Path, cloud: bytes, tmp_path: Path) -> None:
    setup, phrase = REFUSED[case]
    argv, cwd = setup(tmp_path, dataset, cloud)
    before = _tree(tmp_path)
    result = cli_process(argv, cwd=cwd)
    assert_refused(result, inputs=snapshot(tmp_path), match=phrase)
    assert _tree(tmp_path) == before  # nothing new, nothing replaced (FIFOs and links too)


def _tree(root: Path) -> dict[str, Any]:
    """Every entry under ``root`` as what it is (a file's bytes, a link's target, a FIFO),
    links and FIFOs never opened."""
    import stat

    out: dict[str, Any] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            mode = p.lstat().st_mode
            key = str(p.relative_to(root))
            if stat.S_ISLNK(mode):
                out[key] = ("link", os.readlink(p))
            elif stat.S_ISREG(mode):
                out[key] = p.read_bytes()
            else:
                out[key] = stat.S_IFMT(mode)
    return out


def test_memory_limit_that_is_not_a_size(cloud: bytes, tmp_path: Path) -> None:
    _scan(tmp_path, cloud)
    result = cli_process(["info", "scan.ply", "-q"], cwd=tmp_path,
                         env={"MICROTOPO_MEMORY_LIMIT": "banana"})  # fmt: skip
    assert_refused(result, inputs=snapshot(tmp_path), match="MICROTOPO_MEMORY_LIMIT must be")


def test_dot_with_overwrite_inside_a_previous_output(cloud: bytes, tmp_path: Path) -> None:
    """``-o .`` names the working folder: replaced as a whole (before: EBUSY, the rename of
    '.' itself)."""
    _scan(tmp_path, cloud)
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("a previous run")
    result = cli_process(["extract", "../scan.ply", "-o", ".", "--overwrite", *SIGMA], cwd=out)
    assert result.code == 0, result.err
    assert (out / "metadata.json").is_file() and not (out / "old.txt").exists()
    assert (tmp_path / "scan.ply").read_bytes() == cloud and leftovers(tmp_path) == []


def test_overwrite_replaces_a_link_not_the_folder_it_leads_to(cloud: bytes, tmp_path: Path) -> None:
    _scan(tmp_path, cloud)
    (tmp_path / "precious").mkdir()
    (tmp_path / "precious" / "thesis.tex").write_text("years of work")
    (tmp_path / "out").symlink_to("precious")
    result = cli_process(["extract", "scan.ply", "-o", "out", "--overwrite", *SIGMA], cwd=tmp_path)
    assert result.code == 0, result.err
    assert (tmp_path / "precious" / "thesis.tex").read_text() == "years of work"
    assert not (tmp_path / "out").is_symlink() and (tmp_path / "out" / "metadata.json").is_file()
    assert leftovers(tmp_path) == []


def test_a_hard_link_of_the_input_as_output(cloud: bytes, tmp_path: Path) -> None:
    """Outputs are renamed into place, never written through: the input's other name keeps
    its bytes."""
    scan = _scan(tmp_path, cloud)
    os.link(scan, tmp_path / "hl.npz")
    result = cli_process(["features", "scan.ply", "-o", "hl.npz", "--overwrite", "--window", "6",
                          "-q"], cwd=tmp_path)  # fmt: skip
    assert result.code == 0, result.err
    assert scan.read_bytes() == cloud and (tmp_path / "hl.npz").read_bytes()[:2] == b"PK"


def test_unicode_spaces_and_a_newline_in_the_names(cloud: bytes, tmp_path: Path) -> None:
    for scan, out in (("é scan 🙂.ply", "sortie é 🙂"), ("a\nb.ply", "o\nut")):
        _scan(tmp_path, cloud, scan)
        result = cli_process(["extract", scan, "-o", out, *SIGMA], cwd=tmp_path)
        assert result.code == 0, result.err
        assert (tmp_path / out / "metadata.json").is_file()
        assert (tmp_path / scan).read_bytes() == cloud
    assert leftovers(tmp_path) == []
