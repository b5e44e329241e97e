"""The overview figure: panels reduced to their size, a fixed layout that fits."""

from __future__ import annotations

import numpy as np
import pytest

from microtopo import extract
from microtopo.viz import overview_figure
from microtopo.viz._overview import PANEL_WIDTH, _block_mean


def test_block_mean_averages_the_finite_values_of_each_block() -> None:
    values = np.arange(30, dtype=np.float64).reshape(5, 6)
    values[0, 0] = np.nan
    values[4, :] = np.nan  # the padded last block row holds no value at all
    got = _block_mean(values, 2)
    assert got.shape == (3, 3) and got.dtype == np.float32
    assert got[0, 0] == pytest.approx((1 + 6 + 7) / 3)
    assert got[1, 2] == pytest.approx((16 + 17 + 22 + 23) / 4)
    assert np.isnan(got[2]).all()
    np.testing.assert_array_equal(_block_mean(values, 1), values.astype(np.float32))


def test_block_mean_of_an_image_averages_each_channel() -> None:
    rgb = np.zeros((3, 3, 3))
    rgb[..., 1] = 10.0
    rgb[:2, :2, 2] = [[0.0, 4.0], [8.0, np.nan]]
    got = _block_mean(rgb, 2)
    assert got.shape == (2, 2, 3)
    np.testing.assert_allclose(got[0, 0], [0.0, 10.0, 4.0])


@pytest.fixture(scope="module")
def wide_maps():
    """A grid of 1400 x 500 px: larger than a panel, not square."""
    g = np.mgrid[0:500, 0:1400].reshape(2, -1).T.astype(np.float64) * 0.1
    z = 0.05 * np.sin(g[:, 1]) + 0.01 * np.cos(3 * g[:, 0])
    return extract(np.c_[g[:, 1], g[:, 0], z], resolution=0.1, sigma=0.5)


def test_panels_are_drawn_from_maps_reduced_to_about_their_size(wide_maps) -> None:
    dpi = 80
    fig = overview_figure(wide_maps, dpi=dpi)
    for ax in fig.axes:
        shape = ax.images[0].get_array().shape
        assert shape[1] <= PANEL_WIDTH * dpi < 2 * shape[1]  # reduced, not below the panel
        assert shape[0] == pytest.approx(shape[1] * 500 / 1400, abs=1)


def test_titles_colour_bars_and_labels_fit_in_the_figure(wide_maps) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = overview_figure(wide_maps, dpi=60)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)  # places the colour bars' tick labels
    box = fig.bbox
    artists = [fig._suptitle]
    for ax in fig.axes:
        artists += [ax, ax.title, *ax.child_axes]  # with their tick labels
    for artist in artists:
        extent = artist.get_tightbbox(renderer)
        assert box.x0 - 1 <= extent.x0 and extent.x1 <= box.x1 + 1, artist
        assert box.y0 - 1 <= extent.y0 and extent.y1 <= box.y1 + 1, artist
    panels = [ax.get_window_extent(renderer) for ax in fig.axes]
    assert not any(a.overlaps(b) for i, a in enumerate(panels) for b in panels[i + 1 :])
    for ax in fig.axes:  # a colour bar and its labels stay clear of the other panels
        for bar in ax.child_axes:
            extent = bar.get_tightbbox(renderer)
            others = [p for other, p in zip(fig.axes, panels, strict=True) if other is not ax]
            assert not any(extent.overlaps(p) for p in others)
    assert len([ax for ax in fig.axes if ax.child_axes]) == 3  # depth, T, Ev have bars


def test_multi_scale_panels_in_rows_of_three_keep_clear_of_each_other() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from microtopo.topography import multiscale
    from microtopo.viz import multiscale_figure

    g = np.mgrid[0:120, 0:200].reshape(2, -1).T * 0.1
    z = 0.02 * np.sin(4 * g[:, 0]) + 0.01 * np.cos(3 * g[:, 1])
    ms = multiscale(np.c_[g[:, 1], g[:, 0], z], resolution=0.1, sigmas=[0.3, 1.2, 2.4, 4.8])
    fig = multiscale_figure(ms, dpi=60)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    boxes = [ax.get_tightbbox(renderer) for ax in shown]  # with colour bars and labels
    bars = [[b.get_tightbbox(renderer) for b in ax.child_axes] for ax in shown]
    for i in range(len(shown)):
        for j, other in enumerate(shown):
            if i != j:
                panel = other.get_window_extent(renderer)
                assert not any(bar.overlaps(panel) for bar in bars[i]), (i, j)
    assert all(fig.bbox.x0 - 1 <= b.x0 and b.x1 <= fig.bbox.x1 + 1 for b in boxes)
