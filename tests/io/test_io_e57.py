"""E57 through the optional pye57 (skipped when it is not installed)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from microtopo.errors import FileFormatError, MissingDependencyError
from microtopo.io import read_points


def _write(path: Path, *, colours: bool = True, intensity: bool = True) -> np.ndarray:
    pye57 = pytest.importorskip("pye57", reason="pye57 (the e57 extra) is not installed")
    rng = np.random.default_rng(0)
    e57 = pye57.E57(str(path), mode="w")
    expected = []
    for k, angle in enumerate((0.0, np.pi / 2)):
        local = rng.random((50, 3))
        data = {"cartesianX": local[:, 0], "cartesianY": local[:, 1], "cartesianZ": local[:, 2]}
        if colours:
            for c in ("colorRed", "colorGreen", "colorBlue"):
                data[c] = rng.integers(0, 256, 50).astype(np.uint8)
        if intensity:
            data["intensity"] = rng.random(50)
        quat = np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)])
        shift = np.array([10.0 * k, 0, 2])
        e57.write_scan_raw(data, rotation=quat, translation=shift)
        c, s = np.cos(angle), np.sin(angle)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        expected.append(local @ rot.T + shift)
    e57.close()
    return np.concatenate(expected)


def test_scans_are_merged_with_their_poses(tmp_path: Path) -> None:
    expected = _write(tmp_path / "a.e57")
    cloud = read_points(tmp_path / "a.e57")
    assert cloud.meta["format"] == "e57" and len(cloud.meta["scans"]) == 2
    np.testing.assert_allclose(cloud.xyz, expected, atol=1e-5)  # stored as float32
    assert cloud.rgb is not None and cloud.units == "m"
    assert cloud.fields["scan_index"].tolist() == [0] * 50 + [1] * 50
    assert np.isfinite(cloud.fields["intensity"]).all()
    assert cloud.meta["scanner_position"] == pytest.approx([5.0, 0.0, 2.0])


def test_without_colours(tmp_path: Path) -> None:
    _write(tmp_path / "b.e57", colours=False, intensity=False)
    cloud = read_points(tmp_path / "b.e57")
    assert cloud.rgb is None and "intensity" not in cloud.fields


def test_wrong_signature_and_corrupt(tmp_path: Path) -> None:
    path = tmp_path / "x.e57"
    path.write_bytes(b"not e57 at all")
    with pytest.raises(FileFormatError, match="ASTM-E57"):
        read_points(path)
    _write(tmp_path / "c.e57")
    data = bytearray((tmp_path / "c.e57").read_bytes())
    data[2000:2100] = bytes(100)
    path.write_bytes(bytes(data))
    with pytest.raises(FileFormatError, match="E57"):
        read_points(path)


def test_missing_dependency_gives_the_install_hint(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "m.e57"
    path.write_bytes(b"ASTM-E57" + bytes(100))
    monkeypatch.setitem(sys.modules, "pye57", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'microtopo\[e57\]'"):
        read_points(path)
