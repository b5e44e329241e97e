"""The 2D representations that block features are computed on.

All come from one extraction and lie on its grid (:class:`~microtopo.GridSpec`); every
channel is a float64 map of shape (rows, cols) with NaN where it has no value:

========================  ================================================================
``color``                 grey level of the mean colour, ``0.2125 R + 0.7154 G + 0.0721 B``
                          (scikit-image's ``rgb2gray`` weights), 0-255; NaN where no point
                          fell (features that need one channel use it).
``depth``                 the depth map D (cloud units, positive away from the viewer).
``dgm``                   the depth-gradient map |grad D| (a slope: cloud unit per cloud
                          unit). Central differences ``(D[i+1] - D[i-1]) / 2r`` where both
                          neighbours along an axis have data, a one-sided difference where
                          only one has, NaN where neither has or D itself is missing:
                          scattered empty pixels (a fifth of the pixels of a synthetic scan
                          at the default resolution) do not become fake cliffs.
``etm``                   the enhanced topography maps: two channels, ``valleys`` Ev and
                          ``peaks`` Ep; features are computed on each and concatenated.
``etm_valleys``           Ev alone.
``etm_peaks``             Ep alone.
``topography``            T = D - D^ (beyond the paper; what the ISO 25178 parameters use).
``etm_ms``                the multi-scale ETM (the paper's future work): Ev and Ep at the
                          sigmas ``MULTISCALE_FACTORS`` x the extraction's sigma (W = 15.5,
                          31, 62 and 124 px for the default 62 px), eight channels
                          ``valleys_s0 .. valleys_s3, peaks_s0 .. peaks_s3``, computed from
                          the extraction's raster by :func:`microtopo.multiscale` (scale
                          s2 is the extraction's own ETM).
``3d``                    not a map: the scan's points on the extraction's grid, for the
                          dense 3D descriptors (PFH, FPFH, SHOT, 3DSC) on the same blocks;
                          built from the cloud by :func:`~microtopo.features.cloud_representation`.
========================  ================================================================

``data`` marks the pixels where points fell (``count > 0``); block validity is measured on
it, the same for every representation of one extraction, so that all representations and
features of a scan describe the same blocks (paired comparisons).
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..types import GridSpec
from . import _kernels

if TYPE_CHECKING:
    from ..topography import MultiScaleMaps, TopographyMaps

__all__ = [
    "MULTISCALE_FACTORS",
    "REPRESENTATIONS",
    "Representation",
    "depth_gradient",
    "grey_level",
    "read_representation",
    "representation",
    "value_ranges",
]

#: The scales of ``etm_ms``, as multiples of the extraction's sigma.
MULTISCALE_FACTORS = (0.25, 0.5, 1.0, 2.0)
#: Representation names and their channels.
REPRESENTATIONS: dict[str, tuple[str, ...]] = {
    "color": ("grey",),
    "depth": ("depth",),
    "dgm": ("dgm",),
    "etm": ("valleys", "peaks"),
    "etm_valleys": ("valleys",),
    "etm_peaks": ("peaks",),
    "topography": ("topography",),
    "etm_ms": tuple(
        f"{m}_s{k}" for m in ("valleys", "peaks") for k in range(len(MULTISCALE_FACTORS))
    ),
    "3d": ("cloud",),
}

#: Weights of R, G, B in the grey level (those of ``skimage.color.rgb2gray``).
GREY_WEIGHTS = (0.2125, 0.7154, 0.0721)
#: Default robust value range: these percentiles of the finite values.
DEFAULT_PERCENTILES = (0.5, 99.5)
#: Fixed value range of the grey level.
GREY_RANGE = (0.0, 255.0)
_RANGE_SAMPLES = 2_000_000


@dataclass(frozen=True, eq=False)
class Representation:
    """One 2D representation of a scan: named channels on a grid.

    Parameters
    ----------
    name : str
        The representation (see :data:`REPRESENTATIONS`; any name for arrays of your own).
    channels : mapping of str to ndarray of shape (rows, cols)
        The maps, converted to float64; NaN = no value.
    grid : GridSpec
        Where the pixels are.
    data : ndarray of bool, shape (rows, cols), optional
        Pixels with measured data; default: pixels where every channel is finite.
    labels : ndarray of int, shape (rows, cols), optional
        Per-pixel class (-1 = none).
    units : str, optional
        Length unit of the grid (``"mm"``); sets the default block size.

    Examples
    --------
    >>> import numpy as np
    >>> from microtopo import GridSpec
    >>> grid = GridSpec(u0=0.0, v0=3.2, resolution=0.1, rows=32, cols=32)
    >>> rep = Representation("topography", {"topography": np.zeros((32, 32))}, grid)
    >>> rep.channel_names, rep.shape
    (('topography',), (32, 32))
    """

    name: str
    channels: Mapping[str, NDArray[np.float64]]
    grid: GridSpec
    data: NDArray[np.bool_] | None = None
    labels: NDArray[np.int16] | None = None
    units: str | None = None

    def __post_init__(self) -> None:
        if not self.channels:
            raise InputError("a representation needs at least one channel")
        shape = self.grid.shape
        chans: dict[str, NDArray[np.float64]] = {}
        for key, arr in dict(self.channels).items():
            a = np.asarray(arr, dtype=np.float64)
            if a.shape != shape:
                raise InputError(
                    f"channel {key!r} has shape {a.shape} but the grid is {shape[0]} x "
                    f"{shape[1]}; give maps of the grid's shape"
                )
            chans[key] = a
        object.__setattr__(self, "channels", chans)
        if self.data is None:
            data = np.logical_and.reduce([np.isfinite(a) for a in chans.values()])
        else:
            data = np.asarray(self.data, dtype=bool)
            if data.shape != shape:
                raise InputError(f"data mask has shape {data.shape}, the grid {shape}")
        object.__setattr__(self, "data", data)
        if self.labels is not None:
            lab = np.asarray(self.labels)
            if lab.shape != shape or not np.issubdtype(lab.dtype, np.integer):
                raise InputError(
                    f"labels must be an integer map of shape {shape}, got {lab.dtype} {lab.shape}"
                )
            object.__setattr__(self, "labels", lab.astype(np.int16, copy=False))

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Names of the channels, in order."""
        return tuple(self.channels)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.grid.shape

    @property
    def data_mask(self) -> NDArray[np.bool_]:
        """Pixels with measured data (never None after construction)."""
        assert self.data is not None
        return self.data


def grey_level(rgb: ArrayLike, valid: ArrayLike | None = None) -> NDArray[np.float64]:
    """Grey level 0-255 of an RGB image (``rgb2gray`` weights); NaN outside ``valid``.

    Examples
    --------
    >>> import numpy as np
    >>> grey_level(np.full((1, 2, 3), 255, np.uint8), valid=[[True, False]])
    array([[255.,  nan]])
    """
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise InputError(f"rgb must have shape (rows, cols, 3), got {arr.shape}")
    w = np.asarray(GREY_WEIGHTS)
    grey = arr.astype(np.float64) @ w
    if valid is not None:
        grey[~np.asarray(valid, dtype=bool)] = np.nan
    return grey


def depth_gradient(depth: ArrayLike, resolution: float) -> NDArray[np.float64]:
    """Depth-gradient map |grad D|, hole-aware (see the module docstring).

    Parameters
    ----------
    depth : ndarray of shape (rows, cols)
        NaN = no data.
    resolution : float
        Pixel size, in the unit of the depths.

    Returns
    -------
    ndarray of shape (rows, cols), float64
        The slope magnitude; NaN where it cannot be computed.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.add.outer(np.zeros(4), 0.5 * np.arange(5.0))   # slope 0.5 / 0.1 = 5 along u
    >>> d[1, 2] = np.nan
    >>> g = depth_gradient(d, 0.1)
    >>> bool(np.allclose(g[np.isfinite(g)], 5.0)), bool(np.isnan(g[1, 2]))
    (True, True)
    """
    d = np.ascontiguousarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise InputError(f"depth must be a 2D map, got shape {d.shape}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise InputError(f"resolution must be a finite length > 0, got {resolution}")
    out = np.empty_like(d)
    _kernels.gradient_magnitude(d, float(resolution), out)
    return out


def representation(maps: TopographyMaps | MultiScaleMaps, name: str = "etm") -> Representation:
    """Build the representation ``name`` of an extraction.

    Parameters
    ----------
    maps : TopographyMaps or MultiScaleMaps
        The result of :func:`microtopo.extract` (or of :func:`microtopo.multiscale`).
    name : {"color", "depth", "dgm", "etm", "etm_valleys", "etm_peaks", "topography", \
"etm_ms"}
        ``etm_ms`` of single-scale maps runs :func:`microtopo.multiscale` on them at
        :data:`MULTISCALE_FACTORS` x their sigma (same log floor and coverage rule; the
        factor-1 scale is the maps themselves);
        of multi-scale maps it takes their first four scales' ETM as they are.

    Returns
    -------
    Representation
        Float64 copies of the maps (the input is not modified), the data mask
        ``count > 0`` and the pixel labels of a labelled scan.

    Examples
    --------
    >>> import numpy as np
    >>> import microtopo
    >>> g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
    >>> maps = microtopo.extract(np.c_[g, 0.01 * np.sin(g[:, 0] * 3)], resolution=0.1, sigma=0.6)
    >>> rep = representation(maps, "etm")
    >>> rep.channel_names
    ('valleys', 'peaks')
    >>> representation(maps, "etm_ms").channel_names[:2]
    ('valleys_s0', 'valleys_s1')
    """
    from ..topography import TopographyMaps, multiscale

    if name == "etm_ms" and isinstance(maps, TopographyMaps):
        maps = multiscale(  # reuses the maps themselves for the factor-1 scale
            maps,
            sigmas=[f * maps.sigma for f in MULTISCALE_FACTORS],
            log_floor=maps.log_floor,
            min_coverage=maps.min_coverage,
        )
    return _from_arrays(name, _MapsAccess(maps), maps.grid, maps.units)


def read_representation(folder: str | os.PathLike[str], name: str = "etm") -> Representation:
    """Build the representation ``name`` from a folder written by ``microtopo extract``.

    Reads the maps (and ``count``, ``rgb``, ``labels``) from ``maps.npz`` where the folder
    has one (``--npz``), else from its TIFFs (``color.tif`` for the colours), and the grid
    and units of ``metadata.json``.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> import microtopo
    >>> g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    >>> maps = microtopo.extract(np.c_[g, np.zeros(len(g))], resolution=0.1, sigma=0.4)
    >>> out = maps.save(pathlib.Path(tempfile.mkdtemp()) / "maps")
    >>> read_representation(out, "depth").shape
    (40, 40)
    """
    from ..errors import FileFormatError, MicrotopoIOError

    root = Path(folder)
    npz, meta_path = root / "maps.npz", root / "metadata.json"
    if not meta_path.is_file() or not (npz.is_file() or (root / "count.tif").is_file()):
        raise MicrotopoIOError(
            f"{root} holds no maps: give a folder written by 'microtopo extract' (metadata.json "
            "and the TIFFs, or maps.npz)"
        )
    try:
        meta = json.loads(meta_path.read_text())
        g = meta["grid"]
        grid = GridSpec(
            float(g["origin"][0]),
            float(g["origin"][1]),
            float(g.get("resolution", meta.get("resolution"))),
            int(g["rows"]),
            int(g["cols"]),
        )
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise FileFormatError(f"{meta_path}: no usable grid description ({exc})") from None
    units = meta.get("units")
    arrays: Mapping[str, Any]
    if npz.is_file():
        try:
            with np.load(npz) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise FileFormatError(
                f"{npz} is not a readable maps.npz ({type(exc).__name__}: {exc}); extract again "
                "with --npz, or remove it and the maps are read from the TIFFs"
            ) from None
    else:
        arrays = _TiffFolder(root)
    return _from_arrays(
        name, _MapsAccess(arrays), grid, None if units in (None, "unknown") else str(units)
    )


class _TiffFolder(Mapping[str, Any]):
    """The TIFFs of an output folder as a mapping ``name -> array``, read when asked for
    (``rgb`` is ``color.tif``)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.names = {p.stem: p for p in sorted(root.glob("*.tif"))}
        if "color" in self.names:
            self.names["rgb"] = self.names.pop("color")
        self.cache: dict[str, Any] = {}

    def __getitem__(self, key: str) -> Any:
        from ..io.tiff import read_tiff

        if key not in self.cache:
            self.cache[key] = read_tiff(self.names[key])[0]
        return self.cache[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)


def _check_name(name: str) -> None:
    if name not in REPRESENTATIONS:
        raise InputError(
            f"unknown representation {name!r}; choose from {', '.join(REPRESENTATIONS)}"
        )
    if name == "3d":
        raise InputError(
            "representation '3d' is the point cloud, not a map: build it from the cloud and "
            "its extraction with microtopo.features.cloud_representation(cloud, maps)"
        )


class _MapsAccess:
    """Array access by name: a :class:`TopographyMaps` or a mapping (``maps.npz``)."""

    def __init__(self, source: Any) -> None:
        self.source = source

    def get(self, key: str) -> NDArray[Any] | None:
        src = self.source
        if isinstance(src, Mapping):
            if key in src:
                return np.asarray(src[key])
            base, _, k = key.rpartition("_s")  # one band of a multi-scale stack
            if k.isdigit() and base in src and np.ndim(src[base]) == 3 and int(k) < len(src[base]):
                return np.asarray(src[base][int(k)])
            return None
        if key == "rgb":
            return src.raster.rgb
        if key == "labels":
            return src.raster.labels
        return np.asarray(src.map(key))


def _from_arrays(
    name: str, access: _MapsAccess, grid: GridSpec, units: str | None
) -> Representation:
    _check_name(name)
    count = access.get("count")
    if count is None:
        raise InputError("the maps have no 'count' layer; it marks the pixels with data")
    data = np.asarray(count) > 0
    labels = access.get("labels")

    def need(key: str) -> NDArray[np.float64]:
        arr = access.get(key)
        if arr is None:
            raise InputError(f"representation {name!r} needs the map {key!r}, which is missing")
        return np.array(arr, dtype=np.float64)  # a copy: the source is never modified

    chans: dict[str, NDArray[np.float64]] = {}
    if name == "color":
        rgb = access.get("rgb")
        if rgb is None:
            raise InputError(
                "representation 'color' needs the scan's colours, but it has none; "
                "use depth, dgm or etm"
            )
        chans["grey"] = grey_level(rgb, data)
    elif name == "dgm":
        chans["dgm"] = depth_gradient(need("depth"), grid.resolution)
    else:
        for ch in REPRESENTATIONS[name]:
            chans[ch] = need(ch)
    return Representation(name, chans, grid, data=data, labels=labels, units=units)


def value_ranges(
    sources: Iterable[TopographyMaps | Representation],
    *,
    representation: str | None = None,
    percentiles: tuple[float, float] = DEFAULT_PERCENTILES,
) -> dict[str, tuple[float, float]]:
    """Fixed value ranges per channel for a whole data set (for GHS bins, GLCM levels).

    The ``percentiles`` of the finite values of every channel, pooled over all
    ``sources`` (each contributes an evenly strided sample of at most 2 million values);
    for ``color`` the grey range is fixed to (0, 255). Compute them once over every
    surface of a data set and pass them to :func:`block_features` as ``value_range`` so
    the histogram bins mean the same on every surface.

    Parameters
    ----------
    sources : iterable of TopographyMaps or Representation
    representation : str, optional
        Which representation of :class:`~microtopo.TopographyMaps` sources (default
        ``"etm"``); leave it out for :class:`Representation` sources.
    percentiles : (float, float)
        Lower and upper percentile, in [0, 100].

    Returns
    -------
    dict of str to (float, float)
        ``{channel: (lo, hi)}``.

    Examples
    --------
    >>> import numpy as np
    >>> from microtopo import GridSpec
    >>> grid = GridSpec(0.0, 1.0, 0.1, 10, 10)
    >>> rep = Representation("depth", {"depth": np.arange(100.0).reshape(10, 10)}, grid)
    >>> value_ranges([rep], percentiles=(0, 100))
    {'depth': (0.0, 99.0)}
    """
    lo_p, hi_p = (float(p) for p in percentiles)
    if not 0.0 <= lo_p < hi_p <= 100.0:
        raise InputError(
            f"percentiles must be two numbers 0 <= low < high <= 100, got {percentiles}"
        )
    pooled: dict[str, list[NDArray[np.float64]]] = {}
    for src in sources:
        rep = as_representation(src, representation)
        for ch, arr in rep.channels.items():
            flat = arr.ravel()
            step = max(1, flat.size // _RANGE_SAMPLES)
            sample = flat[::step]
            pooled.setdefault(ch, []).append(sample[np.isfinite(sample)])
    if not pooled:
        raise InputError("value_ranges needs at least one source")
    out: dict[str, tuple[float, float]] = {}
    for ch, parts in pooled.items():
        if ch == "grey":
            out[ch] = GREY_RANGE
            continue
        vals = np.concatenate(parts)
        if vals.size == 0:
            raise InputError(f"channel {ch!r} has no finite value in any source")
        lo, hi = (float(x) for x in np.percentile(vals, [lo_p, hi_p]))
        if not hi > lo:
            hi = lo + max(abs(lo) * 1e-6, 1e-12)
        out[ch] = (lo, hi)
    return out


def as_representation(source: TopographyMaps | Representation, name: str | None) -> Representation:
    """``source`` itself (a :class:`Representation`) or its representation ``name``.

    ``name`` None means the source's own representation, or ``"etm"`` for maps.
    """
    if isinstance(source, Representation):
        if name is not None and name != source.name:
            raise InputError(
                f"the source is already the representation {source.name!r}, but "
                f"representation={name!r} was asked; leave representation out"
            )
        return source
    from ..topography import TopographyMaps

    if not isinstance(source, TopographyMaps):
        raise InputError(
            f"block features need a TopographyMaps (microtopo.extract) or a Representation, "
            f"got {type(source).__name__}"
        )
    return representation(source, name or "etm")
