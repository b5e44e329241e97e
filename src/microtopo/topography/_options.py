"""The options of an extraction, typed, and the one place they are checked and resolved.

Every path takes an :class:`ExtractOptions`: :func:`~microtopo.extract` (which builds one
from its keywords), :func:`~microtopo.topography.multiscale`,
:func:`~microtopo.topography.extract_patches`, the streamed and Dask extractions
(:class:`~microtopo.scale.ScaleOptions` adds their own options to it), ``train``,
``evaluate`` and ``classify``, and the command line. Its checks run once, when it is made;
:func:`resolve` turns it and the data's resolution into the :class:`Parameters` of the
filters (sigmas in pixels, the Gaussian of each, the log floor), with the checks that need
the resolution; :meth:`Parameters.check_grid` adds the one that needs the grid. Nothing
else converts a unit or checks an option.

Examples
--------
>>> opts = ExtractOptions(window=62)
>>> p = resolve(opts, resolution=0.05)
>>> round(p.sigma_px, 3), p.methods, round(p.sigma, 4), p.log_floor
(10.333, ('recursive',), 0.5167, 5e-05)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal, cast

import numpy as np

from .._units import sigma_from_cutoff
from ..errors import InputError
from ..types import (
    AGGREGATES,
    GAUSSIAN_METHODS,
    MESH_MODES,
    PLANE_METHODS,
    SPACING_METHODS,
    SUPPORTS,
    Aggregate,
    GaussianMethod,
    MeshMode,
    Plane,
    PlaneMethod,
    SpacingMethod,
    SupportKind,
)
from ._gaussian import auto_method

__all__ = [
    "DEFAULT_WINDOWS_PX",
    "DEFAULT_WINDOW_PX",
    "LOG_FLOOR_FRACTION",
    "MIN_COVERAGE",
    "WINDOW_SIGMAS",
    "ExtractOptions",
    "Parameters",
    "resolve",
]

#: The paper's Gaussian support W in pixels (62 px, about 4 mm on its scans).
DEFAULT_WINDOW_PX = 62.0
#: The scales of a multi-scale extraction when none are given: the paper's W and two
#: octaves below and one above it.
DEFAULT_WINDOWS_PX: tuple[float, ...] = (15.5, 31.0, 62.0, 124.0)
#: Support of the Gaussian in sigmas: W = 6 sigma (+-3 sigma), so sigma = W / 6.
WINDOW_SIGMAS = 6.0
#: Default log floor as a fraction of the pixel size.
LOG_FLOOR_FRACTION = 1e-3
#: Empty pixels get smoothed values where the coverage is at least this fraction of the
#: typical (median) coverage of the pixels with data.
MIN_COVERAGE = 0.5
#: How the resolution was chosen, as recorded in ``metadata.json``.
SPACING_SOURCES = {
    "mean": "estimated mean point spacing (1/sqrt(density))",
    "nn": "estimated median nearest-neighbour distance",
}
#: The definitions recorded next to the values in ``metadata.json``.
WINDOW_DEFINITION = "W = 6 sigma (support +-3 sigma)"
LOG_FLOOR_DEFINITION = (
    "valleys = ln(max(valleys_smoothed, log_floor)); log_floor defaults to "
    f"{LOG_FLOOR_FRACTION:g} x resolution: relief below a thousandth of a pixel is not "
    "resolved by the scan"
)


def _one_of(name: str, value: Any, allowed: Sequence[str], *, optional: bool = False) -> None:
    if (optional and value is None) or value in allowed:
        return
    raise InputError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {value!r}")


def _lengths(name: str, value: float | Sequence[float] | None) -> tuple[float, ...] | None:
    """``value`` (one number or several) as a tuple of finite numbers > 0, distinct."""
    if value is None:
        return None
    items = [value] if isinstance(value, int | float) else list(value)
    try:
        numbers = tuple(float(x) for x in items)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numbers > 0, got {value!r}") from None
    if not numbers:
        raise InputError(f"{name} must hold at least one scale")
    bad = [x for x in numbers if not (math.isfinite(x) and x > 0)]
    if bad:
        raise InputError(f"{name} must be finite numbers > 0, got {bad}")
    if len(set(numbers)) != len(numbers):
        raise InputError(f"{name} must be distinct, got {list(numbers)}")
    return numbers


@dataclass(frozen=True)
class ExtractOptions:
    """The options of an extraction, checked when made (see the module docstring).

    Lengths are in the cloud's unit (``sigma``, ``resolution``, ``log_floor``), windows in
    pixels. ``sigma`` and ``window`` take one scale or several (a multi-scale extraction);
    they are kept as tuples. At most one of ``sigma``, ``window`` and ``cutoff`` is given;
    with none, W = 62 px (or :data:`DEFAULT_WINDOWS_PX` with ``multiscale``).

    Examples
    --------
    >>> ExtractOptions(sigma=2.0, plane_method="horizontal").sigmas
    (2.0,)
    >>> ExtractOptions(window=(31, 62)).is_multiscale
    True
    >>> ExtractOptions(gaussian_method="fast")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    microtopo.errors.InputError: gaussian_method must be one of 'auto', ...; got 'fast'
    """

    resolution: float | SpacingMethod | None = None
    #: One sigma or several (cloud units); kept as a tuple (:attr:`sigmas`).
    sigma: float | Sequence[float] | None = None
    #: One window W or several (pixels); kept as a tuple (:attr:`windows`).
    window: float | Sequence[float] | None = None
    #: ISO 16610-61 cutoff wavelength instead of sigma (``--cutoff 250um``): a length in
    #: the data's unit or with a unit; converted by :func:`resolve` once the unit is known.
    cutoff: float | str | None = None
    aggregate: Aggregate = "mean"
    up: tuple[float, float, float] | None = None
    plane_method: PlaneMethod = "lstsq"
    gaussian_method: GaussianMethod = "auto"
    log_floor: float | None = None
    min_coverage: float = MIN_COVERAGE
    mesh_mode: MeshMode | None = None
    #: Support surface: "plane", "cylinder" or "quadric" (``--support``).
    support: SupportKind = "plane"
    #: Several scales even when one (or none) is given (``--multiscale``).
    multiscale: bool = False
    #: ``"auto"``: split into quasi-planar patches (``--patches auto``).
    patches: Literal["auto"] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "sigma", _lengths("sigma", self.sigma))
        set_(self, "window", _lengths("window", self.window))
        given = [n for n in ("sigma", "window", "cutoff") if getattr(self, n) is not None]
        if len(given) > 1:
            raise InputError(
                f"give one of sigma (cloud units), window (pixels) or cutoff, not both "
                f"{' and '.join(given)}"
            )
        res = self.resolution
        if isinstance(res, str):
            _one_of("resolution", res, SPACING_METHODS)
        elif res is not None:
            if isinstance(res, bool) or not (isinstance(res, int | float) and math.isfinite(res)):
                raise InputError(f"resolution must be a length > 0, 'mean' or 'nn'; got {res!r}")
            if res <= 0:
                raise InputError(f"resolution must be a finite length > 0, got {res}")
            set_(self, "resolution", float(res))
        _one_of("aggregate", self.aggregate, AGGREGATES)
        _one_of("plane_method", self.plane_method, PLANE_METHODS)
        _one_of("gaussian_method", self.gaussian_method, GAUSSIAN_METHODS)
        _one_of("mesh_mode", self.mesh_mode, MESH_MODES, optional=True)
        _one_of("support", self.support, SUPPORTS)
        _one_of("patches", self.patches, ("auto",), optional=True)
        if not 0.0 <= self.min_coverage <= 1.0:
            raise InputError(f"min_coverage must be within [0, 1], got {self.min_coverage}")
        if self.log_floor is not None and not (
            math.isfinite(self.log_floor) and self.log_floor > 0
        ):
            raise InputError(f"log_floor must be a finite number > 0, got {self.log_floor}")
        if self.up is not None:  # any 3-vector (a list, an array)
            set_(self, "up", tuple(float(x) for x in np.ravel(np.asarray(self.up, dtype=float))))

    @property
    def sigmas(self) -> tuple[float, ...] | None:
        """The sigmas given (cloud units), as a tuple."""
        return cast("tuple[float, ...] | None", self.sigma)

    @property
    def windows(self) -> tuple[float, ...] | None:
        """The windows given (pixels), as a tuple."""
        return cast("tuple[float, ...] | None", self.window)

    @property
    def is_multiscale(self) -> bool:
        """Whether the maps are computed at several scales."""
        return self.multiscale or len(self.sigmas or self.windows or ()) > 1

    @property
    def in_memory_only(self) -> bool:
        """Whether these options need the in-memory extraction (no streaming for them)."""
        return self.is_multiscale or self.patches is not None or self.support != "plane"

    def fields(self) -> dict[str, Any]:
        """The options of this class (not of a subclass) by name: to build another kind."""
        return {f.name: getattr(self, f.name) for f in fields(ExtractOptions)}


@dataclass(frozen=True)
class Parameters:
    """What the filters need, in pixels, resolved from :class:`ExtractOptions` and the
    data's resolution by :func:`resolve`."""

    resolution: float
    resolution_source: str
    #: Standard deviations in pixels, increasing.
    sigmas_px: tuple[float, ...]
    #: The Gaussian of each scale (``"recursive"`` or ``"exact"``).
    methods: tuple[str, ...]
    log_floor: float
    min_coverage: float

    def _one_scale(self) -> None:
        if len(self.sigmas_px) != 1:
            raise InputError(
                f"{len(self.sigmas_px)} scales were given where one is taken; use "
                "microtopo.topography.multiscale (--multiscale) for several"
            )

    @property
    def sigma_px(self) -> float:
        """The standard deviation in pixels of a one-scale extraction."""
        self._one_scale()
        return self.sigmas_px[0]

    @property
    def method(self) -> str:
        """The Gaussian of a one-scale extraction."""
        self._one_scale()
        return self.methods[0]

    @property
    def sigma(self) -> float:
        """The standard deviation of a one-scale extraction, in the cloud's unit."""
        return self.sigma_px * self.resolution

    def check_grid(self, rows: int, cols: int) -> None:
        """Refuse a sigma that would make the smoothed surface a plane on this grid."""
        for s in self.sigmas_px:
            if s > 2 * max(rows, cols):
                raise InputError(
                    f"sigma {s * self.resolution:.4g} is {s:.4g} pixels but the map is only "
                    f"{rows} x {cols} pixels; the smoothed surface would be a plane: use a "
                    "sigma below the size of the scan"
                )

    def metadata(self) -> dict[str, Any]:
        """The ``metadata.json`` entries of a one-scale extraction's parameters."""
        from .._units import CUTOFF_DEFINITION, cutoff_from_sigma

        return {
            "resolution": self.resolution,
            "resolution_source": self.resolution_source,
            "sigma": self.sigma,
            "sigma_px": self.sigma_px,
            "window_px": WINDOW_SIGMAS * self.sigma_px,
            "window_definition": WINDOW_DEFINITION,
            "cutoff": cutoff_from_sigma(self.sigma),
            "cutoff_definition": CUTOFF_DEFINITION,
            "gaussian_method": self.method,
            "log_floor": self.log_floor,
            "log_floor_definition": LOG_FLOOR_DEFINITION,
            "min_coverage": self.min_coverage,
        }


def method_for(
    gaussian_method: str, sigma_px: float, *, height_map_pixels: int | None = None
) -> str:
    """The Gaussian ``gaussian_method`` stands for at ``sigma_px``: ``"auto"`` resolved by
    :func:`~microtopo.topography.auto_method`, else itself."""
    if gaussian_method == "auto":
        return auto_method(sigma_px, height_map_pixels=height_map_pixels)
    return gaussian_method


def split_support(support: Any) -> tuple[SupportKind, Any, Any]:
    """A ``support`` argument (a kind, a :class:`~microtopo.Plane`, a fitted surface or
    None) as (the option's kind, the plane given, the surface given)."""
    if isinstance(support, Plane):
        return "plane", support, None
    if support is None or isinstance(support, str):
        return cast(SupportKind, support or "plane"), None, None
    return "plane", None, support


def spacing_source(method: SpacingMethod) -> str:
    """How an estimated resolution was chosen, as ``metadata.json`` says it."""
    return SPACING_SOURCES[method]


def resolve(
    options: ExtractOptions,
    *,
    resolution: float,
    resolution_source: str = "given",
    units: str | None = None,
    height_map_pixels: int | None = None,
) -> Parameters:
    """The :class:`Parameters` of ``options`` at ``resolution`` (the data's, given or
    estimated): each sigma in pixels (from sigma, the window or the ISO cutoff in
    ``units``), the Gaussian ``"auto"`` stands for at each
    (:func:`~microtopo.topography.auto_method`; ``height_map_pixels`` for a height map),
    the log floor. A sigma under half a pixel is refused.
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise InputError(f"resolution must be a finite length > 0, got {resolution}")
    if options.cutoff is not None:
        sigmas_px = [sigma_from_cutoff(options.cutoff, units) / resolution]
    elif options.sigmas is not None:
        sigmas_px = [s / resolution for s in options.sigmas]
    else:
        windows = options.windows
        if windows is None:
            windows = DEFAULT_WINDOWS_PX if options.multiscale else (DEFAULT_WINDOW_PX,)
        sigmas_px = [w / WINDOW_SIGMAS for w in windows]
    sigmas_px.sort()
    for s in sigmas_px:
        if s < 0.5:
            raise InputError(
                f"sigma {s * resolution:.4g} is {s:.3g} pixels, less than half a pixel: "
                "smoothing would do nothing and the topography would be zero; use a larger "
                "sigma or a finer resolution"
            )
    methods = tuple(
        method_for(options.gaussian_method, s, height_map_pixels=height_map_pixels)
        for s in sigmas_px
    )
    floor = LOG_FLOOR_FRACTION * resolution if options.log_floor is None else options.log_floor
    return Parameters(
        resolution=float(resolution),
        resolution_source=resolution_source,
        sigmas_px=tuple(sigmas_px),
        methods=methods,
        log_floor=float(floor),
        min_coverage=float(options.min_coverage),
    )
