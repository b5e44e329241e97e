"""LAS / LAZ reading and writing (laspy + lazrs)."""

from __future__ import annotations

import struct
from pathlib import Path

import laspy
import numpy as np
import pytest
from tests.conftest import REAL_DATA

from microtopo import PointCloud
from microtopo.errors import FileFormatError, InputError
from microtopo.io import iter_points, read_points, write_points
from microtopo.io.las import las_crs, read_las, read_las_header, write_las, write_laz

REAL = REAL_DATA
LIDAR = REAL / "lidar-laspy-testdata"


def _real(name: str) -> Path:
    path = LIDAR / name
    if not path.is_file():
        pytest.skip(f"real data file {path} is not available")
    return path


def _cloud(n: int = 50, seed: int = 0) -> PointCloud:
    rng = np.random.default_rng(seed)
    return PointCloud(
        rng.random((n, 3)) * [10, 20, 2] + [1000, 5000, 10],
        rgb=rng.integers(0, 256, (n, 3)),
        labels=rng.integers(0, 3, n),
        fields={
            "intensity": rng.integers(0, 60000, n).astype(np.uint16),
            "confidence": rng.random(n).astype(np.float32),
        },
    )


@pytest.mark.realdata
@pytest.mark.parametrize(
    ("name", "n", "fmt"),
    [
        ("autzen_trim.laz", 110_000, "laz"),
        ("simple.las", 1_065, "las"),
        ("vegetation_1_3.las", 10_683, "las"),
    ],
)
def test_real_files_match_laspy(name: str, n: int, fmt: str) -> None:
    path = _real(name)
    cloud = read_points(path)
    las = laspy.read(path)
    assert len(cloud) == n and cloud.meta["format"] == fmt
    np.testing.assert_array_equal(cloud.xyz[:, 0], np.asarray(las.x))
    np.testing.assert_array_equal(cloud.xyz[:, 2], np.asarray(las.z))
    assert cloud.labels is not None
    np.testing.assert_array_equal(cloud.labels, np.asarray(las.classification))
    np.testing.assert_array_equal(cloud.fields["intensity"], np.asarray(las.intensity))
    np.testing.assert_array_equal(cloud.fields["return_number"], np.asarray(las.return_number))
    if "red" in las.point_format.dimension_names:
        red = np.asarray(las.red)
        expected = red >> 8 if red.max() > 255 else red
        assert cloud.rgb is not None and np.array_equal(cloud.rgb[:, 0], expected)
    assert cloud.meta["las"]["point_count"] == n


@pytest.mark.realdata
def test_autzen_crs() -> None:
    cloud = read_las(_real("autzen_trim.laz"))
    crs = cloud.meta["crs"]
    assert crs["name"] == "NAD_1983_HARN_Lambert_Conformal_Conic"
    assert crs["epsg"] is None  # user-defined projection
    assert crs["units"] == "ft" and cloud.units == "ft"
    assert crs["wkt"].startswith("PROJCS[") and crs["geokeys"][:4] == [1, 1, 0, 22]
    assert "crs" not in read_las(_real("simple.las")).meta


def test_crs_from_wkt_and_geokeys() -> None:
    class V:
        def __init__(self, rid: int, data: bytes) -> None:
            self.record_id = rid
            self._data = data

        def record_data_bytes(self) -> bytes:
            return self._data

    wkt = (
        'PROJCS["WGS 84 / UTM zone 32N",GEOGCS["WGS 84",AUTHORITY["EPSG","4326"]],'
        'UNIT["metre",1,AUTHORITY["EPSG","9001"]],AUTHORITY["EPSG","32632"]]'
    )
    crs = las_crs([V(2112, wkt.encode())])
    assert crs is not None and crs["epsg"] == 32632 and crs["units"] == "m"
    keys = np.array([1, 1, 0, 2, 1024, 0, 1, 1, 3072, 0, 1, 2056], "<u2").tobytes()
    crs = las_crs([V(34735, keys)])
    assert crs is not None and crs["epsg"] == 2056 and not crs["geographic"]
    assert las_crs([]) is None


def test_round_trip_fields_labels_colours(tmp_path: Path) -> None:
    cloud = _cloud()
    topo = np.linspace(-1, 1, len(cloud))
    for suffix in (".las", ".laz"):
        path = write_points(tmp_path / f"a{suffix}", cloud, fields={"topography": topo})
        back = read_points(path)
        assert back.meta["format"] == suffix[1:]
        scale = back.meta["las"]["scales"][0]
        assert scale <= 1e-7 * 20
        assert np.abs(back.xyz - cloud.xyz).max() <= scale / 2 * 1.0001
        assert back.rgb is not None and np.array_equal(back.rgb, cloud.rgb)
        assert back.labels is not None and np.array_equal(back.labels, cloud.labels)
        np.testing.assert_array_equal(back.fields["topography"], topo)  # f8 extra bytes
        np.testing.assert_array_equal(back.fields["confidence"], cloud.fields["confidence"])
        np.testing.assert_array_equal(back.fields["intensity"], cloud.fields["intensity"])
        assert back.fields["confidence"].dtype == np.float32
        assert back.meta["las"]["point_format"] == 7
        # deterministic bytes
        again = write_points(tmp_path / f"b{suffix}", cloud, fields={"topography": topo})
        assert again.read_bytes() == path.read_bytes()


@pytest.mark.realdata
def test_round_trip_from_las_keeps_header_and_crs(tmp_path: Path) -> None:
    cloud = read_las(_real("autzen_trim.laz"))
    out = write_laz(
        tmp_path / "a.laz", cloud, fields={"valleys": np.arange(len(cloud), dtype=float)}
    )
    back = read_las(out)
    assert back.meta["las"]["point_format"] == 3 and back.meta["las"]["version"] == "1.2"
    assert back.meta["las"]["scales"] == cloud.meta["las"]["scales"]
    assert back.meta["las"]["offsets"] == cloud.meta["las"]["offsets"]
    np.testing.assert_array_equal(back.xyz, cloud.xyz)
    for name in ("intensity", "gps_time", "return_number", "scan_angle_rank", "point_source_id"):
        np.testing.assert_array_equal(back.fields[name], cloud.fields[name])
    assert back.meta["crs"]["name"] == cloud.meta["crs"]["name"]
    assert back.meta["crs"]["geokeys"] == cloud.meta["crs"]["geokeys"]
    assert back.meta["las"]["extra_dimensions"] == ["valleys"]


def test_labels_that_do_not_fit_classification(tmp_path: Path) -> None:
    cloud = PointCloud(np.random.default_rng(1).random((5, 3)), labels=[-1, 0, 1, 300, 2])
    back = read_las(write_las(tmp_path / "a.las", cloud))
    assert back.labels is not None and back.labels.tolist() == [-1, 0, 1, 300, 2]
    assert back.meta["label_column"] == "label"


def test_normals_and_bool_fields(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    n = rng.normal(size=(6, 3))
    cloud = PointCloud(rng.random((6, 3)), normals=n, fields={"flag": rng.random(6) > 0.5})
    back = read_las(write_las(tmp_path / "a.las", cloud))
    assert back.normals is not None and np.array_equal(back.normals, n)
    assert back.fields["flag"].tolist() == cloud.fields["flag"].astype(np.uint8).tolist()


def test_write_errors(tmp_path: Path) -> None:
    cloud = PointCloud(np.eye(3), fields={"intensity": np.array([0.5, 1, 2])})
    with pytest.raises(InputError, match="does not fit the LAS dimension 'intensity'"):
        write_las(tmp_path / "a.las", cloud)
    with pytest.raises(InputError, match="at most 32 characters"):
        write_las(tmp_path / "b.las", np.eye(3), fields={"x" * 40: np.zeros(3)})


def test_empty_and_single_point(tmp_path: Path) -> None:
    back = read_las(write_las(tmp_path / "e.las", np.zeros((0, 3))))
    assert len(back) == 0
    back = read_las(write_las(tmp_path / "s.las", np.array([[1.5, 2.5, 3.5]])))
    np.testing.assert_allclose(back.xyz, [[1.5, 2.5, 3.5]])


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_chunks_equal_whole_read(tmp_path: Path, suffix: str) -> None:
    cloud = _cloud(1000, seed=4)
    path = write_points(tmp_path / f"c{suffix}", cloud, fields={"t": np.arange(1000.0)})
    whole = read_points(path)
    chunks = list(iter_points(path, chunk_size=300))
    assert [len(c) for c in chunks] == [300, 300, 300, 100]
    np.testing.assert_array_equal(np.concatenate([c.xyz for c in chunks]), whole.xyz)
    np.testing.assert_array_equal(np.concatenate([c.rgb for c in chunks]), whole.rgb)
    np.testing.assert_array_equal(np.concatenate([c.labels for c in chunks]), whole.labels)
    for k in whole.fields:
        np.testing.assert_array_equal(
            np.concatenate([c.fields[k] for c in chunks]), whole.fields[k]
        )


def _las_bytes(tmp_path: Path) -> bytes:
    return write_las(tmp_path / "ok.las", _cloud(20)).read_bytes()


def test_bad_headers(tmp_path: Path) -> None:
    good = _las_bytes(tmp_path)
    cases = {
        "wrong magic": (b"LASX" + good[4:], "must start with 'LASF'"),
        "short": (good[:100], "truncated"),
        "version": (good[:24] + bytes([2, 0]) + good[26:], "unsupported LAS version"),
        "truncated points": (good[:-40], "truncated"),
        "offset": (good[:96] + struct.pack("<I", 10**9) + good[100:], "corrupt"),
        "format": (good[:104] + bytes([0x3F]) + good[105:], "unknown LAS point format"),
        "scale": (good[:131] + struct.pack("<d", 0.0) + good[139:], "invalid scales"),
    }
    for name, (data, match) in cases.items():
        path = tmp_path / f"{name}.las"
        path.write_bytes(data)
        with pytest.raises(FileFormatError, match=match):
            read_las(path)


def test_absurd_compressed_count_and_corrupt_laz(tmp_path: Path) -> None:
    good = write_laz(tmp_path / "ok.laz", _cloud(200)).read_bytes()
    data = bytearray(good)
    data[247:255] = struct.pack("<Q", 10**12)
    (tmp_path / "huge.laz").write_bytes(bytes(data))
    with pytest.raises(FileFormatError, match="header is corrupt"):
        read_las(tmp_path / "huge.laz")
    header = read_las_header(tmp_path / "ok.laz")
    start = header["offset_to_points"]
    bad = bytearray(good)
    bad[start + 20 : start + 400] = bytes(380)
    (tmp_path / "bad.laz").write_bytes(bytes(bad[: len(good) - 100]))
    with pytest.raises(FileFormatError):
        read_las(tmp_path / "bad.laz")


@pytest.mark.parametrize("point_format", [6, 7, 8])
def test_a_corrupt_layer_size_is_refused_before_decoding(tmp_path: Path, point_format: int) -> None:
    """LAZ 1.4 (point formats 6-10) stores a size per layer; one flipped size made the
    decoder allocate gigabytes for a 100 KB file before failing."""
    header = laspy.LasHeader(point_format=point_format, version="1.4")
    header.add_extra_dims([laspy.ExtraBytesParams(name="w", type=np.float32)])
    las = laspy.LasData(header)
    rng = np.random.default_rng(0)
    las.x, las.y, las.z = rng.uniform(0, 10, (3, 120_000))  # three chunks of 50 000
    path = tmp_path / "ok.laz"
    las.write(path)
    assert len(read_las(path)) == 120_000  # the walk over every chunk accepts a good file
    good = path.read_bytes()
    start = read_las_header(path)["offset_to_points"] + 8  # the first chunk
    record = header.point_format.size
    bad = bytearray(good)
    bad[start + record + 4 : start + record + 8] = struct.pack("<I", 2**31)  # first layer
    (tmp_path / "bad.laz").write_bytes(bytes(bad))
    with pytest.raises(FileFormatError, match="chunk 0 declares layers"):
        read_las(tmp_path / "bad.laz")
    (tmp_path / "cut.laz").write_bytes(good[: start + record + 6])
    with pytest.raises(FileFormatError):
        read_las(tmp_path / "cut.laz")


def _las_with(tmp_path: Path, *, rgb_top: int, n: int = 300) -> Path:
    """A LAS 1.4 file (format 7) with colours up to ``rgb_top`` and a ``3f8`` array
    dimension ``normal`` described as laspy users describe it."""
    header = laspy.LasHeader(version="1.4", point_format=7)
    header.add_extra_dims(
        [laspy.ExtraBytesParams(name="normal", type="3f8", description="unit normal")]
    )
    las = laspy.LasData(header)
    las.points = laspy.ScaleAwarePointRecord.zeros(n, header=header)
    rng = np.random.default_rng(3)
    las.x, las.y, las.z = rng.uniform(0, 10, n), rng.uniform(0, 10, n), rng.normal(0, 0.01, n)
    for band in ("red", "green", "blue"):
        las[band] = rng.integers(0, rgb_top + 1, n)
    las["normal"] = rng.normal(size=(n, 3))
    path = tmp_path / f"in{rgb_top}.las"
    las.write(path)
    return path


@pytest.mark.parametrize("rgb_top", [255, 65535])
def test_colours_and_array_dimensions_come_back_as_read(tmp_path: Path, rgb_top: int) -> None:
    src = _las_with(tmp_path, rgb_top=rgb_top)
    cloud = read_points(src)
    assert cloud.meta["las"]["rgb_bits"] == (8 if rgb_top == 255 else 16)
    assert cloud.meta["las"]["extra_arrays"] == {"normal": 3}
    out = write_points(tmp_path / "out.las", cloud, fields={"topography": np.zeros(len(cloud))})
    a, b = laspy.read(src), laspy.read(out)
    for band in ("red", "green", "blue"):
        if rgb_top == 255:  # 8-bit values in the 16-bit fields: not rescaled x 257
            np.testing.assert_array_equal(b[band], a[band])
        else:  # true 16-bit colours: microtopo holds 8 bits, the high byte is kept
            np.testing.assert_array_equal(b[band] >> 8, a[band] >> 8)
    assert b["normal"].shape == (len(cloud), 3)
    np.testing.assert_array_equal(b["normal"], a["normal"])
    described = {
        d: b.point_format.dimension_by_name(d).description
        for d in b.point_format.extra_dimension_names
    }
    assert described["normal"] == "unit normal"
    assert described["topography"].startswith("microtopo T=D-D^")


def test_multi_scale_fields_are_described(tmp_path: Path) -> None:
    out = write_las(
        tmp_path / "m.las",
        np.random.default_rng(0).random((10, 3)),
        fields={"valleys_s1": np.zeros(10), "mine": np.ones(10)},
    )
    las = laspy.read(out)
    desc = {d: las.point_format.dimension_by_name(d).description for d in ("valleys_s1", "mine")}
    assert desc == {"valleys_s1": "microtopo Ev=ln(G*max(T,0)) s1", "mine": ""}
