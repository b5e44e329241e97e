import numpy as np

from microtopo.io.tiff import read_tiff, write_tiff


def test_float_maps_round_trip_as_float32_with_nan_and_description(tmp_path):
    values = np.random.default_rng(0).standard_normal((13, 17))
    values[2, 3] = np.nan
    write_tiff(tmp_path / "m.tif", values, description={"map": "depth", "grid": {"rows": 13}})
    back, meta = read_tiff(tmp_path / "m.tif")
    assert back.dtype == np.float32 and back.shape == (13, 17)
    assert np.allclose(back, values, equal_nan=True, atol=1e-6)
    assert meta == {"map": "depth", "grid": {"rows": 13}}


def test_integer_maps_keep_their_type_and_bytes_are_deterministic(tmp_path):
    counts = np.arange(20, dtype=np.int32).reshape(4, 5)
    write_tiff(tmp_path / "a.tif", counts)
    write_tiff(tmp_path / "b.tif", counts)
    back, _ = read_tiff(tmp_path / "a.tif")
    assert back.dtype == np.int32 and np.array_equal(back, counts)
    assert (tmp_path / "a.tif").read_bytes() == (tmp_path / "b.tif").read_bytes()
