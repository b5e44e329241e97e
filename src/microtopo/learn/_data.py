"""Labelled data sets: which files, which split, and one extraction setting for all.

A **data set** is a folder of labelled point clouds, one surface per file:

- a folder written by ``microtopo synth`` (:func:`microtopo.datasets.write_synthetic_dataset`):
  its ``dataset.json`` lists the surfaces (``files``) in order;
- any other folder: every file with a point-cloud suffix that microtopo reads
  (``.ply .las .laz .xyz .csv ...``), sorted by name. Each must carry per-point labels
  (0 natural, 1 engraving: a PLY ``label``/``class`` property, LAS classification, ...).

A single labelled file is a data set of one surface (enough for ``microtopo train``).

**One extraction for the whole data set.** Every surface is extracted with the same
resolution and Gaussian, so a block has the same size in pixels everywhere and a model can
apply its parameters to a new scan: the resolution is the one given, else the median of the
surfaces' estimated point spacings (``"mean"``, or ``"nn"`` on request); sigma is the one
given, else ``window / 6`` times that resolution (default window: the paper's 62 px).
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import FileFormatError, InputError, MicrotopoIOError
from ..types import PointCloud

if TYPE_CHECKING:
    from ..features import CloudRepresentation, Representation
    from ..topography import ExtractOptions, TopographyMaps

log = logging.getLogger("microtopo")

__all__ = [
    "ExtractionPlan",
    "Surface",
    "check_cloud_for",
    "dataset_surfaces",
    "plan_extraction",
    "representations_of",
    "select_surfaces",
]


@dataclass(frozen=True)
class Surface:
    """One labelled surface of a data set.

    Attributes
    ----------
    index : int
        Position in the data set (the ``groups`` id of its blocks).
    name : str
        The file name without its suffix (``surface_03``).
    path : Path
    """

    index: int
    name: str
    path: Path

    def read(self) -> PointCloud:
        """Read the cloud; refuse one without labels."""
        from ..io import read_points

        cloud = read_points(self.path)
        if cloud.labels is None:
            raise InputError(
                f"surface {self.name} ({self.path}) has no per-point labels; a data set needs "
                "labelled clouds (PLY 'label' property, LAS classification, ...)"
            )
        return cloud


def _stem(path: Path) -> str:
    name = path.name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    return Path(name).stem


def dataset_surfaces(path: str | os.PathLike[str]) -> list[Surface]:
    """The surfaces of a data set folder (or of a single labelled file).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from microtopo.datasets import write_synthetic_dataset
    >>> tmp = pathlib.Path(tempfile.mkdtemp()) / "synth"
    >>> _ = write_synthetic_dataset(tmp, n_surfaces=2, n_points=20_000)
    >>> [s.name for s in dataset_surfaces(tmp)]
    ['surface_00', 'surface_01']
    """
    from ..io import format_for_path

    root = Path(path)
    if not root.exists():
        raise MicrotopoIOError(f"data set {root} does not exist; give a folder or a file")
    if root.is_file():
        return [Surface(0, _stem(root), root)]
    index = root / "dataset.json"
    files: list[Path]
    if index.is_file():
        try:
            info = json.loads(index.read_text(encoding="utf-8"))
            files = [root / str(f) for f in info["files"]]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(
                f"{index} is not a microtopo data set description (a 'files' list): {exc}"
            ) from None
        missing = [f.name for f in files if not f.exists()]
        if missing:
            raise MicrotopoIOError(
                f"data set {root}: {', '.join(missing)}, listed in dataset.json, "
                f"{'is' if len(missing) == 1 else 'are'} missing"
            )
        from .._atomic import check_readable

        for f in files:  # a folder, a FIFO (reading it would wait forever)...
            check_readable(f)
    else:
        files = []
        for p in sorted(root.iterdir()):
            if not p.is_file() or p.name.startswith("."):
                continue
            try:
                format_for_path(p)
            except FileFormatError:
                continue
            files.append(p)
    if not files:
        raise InputError(
            f"data set {root} holds no point-cloud file; give a folder written by "
            "'microtopo synth' or a folder of labelled clouds (.ply, .las, .xyz, ...)"
        )
    names = [_stem(f) for f in files]
    if len(set(names)) != len(names):
        raise InputError(f"data set {root}: two files have the same name without suffix")
    return [Surface(i, n, f) for i, (n, f) in enumerate(zip(names, files, strict=True))]


def select_surfaces(surfaces: Sequence[Surface], wanted: Sequence[str | int]) -> list[Surface]:
    """The surfaces named by ``wanted``: a name, a file name, or an index.

    Examples
    --------
    >>> from pathlib import Path
    >>> s = [Surface(i, f"surface_0{i}", Path(f"surface_0{i}.ply")) for i in range(3)]
    >>> [x.index for x in select_surfaces(s, ["surface_02", "0", "surface_01.ply"])]
    [2, 0, 1]
    """
    out: list[Surface] = []
    for w in wanted:
        key = str(w).strip()
        hit = [s for s in surfaces if key in (s.name, s.path.name)]
        if not hit and key.lstrip("-").isdigit():
            i = int(key)
            if -len(surfaces) <= i < len(surfaces):
                hit = [surfaces[i]]
        if not hit:
            raise InputError(
                f"no surface {key!r} in the data set; its surfaces are "
                f"{', '.join(s.name for s in surfaces)} (or give an index 0-{len(surfaces) - 1})"
            )
        if hit[0] in out:
            raise InputError(f"surface {hit[0].name} is named twice")
        out.append(hit[0])
    return out


@dataclass(frozen=True)
class ExtractionPlan:
    """The extraction settings shared by every surface (see the module docstring).

    Attributes
    ----------
    options : ExtractOptions
        With ``resolution`` and ``sigma`` set (``window`` None).
    resolution_source : str
        ``"given"`` or how it was estimated.
    spacings : dict of str to float
        The estimated spacing of every surface (empty when the resolution was given).
    units : str or None
        The data set's length unit.
    """

    options: ExtractOptions
    resolution_source: str
    spacings: dict[str, float]
    units: str | None

    @property
    def resolution(self) -> float:
        """Pixel size, cloud units."""
        assert isinstance(self.options.resolution, float)
        return self.options.resolution

    @property
    def sigma(self) -> float:
        """Gaussian standard deviation, cloud units."""
        assert self.options.sigmas is not None
        return self.options.sigmas[0]

    def extract(self, cloud: PointCloud) -> TopographyMaps:
        """Extract ``cloud`` with these settings."""
        from ..topography import extract_with

        return extract_with(cloud, self.options)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        from ..topography import WINDOW_SIGMAS

        o = self.options
        return {
            "resolution": self.resolution,
            "resolution_source": self.resolution_source,
            "sigma": self.sigma,
            "window_px": WINDOW_SIGMAS * self.sigma / self.resolution,
            "aggregate": o.aggregate,
            "plane_method": o.plane_method,
            "gaussian_method": o.gaussian_method,
            "up": None if o.up is None else list(o.up),
            "support": str(getattr(o, "support", "plane")),
            "units": self.units,
            "spacings": self.spacings,
        }


def plan_extraction(
    surfaces: Sequence[Surface], options: ExtractOptions | None = None
) -> ExtractionPlan:
    """Fix one resolution and sigma for all ``surfaces`` (reads each to estimate spacing).

    Units must agree between surfaces (a surface without a unit takes the others').
    """
    from ..geometry import fit_plane
    from ..raster import estimate_spacing
    from ..topography import WINDOW_SIGMAS, ExtractOptions, resolve, spacing_source

    opts = options or ExtractOptions()
    units: set[str] = set()
    spacings: dict[str, float] = {}
    given = opts.resolution if isinstance(opts.resolution, float) else None
    how = opts.resolution if isinstance(opts.resolution, str) else "mean"
    for s in surfaces:
        if given is not None and units:
            break
        t = time.perf_counter()
        cloud = s.read()
        if cloud.units:
            units.add(str(cloud.units))
        if given is None:
            up = None if opts.up is None else np.asarray(opts.up, dtype=float)
            plane = fit_plane(cloud, method=opts.plane_method, up=up)
            spacings[s.name] = float(estimate_spacing(cloud, plane=plane, method=how))
            log.info("%s: spacing %.5g (%.1f s)", s.name, spacings[s.name], time.perf_counter() - t)
        del cloud
    if len(units) > 1:
        raise InputError(
            f"the surfaces have different length units ({', '.join(sorted(units))}); convert "
            "them to one unit first"
        )
    unit = next(iter(units)) if units else None
    if given is None:
        resolution = float(np.median(list(spacings.values())))
        source = f"median of the surfaces' {spacing_source(how)}"
    else:
        resolution, source = given, "given"
    sigma = resolve(opts, resolution=resolution, resolution_source=source, units=unit).sigma
    log.info(
        "extraction for all surfaces: resolution %.5g (%s), sigma %.5g (W = %.3g px)",
        resolution,
        source,
        sigma,
        WINDOW_SIGMAS * sigma / resolution,
    )
    return ExtractionPlan(
        options=replace(opts, resolution=resolution, sigma=sigma, window=None, cutoff=None),
        resolution_source=source,
        spacings=spacings,
        units=unit,
    )


def check_cloud_for(cloud: PointCloud, representations: Sequence[str], what: str) -> None:
    """Refuse a cloud that lacks what a representation needs (colours for ``color``)."""
    if "color" in representations and cloud.rgb is None:
        raise InputError(
            f"representation 'color' needs colours but {what} has none; use a representation "
            "of the geometry (depth, dgm, etm)"
        )


def representations_of(
    maps: TopographyMaps, names: Sequence[str], *, cloud: PointCloud | None = None
) -> dict[str, Representation | CloudRepresentation]:
    """The representations ``names`` of an extraction (float64 copies of its maps; for
    ``3d``, the points of ``cloud``, the cloud ``maps`` was extracted from)."""
    from ..features import CLOUD_REPRESENTATION, cloud_representation, representation

    out: dict[str, Representation | CloudRepresentation] = {}
    for r in names:
        if r != CLOUD_REPRESENTATION:
            out[r] = representation(maps, r)
        elif cloud is None:
            raise InputError(f"representation {r!r} needs the point cloud of the maps")
        else:
            out[r] = cloud_representation(cloud, maps)
    return out
