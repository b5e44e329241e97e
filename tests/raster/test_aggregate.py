"""Per-pixel aggregation: every layer in one pass, against sums done by hand."""

from __future__ import annotations

import numpy as np
import pytest

from microtopo.raster import aggregate_layers
from microtopo.types import LABEL_NONE

PIX = np.array([0, 0, 0, 2, 2, 3, 0, 2], dtype=np.int64)
DEPTH = np.array([1.0, 2.0, 6.0, -1.0, 3.0, 5.0, 3.0, 1.0])
RGB = np.array(
    [
        [10, 0, 255],
        [20, 0, 255],
        [31, 0, 254],
        [0, 1, 0],
        [0, 2, 0],
        [9, 9, 9],
        [0, 0, 0],
        [0, 3, 0],
    ],
    dtype=np.uint8,
)
LABELS = np.array([1, 0, 1, 0, 1, -1, 0, -1], dtype=np.int32)  # pixel 0 ties 2-2, pixel 2 1-1


@pytest.mark.parametrize(
    ("aggregate", "expected"),
    [
        ("mean", [3.0, np.nan, 1.0, 5.0]),
        ("count", [4.0, np.nan, 3.0, 1.0]),
        ("min", [1.0, np.nan, -1.0, 5.0]),
        ("max", [6.0, np.nan, 3.0, 5.0]),
        ("median", [2.5, np.nan, 1.0, 5.0]),
    ],
)
def test_every_layer_of_every_aggregate(aggregate: str, expected: list[float]) -> None:
    layers = aggregate_layers(PIX, DEPTH, 5, aggregate, rgb=RGB, labels=LABELS)
    np.testing.assert_array_equal(layers.depth, [*expected, np.nan])
    np.testing.assert_array_equal(layers.count, [4, 0, 3, 1, 0])
    assert layers.rgb is not None and layers.labels is not None
    # means rounded half to even: (10+20+31+0)/4 = 15.25, (255*2+254+0)/4 = 191
    np.testing.assert_array_equal(
        layers.rgb, [[15, 0, 191], [0, 0, 0], [0, 2, 0], [9, 9, 9], [0, 0, 0]]
    )
    # ties go to the smaller label; a pixel of unlabelled points only has none
    np.testing.assert_array_equal(layers.labels, [0, LABEL_NONE, 0, LABEL_NONE, LABEL_NONE])


def test_layers_the_cloud_lacks_are_none() -> None:
    layers = aggregate_layers(PIX, DEPTH, 4, "mean")
    assert layers.rgb is None and layers.labels is None
    np.testing.assert_array_equal(layers.count, [4, 0, 3, 1])


def test_many_classes_vote_like_few() -> None:
    rng = np.random.default_rng(0)
    pix = rng.integers(0, 50, 2000)
    few = rng.integers(-1, 3, 2000).astype(np.int32)
    many = np.where(few >= 0, few * 10, -1).astype(np.int32)  # classes 0, 10, 20: >= 16
    depth = rng.normal(size=2000)
    a = aggregate_layers(pix, depth, 60, "mean", labels=few)
    b = aggregate_layers(pix, depth, 60, "mean", labels=many)
    assert a.labels is not None and b.labels is not None
    np.testing.assert_array_equal(np.where(a.labels >= 0, a.labels * 10, a.labels), b.labels)
    np.testing.assert_array_equal(a.depth, b.depth)


def test_labels_beyond_int16_are_refused() -> None:
    from microtopo.errors import InputError

    with pytest.raises(InputError, match="below 32768"):
        aggregate_layers(PIX, DEPTH, 4, "mean", labels=np.full(8, 40000, dtype=np.int32))
