"""PNG previews: stored colour levels and the PNG writer."""

from __future__ import annotations

import io

import matplotlib
import numpy as np
import pytest
from PIL import Image

from microtopo.errors import InputError
from microtopo.viz._palettes import RGB_HEX
from microtopo.viz._render import STYLES, colour_levels, render_indexed, write_png


@pytest.mark.parametrize("cmap", sorted({cmap for cmap, _ in STYLES.values()}))
def test_stored_levels_are_matplotlibs(cmap: str) -> None:
    assert cmap in RGB_HEX  # every preview's colour map is stored: no matplotlib import
    expected = matplotlib.colormaps[cmap](np.linspace(0.0, 1.0, 255), bytes=True)
    np.testing.assert_array_equal(colour_levels(cmap), expected)


def test_other_colour_maps_come_from_matplotlib() -> None:
    expected = matplotlib.colormaps["plasma"](np.linspace(0.0, 1.0, 255), bytes=True)
    np.testing.assert_array_equal(colour_levels("plasma"), expected)


def _png(image: np.ndarray, palette: np.ndarray | None = None) -> Image.Image:
    buf = io.BytesIO()
    write_png(buf, image, palette)
    return Image.open(io.BytesIO(buf.getvalue()))


def test_palette_png_decodes_to_the_render() -> None:
    values = np.random.default_rng(0).normal(size=(37, 53))
    values[3:9, 4:20] = np.nan
    index, palette = render_indexed(values, cmap="magma", limits=(-2.0, 2.0))
    img = _png(index, palette)
    assert img.mode == "P" and img.size == (53, 37) and img.info["transparency"] == 0
    np.testing.assert_array_equal(np.asarray(img), index)
    np.testing.assert_array_equal(np.asarray(img.convert("RGBA")), palette[index])


@pytest.mark.parametrize("channels", [3, 4])
def test_colour_png_round_trips(channels: int) -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (29, 41, channels), dtype=np.uint8)
    img = _png(rgb)
    assert img.mode == ("RGB" if channels == 3 else "RGBA")
    np.testing.assert_array_equal(np.asarray(img), rgb)


def test_png_bytes_are_deterministic() -> None:
    rgb = np.random.default_rng(2).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    a, b = io.BytesIO(), io.BytesIO()
    write_png(a, rgb)
    write_png(b, rgb.copy())
    assert a.getvalue() == b.getvalue()


def test_png_refuses_other_shapes() -> None:
    with pytest.raises(InputError, match="PNG takes"):
        write_png(io.BytesIO(), np.zeros((4, 4), dtype=np.uint8))  # no palette given
