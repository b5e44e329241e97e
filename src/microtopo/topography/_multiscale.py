"""Topography and enhanced topography maps over several Gaussian scales.

:func:`multiscale` computes, on one raster, the maps of :func:`~microtopo.extract` for a
list of sigmas, with the same kernels (each scale is exactly what ``extract`` gives at that
sigma; the first is ``extract``'s own result).

**What cascades.** The normalised convolution D^ = G*(D M) / G*M is a ratio of two linear
filterings, and Gaussians compose: G(s2) = G(s1) * G(d) with d = sqrt(s2^2 - s1^2). So the
numerator G*(D M) and the weight G*M at s2 can be computed from those at s1 with the
narrower Gaussian d (``cascade=True``), D^ being their ratio at every scale. The valley and
peak maps do **not** cascade: Tv = max(D - D^, 0) depends on the scale through D^, so
G(s)*Tv is filtered afresh at every scale.

**Why the cascade is not the default.** The recursive Gaussian (the default from 3 pixels
up) costs the same per pixel whatever sigma, so a cascade step costs exactly what a direct
filtering does (two filters per scale either way); for the exact (FIR) filter a step of a
series with ratio 2 is 0.87 s2 wide, saving 13 %. In exchange the cascade is exact only up
to the filters' approximations, which add up over the steps (the recursive filter's
5e-4-of-peak fit error; sampled Gaussians compose only approximately below about a
pixel), and it must work on a grid padded by 4 sigma of the largest scale so that mass
smoothed beyond the border is not lost between steps. The direct computation is as fast
and reproduces ``extract`` bit for bit at every scale; the cascade is kept as an option
(measured: D^ and T within 1.6e-4 of max |D| of the direct maps after three steps, Ev and
Ep within 0.02 in log units; timings and numbers in ``DESIGN.md``).

Default scales: the paper's window W = 62 px times 2^k, k = -2..1 (W = 15.5, 31, 62, 124
px; sigma = W / 6), a geometric series from fine engraved lines to whole figures.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, ResourceError
from ..types import (
    Aggregate,
    GaussianMethod,
    GridSpec,
    MeshMode,
    Plane,
    PlaneMethod,
    PointCloud,
    Raster,
    SpacingMethod,
    as_cloud,
)
from ._gaussian import filter_into
from ._maps import (
    DERIVED_MAPS,
    MAP_DTYPE,
    RasterView,
    TopographyMaps,
    extract_with,
    finish_maps,
    maps_from_raster,
)
from ._options import (
    DEFAULT_WINDOWS_PX,
    MIN_COVERAGE,
    WINDOW_SIGMAS,
    ExtractOptions,
    method_for,
    resolve,
    split_support,
)

if TYPE_CHECKING:
    from ..geometry import Support
    from ..outputs.maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["DEFAULT_WINDOWS_PX", "SCALE_MAPS", "MultiScaleMaps", "multiscale"]

#: The maps that depend on the scale, stacked as (scales, rows, cols) float32.
SCALE_MAPS: tuple[str, ...] = DERIVED_MAPS
#: The cascade pads the grid by this many sigmas of the largest scale.
CASCADE_PAD_SIGMAS = 4.0
#: Bytes per pixel and extra scale (seven float32 maps).
BYTES_PER_PIXEL_SCALE = 4 * len(SCALE_MAPS)


@dataclass(frozen=True, eq=False)
class MultiScaleMaps(RasterView):
    """The maps of one raster at several Gaussian scales.

    Every scale-dependent map (:data:`SCALE_MAPS`) is an ndarray of shape
    (scales, rows, cols), float32, NaN where there is no data; scale ``k`` has standard
    deviation ``sigmas[k]`` (increasing). :meth:`scale` gives one scale as a
    :class:`~microtopo.TopographyMaps`; ``depth``, ``count``, ``rgb`` and ``labels`` are
    those of ``raster``.
    """

    raster: Raster
    sigmas: tuple[float, ...]
    smoothed: NDArray[np.float32]
    topography: NDArray[np.float32]
    valleys: NDArray[np.float32]
    peaks: NDArray[np.float32]
    valleys_smoothed: NDArray[np.float32]
    peaks_smoothed: NDArray[np.float32]
    coverage: NDArray[np.float32]
    log_floor: float
    gaussian_methods: tuple[str, ...]
    min_coverage: float
    cascade: bool = False
    resolution_source: str = "given"
    units: str | None = None
    source: str | None = None
    timings: dict[str, float] = field(default_factory=dict)
    #: The input's coordinate reference system (as :attr:`TopographyMaps.crs`).
    crs: dict[str, Any] | None = None

    @property
    def n_scales(self) -> int:
        """Number of scales."""
        return len(self.sigmas)

    @property
    def sigmas_px(self) -> tuple[float, ...]:
        """The sigmas in pixels."""
        return tuple(s / self.resolution for s in self.sigmas)

    @property
    def windows_px(self) -> tuple[float, ...]:
        """The paper's window W = 6 sigma, in pixels, per scale."""
        return tuple(WINDOW_SIGMAS * s for s in self.sigmas_px)

    def scale(self, k: int) -> TopographyMaps:
        """Scale ``k`` as single-scale maps (views of the stacks, no copy).

        Examples
        --------
        >>> import numpy as np
        >>> import microtopo
        >>> g = np.mgrid[0:80, 0:80].reshape(2, -1).T * 0.1
        >>> ms = multiscale(np.c_[g, 0.02 * np.sin(4 * g[:, 0])], resolution=0.1,
        ...                 sigmas=[0.3, 0.6])
        >>> one = ms.scale(1)
        >>> one.sigma, one.valleys.shape
        (0.6, (80, 80))
        """
        if not -self.n_scales <= k < self.n_scales:
            raise InputError(f"scale index {k} out of range for {self.n_scales} scales")
        return TopographyMaps(
            raster=self.raster,
            smoothed=self.smoothed[k],
            topography=self.topography[k],
            valleys_smoothed=self.valleys_smoothed[k],
            peaks_smoothed=self.peaks_smoothed[k],
            valleys=self.valleys[k],
            peaks=self.peaks[k],
            coverage=self.coverage[k],
            sigma=self.sigmas[k],
            log_floor=self.log_floor,
            gaussian_method=self.gaussian_methods[k],
            min_coverage=self.min_coverage,
            resolution_source=self.resolution_source,
            units=self.units,
            source=self.source,
            timings=self.timings,
            crs=self.crs,
        )

    def map(self, name: str) -> NDArray[Any]:
        """The stack called ``name`` (:data:`SCALE_MAPS`), ``depth`` / ``count``, or one
        scale of a stack as ``{name}_s{k}`` (``valleys_s1``: the valleys at ``sigmas[1]``,
        the names of the per-point fields and PNGs)."""
        base, sep, index = name.rpartition("_s")
        if sep and index.isdigit() and (base in SCALE_MAPS or base.endswith("_raw")):
            k = int(index)
            if k >= self.n_scales:
                raise InputError(f"map {name!r}: there are only {self.n_scales} scales")
            return self.map(base)[k]
        if name in ("depth", "count"):
            return self.depth if name == "depth" else self.count
        if name in ("valleys_raw", "peaks_raw"):
            sign = 1.0 if name == "valleys_raw" else -1.0
            return np.maximum(sign * self.topography, 0.0)
        if name not in SCALE_MAPS:
            raise InputError(
                f"unknown map {name!r}; choose from {', '.join(SCALE_MAPS)}, depth, count"
            )
        return np.asarray(getattr(self, name))

    def at_points(
        self, names: Sequence[str] = ("topography", "valleys", "peaks")
    ) -> dict[str, NDArray[Any]]:
        """Per-point values: ``{name: ndarray of shape (P, scales)}`` (a point takes the
        values of its pixel)."""
        pix = self.raster.pixel_of_point
        size = self.grid.size
        return {n: self.map(n).reshape(self.n_scales, size)[:, pix].T for n in names}

    def metadata(self) -> dict[str, Any]:
        """``metadata.json`` of a multi-scale extraction: that of one scale, with ``sigma``,
        ``sigma_px``, ``window_px`` and ``gaussian_method`` given per scale (band)."""
        meta = self.scale(0).metadata()
        meta.update(
            {
                "scales": self.n_scales,
                "sigma": list(self.sigmas),
                "sigma_px": list(self.sigmas_px),
                "window_px": list(self.windows_px),
                "gaussian_method": list(self.gaussian_methods),
                "bands": (
                    "scale-dependent maps are multi-band: band k (1-based, as GDAL counts; "
                    "index k-1 of the first axis in maps.npz) is sigma[k-1]"
                ),
                "cascade": self.cascade,
                "cascade_definition": (
                    "G*(D M) and G*M at each scale filtered from the previous scale's with "
                    "sigma_step = sqrt(sigma_k^2 - sigma_(k-1)^2) on a grid padded by "
                    f"{CASCADE_PAD_SIGMAS:g} sigma; valleys and peaks filtered afresh"
                    if self.cascade
                    else "every scale filtered directly (as extract)"
                ),
                "timings": dict(self.timings),
            }
        )
        return meta

    def save(
        self,
        outdir: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        cloud: PointCloud | None = None,
        figure: bool = False,
        outputs: OutputOptions | None = None,
        quiet: bool = True,
    ) -> Path:
        """Write the maps (see :func:`microtopo.outputs.multiscale.write_multiscale`)."""
        from ..outputs.multiscale import write_multiscale

        return write_multiscale(
            self,
            outdir,
            overwrite=overwrite,
            cloud=cloud,
            figure=figure,
            outputs=outputs,
            quiet=quiet,
        )


def multiscale(
    source: PointCloud | ArrayLike | Raster | TopographyMaps,
    *,
    sigmas: Sequence[float] | None = None,
    windows: Sequence[float] | None = None,
    cascade: bool = False,
    resolution: float | SpacingMethod | None = None,
    aggregate: Aggregate = "mean",
    up: ArrayLike | None = None,
    plane: Plane | None = None,
    plane_method: PlaneMethod = "lstsq",
    support: str | Support | None = None,
    gaussian_method: GaussianMethod = "auto",
    log_floor: float | None = None,
    min_coverage: float = MIN_COVERAGE,
    progress: Callable[[str], None] | None = None,
    mesh_mode: MeshMode | None = None,
) -> MultiScaleMaps:
    """Topography and enhanced topography maps at several Gaussian scales.

    Parameters
    ----------
    source : PointCloud, ndarray of shape (P, 3), Raster or TopographyMaps
        A cloud is taken through the stages of :func:`~microtopo.extract` (support,
        spacing, rasterization; the options below as there); a :class:`~microtopo.Raster`
        is used as it is; of a :class:`~microtopo.TopographyMaps` the raster is used and
        its maps are taken as they are for the scale of its sigma (when its Gaussian
        method, log floor and coverage rule are those of that scale here).
    sigmas : sequence of float, optional
        Standard deviations in cloud units (sorted increasing in the result).
    windows : sequence of float, optional
        Alternatively, the paper's windows W in pixels (sigma = W / 6). Default when
        neither is given: :data:`DEFAULT_WINDOWS_PX` (W = 15.5, 31, 62, 124 px).
    cascade : bool
        Compute G*(D M) and G*M of each scale from the previous one (see the module
        docstring: no faster with the recursive filter, exact only to the filters'
        approximations). Default: every scale directly.
    resolution, aggregate, up, plane, plane_method, support, gaussian_method, log_floor, \
min_coverage, progress, mesh_mode
        As for :func:`~microtopo.extract`; ``gaussian_method="auto"`` chooses per scale
        (and per cascade step). The log floor is the same at every scale.

    Returns
    -------
    MultiScaleMaps

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:100, 0:100].reshape(2, -1).T * 0.1
    >>> ms = multiscale(np.c_[g, 0.02 * np.sin(4 * g[:, 0])], resolution=0.1,
    ...                 sigmas=[0.25, 0.5, 1.0])
    >>> ms.valleys.shape, [round(w, 1) for w in ms.windows_px]
    ((3, 100, 100), [15.0, 30.0, 60.0])
    """
    kind, given_plane, surface = split_support(support)
    options = ExtractOptions(
        resolution=resolution,
        sigma=None if sigmas is None else tuple(sigmas),
        window=None if windows is None else tuple(windows),
        aggregate=aggregate,
        up=cast(Any, up),
        plane_method=plane_method,
        gaussian_method=gaussian_method,
        log_floor=log_floor,
        min_coverage=min_coverage,
        mesh_mode=mesh_mode,
        support=kind,
        multiscale=True,
    )
    return multiscale_with(
        source,
        options,
        cascade=cascade,
        plane=given_plane or plane,
        surface=surface,
        progress=progress,
    )


def multiscale_with(
    source: PointCloud | ArrayLike | Raster | TopographyMaps,
    options: ExtractOptions,
    *,
    cascade: bool = False,
    plane: Plane | None = None,
    surface: Support | None = None,
    progress: Callable[[str], None] | None = None,
) -> MultiScaleMaps:
    """:func:`multiscale` with its options as an :class:`ExtractOptions` (every scale of
    ``options.sigma`` or ``options.window``; :data:`DEFAULT_WINDOWS_PX` when neither)."""
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    step = progress or (lambda _stage: None)
    first: TopographyMaps | None = None
    if isinstance(source, TopographyMaps):
        first, raster = source, source.raster
        resolution_source, units, src = source.resolution_source, source.units, source.source
        crs = source.crs
    elif isinstance(source, Raster):
        raster = source
        resolution_source, units, src = "given", None, None
        crs = None
    else:
        # the first scale is extract's own result; its raster serves every scale (the
        # smallest sigma in cloud units or pixels is the smallest at any resolution)
        if options.sigmas is not None:
            one: dict[str, Any] = {"sigma": min(options.sigmas)}
        else:
            one = {"window": min(options.windows or DEFAULT_WINDOWS_PX)}
        first = extract_with(
            as_cloud(source),
            replace(options, multiscale=False, **one),
            plane=plane,
            surface=surface,
            progress=progress,
        )
        timings.update({k: v for k, v in first.timings.items() if k != "total"})
        raster = first.raster
        resolution_source, units, src = first.resolution_source, first.units, first.source
        crs = first.crs
    params = resolve(
        replace(options, multiscale=True),
        resolution=raster.grid.resolution,
        resolution_source=resolution_source,
        units=units,
    )
    rows, cols = raster.grid.shape
    params.check_grid(rows, cols)
    sig, methods, floor = params.sigmas_px, params.methods, params.log_floor
    k_scales = len(sig)
    _check_memory(raster.grid, k_scales, cascade, sig[-1])
    stacks = {name: np.empty((k_scales, rows, cols), dtype=MAP_DTYPE) for name in SCALE_MAPS}
    depth, count = raster.depth, raster.count

    def scale_out(k: int) -> dict[str, NDArray[np.float32]]:
        return {name: stacks[name][k] for name in SCALE_MAPS}

    def finish(k: int) -> None:
        """D^, T, Ev, Ep of scale k from its coverage and numerator (see finish_maps)."""
        finish_maps(
            depth, count, sig[k], methods[k], floor, scale_out(k),
            min_coverage=params.min_coverage,
        )  # fmt: skip

    t = time.perf_counter()
    reused = _scale_of(first, sig, methods, floor, params.min_coverage)
    if first is not None and reused >= 0:
        for name in SCALE_MAPS:
            stacks[name][reused] = getattr(first, name)
    del first
    if cascade:
        _cascade(raster, sig, options.gaussian_method, stacks, finish, reused, step)
    else:
        for k in range(k_scales):
            if k == reused:
                continue
            step(f"scale {k + 1} of {k_scales} (W = {WINDOW_SIGMAS * sig[k]:.3g} px)")
            maps_from_raster(
                depth, count, sig[k], methods[k], floor,
                min_coverage=params.min_coverage, out=scale_out(k),
            )  # fmt: skip
    timings["scales"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    log.info(
        "%d scales: W = %s px (%s)",
        k_scales,
        ", ".join(f"{WINDOW_SIGMAS * s:.3g}" for s in sig),
        "cascade" if cascade else "direct",
    )
    res = params.resolution
    return MultiScaleMaps(
        raster=raster,
        sigmas=tuple(s * res for s in sig),
        log_floor=floor,
        gaussian_methods=methods,
        min_coverage=params.min_coverage,
        cascade=cascade,
        resolution_source=resolution_source,
        units=units,
        source=src,
        timings=timings,
        crs=crs,
        **stacks,
    )


def _scale_of(
    maps: TopographyMaps | None,
    sig: Sequence[float],
    methods: Sequence[str],
    floor: float,
    min_coverage: float,
) -> int:
    """The index of the scale that ``maps`` already is (same sigma, Gaussian method, log
    floor and coverage rule), or -1."""
    if maps is None:
        return -1
    for k, (s, method) in enumerate(zip(sig, methods, strict=True)):
        if (
            math.isclose(s, maps.sigma_px, rel_tol=1e-9)
            and method == maps.gaussian_method
            and floor == maps.log_floor
            and min_coverage == maps.min_coverage
        ):
            return k
    return -1


def _check_memory(grid: GridSpec, k_scales: int, cascade: bool, sigma_max_px: float) -> None:
    from .._memory import available_memory, human_bytes

    need = grid.size * BYTES_PER_PIXEL_SCALE * k_scales
    if cascade:
        pad = math.ceil(CASCADE_PAD_SIGMAS * sigma_max_px)
        need += 3 * 8 * (grid.rows + 2 * pad) * (grid.cols + 2 * pad)
    have = available_memory()
    if need > 0.8 * have:
        raise ResourceError(
            f"{k_scales} scales of a {grid.rows} x {grid.cols} grid need about "
            f"{human_bytes(need)} for the maps but {human_bytes(have)} are available; use "
            "fewer scales or a coarser resolution"
        )


def _cascade(
    raster: Raster,
    sig: Sequence[float],
    gaussian_method: str,
    stacks: dict[str, NDArray[np.float32]],
    finish: Callable[[int], None],
    reused: int,
    step: Callable[[str], None],
) -> None:
    """G*(D M) and G*M scale after scale, on a padded float64 grid (module docstring)."""
    rows, cols = raster.grid.shape
    pad = math.ceil(CASCADE_PAD_SIGMAS * sig[-1])
    shape = (rows + 2 * pad, cols + 2 * pad)
    inner = (slice(pad, pad + rows), slice(pad, pad + cols))
    weight, numer, tmp = np.zeros(shape), np.zeros(shape), np.empty(shape)
    scratch = np.empty(shape)
    weight[inner] = raster.count > 0
    numer[inner] = np.nan_to_num(raster.depth, nan=0.0)
    previous = 0.0
    for k, s in enumerate(sig):
        step_sigma = math.sqrt(s * s - previous * previous)
        method = method_for(gaussian_method, step_sigma)
        for arr in (weight, numer):
            filter_into(arr, step_sigma, method, tmp, scratch)
            arr[...] = tmp
        previous = s
        if k == reused:
            continue  # that scale came from extract
        step(f"scale {k + 1} of {len(sig)} (W = {WINDOW_SIGMAS * s:.3g} px, cascade)")
        stacks["coverage"][k] = weight[inner]
        stacks["valleys_smoothed"][k] = numer[inner]
        finish(k)
