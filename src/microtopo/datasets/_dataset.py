"""Multi-surface synthetic data sets: per-surface parameters, and writing them to a folder."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..errors import InputError
from ..types import PointCloud
from ._params import _check_unit
from ._synthetic import (
    DEFAULT_LABEL_FRACTION,
    MAX_LABEL_FRACTION,
    MAX_POINTS,
    MAX_SPACING,
    MIN_SIDE,
    _as_float,
    _as_int,
    resolve_density,
    synthetic_scan,
)

__all__ = [
    "DEFAULT_SPACING",
    "PAPER_LABEL_FRACTION",
    "PAPER_N_POINTS",
    "PAPER_N_SURFACES",
    "PLY_PROPERTIES",
    "SurfaceSpec",
    "synthetic_dataset",
    "write_synthetic_dataset",
]

PAPER_N_SURFACES = 4
"""Surfaces in the data set of the ICIP 2015 paper (engraved rock art and natural rock)."""
PAPER_N_POINTS = 12_300_000
"""Points in that data set, all surfaces together."""
PAPER_LABEL_FRACTION = DEFAULT_LABEL_FRACTION
"""Share of the points on engravings there (16.6 %)."""
DEFAULT_SPACING = 0.07
"""Point spacing of the synthetic data set, mm (the paper's pixel is about 0.065 mm)."""
PLY_PROPERTIES = ("x", "y", "z", "red", "green", "blue", "label")
"""Vertex properties of the PLY files written by :func:`write_synthetic_dataset`."""

_TARGET_SPREAD = 0.3  # per-surface engraving fractions vary by up to +-30 % of the mean
_MAX_SURFACES = 1000
_ASPECT_LOG = 0.3  # width / height of each surface is exp(U(-0.3, 0.3)): 0.74 to 1.35


@dataclass(frozen=True)
class SurfaceSpec:
    """Parameters of one surface of a synthetic data set (see :func:`synthetic_dataset`).

    Attributes
    ----------
    index : int
        Position in the data set.
    name : str
        ``surface_00``, ``surface_01``, ...; the PLY file is ``name + ".ply"``.
    seed : int
        Seed passed to :func:`synthetic_scan`.
    n_points : int
        Points of the surface.
    size : (float, float)
        Width and height of the patch, mm.
    difficulty : float
        Difficulty knob.
    label_fraction : float
        Target fraction of engraved points on this surface.
    """

    index: int
    name: str
    seed: int
    n_points: int
    size: tuple[float, float]
    difficulty: float
    label_fraction: float

    @property
    def filename(self) -> str:
        """The PLY file name, ``surface_NN.ply``."""
        return f"{self.name}.ply"

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`synthetic_scan` for this surface."""
        return {
            "seed": self.seed,
            "n_points": self.n_points,
            "size": self.size,
            "difficulty": self.difficulty,
            "label_fraction": self.label_fraction,
        }

    def generate(self, **overrides: Any) -> PointCloud:
        """Generate the surface: ``synthetic_scan(**self.kwargs(), **overrides)``."""
        return synthetic_scan(**{**self.kwargs(), **overrides})

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "index": self.index,
            "name": self.name,
            "file": self.filename,
            "seed": self.seed,
            "n_points": self.n_points,
            "size": list(self.size),
            "difficulty": self.difficulty,
            "label_fraction_target": self.label_fraction,
        }


def synthetic_dataset(
    *,
    n_surfaces: int = PAPER_N_SURFACES,
    n_points: int = PAPER_N_POINTS,
    seed: int = 0,
    difficulty: float = 0.5,
    spacing: float = DEFAULT_SPACING,
    label_fraction: float = PAPER_LABEL_FRACTION,
) -> list[SurfaceSpec]:
    """Per-surface parameters of a multi-surface synthetic data set.

    The defaults reproduce the size of the paper's data set: 4 surfaces, 12.3 million points
    in total, 0.07 mm spacing, 16.6 % of the points engraved. ``n_points`` is the total; it
    is split evenly (the first surfaces take the remainder). Each surface keeps the spacing,
    so its patch is ``n * spacing**2`` mm² (about 123 x 123 mm by default) with an aspect
    ratio between 0.74 and 1.35. Engraving fractions vary per surface (up to +-30 %) around
    ``label_fraction`` with a point-weighted mean of exactly ``label_fraction``. The surface
    seeds come from ``numpy.random.SeedSequence(seed).spawn``.

    Parameters
    ----------
    n_surfaces : int
        Number of surfaces, 1 to 1000.
    n_points : int
        Total number of points.
    seed : int
        Seed (>= 0) of the data set.
    difficulty : float
        0 (easy) to 1 (hard), the same for every surface.
    spacing : float
        Mean point spacing, mm (at most 1).
    label_fraction : float
        Mean fraction of engraved points (0 to 0.6).

    Returns
    -------
    list of SurfaceSpec

    Raises
    ------
    InputError
        On a bad parameter, e.g. too few points for the number of surfaces.

    Examples
    --------
    >>> specs = synthetic_dataset(n_surfaces=2, n_points=40_000)
    >>> [s.n_points for s in specs], specs[0].filename
    ([20000, 20000], 'surface_00.ply')
    >>> cloud = specs[1].generate()
    >>> len(cloud)
    20000
    """
    ns = _as_int("n_surfaces", n_surfaces)
    if not 1 <= ns <= _MAX_SURFACES:
        raise InputError(f"the number of surfaces must be between 1 and {_MAX_SURFACES}, got {ns}")
    total = _as_int("n_points", n_points)
    if total < 1:
        raise InputError(f"the number of points must be >= 1, got {total}")
    seed_i = _as_int("seed", seed)
    if seed_i < 0:
        raise InputError(f"seed must be >= 0, got {seed_i}")
    diff = _check_unit("difficulty", difficulty)
    sp = _as_float("spacing", spacing)
    if not sp > 0:
        raise InputError(f"spacing must be > 0 mm, got {sp:g}")
    frac = _as_float("label_fraction", label_fraction)
    if not 0.0 <= frac <= MAX_LABEL_FRACTION:
        raise InputError(f"label_fraction must be between 0 and {MAX_LABEL_FRACTION}, got {frac:g}")

    if sp > MAX_SPACING:
        raise InputError(
            f"spacing must be at most {MAX_SPACING:g} mm (engravings are 1.5-5 mm wide), got {sp:g}"
        )
    per_surface = total // ns
    if math.ceil(total / ns) > MAX_POINTS:
        raise InputError(
            f"{total:,} points over {ns} surface(s) is more than {MAX_POINTS:,} per surface; "
            "use more surfaces"
        )
    narrowest = math.sqrt(per_surface * sp * sp) * math.exp(-_ASPECT_LOG / 2)
    if narrowest < MIN_SIDE:
        per_side = MIN_SIDE * math.exp(_ASPECT_LOG / 2) / sp
        # a spacing of 1e-300 needs more points than a float holds: no count to suggest
        need = ns * math.ceil(per_side**2) if per_side < 1e150 else math.inf
        min_sp = MIN_SIDE * math.exp(_ASPECT_LOG / 2) / math.sqrt(max(per_surface, 1))
        more = f"at least {int(need):,} points, " if need <= ns * MAX_POINTS else ""
        raise InputError(
            f"{total:,} points over {ns} surface(s) at {sp:g} mm spacing make patches only "
            f"{narrowest:.3g} mm wide, under the {MIN_SIDE:g} mm minimum: use {more}fewer "
            f"surfaces, or a spacing of at least {min_sp:.3g} mm"
        )
    counts = np.full(ns, total // ns, dtype=np.int64)
    counts[: total % ns] += 1
    children = np.random.SeedSequence(seed_i).spawn(ns + 1)
    layout = np.random.default_rng(children[0])
    aspect = np.exp(layout.uniform(-_ASPECT_LOG, _ASPECT_LOG, size=ns))
    spread = layout.uniform(-1.0, 1.0, size=ns)
    spread -= float(np.sum(spread * counts) / counts.sum())
    spread /= max(1.0, float(np.abs(spread).max()))
    targets = frac * (1.0 + _TARGET_SPREAD * spread)

    specs = []
    for i in range(ns):
        n_i = int(counts[i])
        area = n_i * sp * sp
        width = math.sqrt(area * aspect[i])
        size = (round(width, 6), round(area / width, 6))
        try:
            resolve_density(n_i, size, None)
        except InputError as exc:
            raise InputError(
                f"{total:,} points over {ns} surfaces at {sp:g} mm spacing: surface {i} "
                f"({n_i:,} points, {size[0]:.3g} x {size[1]:.3g} mm) is not possible: {exc}"
            ) from None
        specs.append(
            SurfaceSpec(
                index=i,
                name=f"surface_{i:02d}",
                seed=int(children[i + 1].generate_state(1)[0]),
                n_points=n_i,
                size=size,
                difficulty=diff,
                label_fraction=float(targets[i]),
            )
        )
    return specs


def write_synthetic_dataset(
    outdir: str | os.PathLike[str],
    *,
    n_surfaces: int = PAPER_N_SURFACES,
    n_points: int = PAPER_N_POINTS,
    seed: int = 0,
    difficulty: float = 0.5,
    spacing: float = DEFAULT_SPACING,
    label_fraction: float = PAPER_LABEL_FRACTION,
    overwrite: bool = False,
    quiet: bool = True,
) -> dict[str, Any]:
    """Generate a data set surface by surface and write it to a new folder, atomically.

    The folder holds ``surface_00.ply``, ... (binary little-endian PLY with vertex
    properties exactly ``x y z red green blue label``) and ``dataset.json`` (global and
    per-surface parameters, the microtopo version, realised point counts and label
    fractions, and each surface's full ``meta``). Only one surface is in memory at a time;
    the same arguments give byte-identical files.

    Parameters
    ----------
    outdir : path-like
        The folder to create (replaced only with ``overwrite``).
    n_surfaces, n_points, seed, difficulty, spacing, label_fraction
        As in :func:`synthetic_dataset`.
    overwrite : bool
        Replace an existing non-empty folder.
    quiet : bool
        No progress report.

    Returns
    -------
    dict
        The content of ``dataset.json``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     info = write_synthetic_dataset(pathlib.Path(tmp) / "synth", n_surfaces=2,
    ...                                    n_points=20_000)
    ...     names = sorted(p.name for p in (pathlib.Path(tmp) / "synth").iterdir())
    >>> names
    ['dataset.json', 'surface_00.ply', 'surface_01.ply']
    >>> info["n_points"]
    20000
    """
    from .._atomic import atomic_output_dir
    from .._progress import Progress
    from ..io import write_ply

    specs = synthetic_dataset(
        n_surfaces=n_surfaces,
        n_points=n_points,
        seed=seed,
        difficulty=difficulty,
        spacing=spacing,
        label_fraction=label_fraction,
    )
    progress = Progress(len(specs), quiet=quiet)
    surfaces: list[dict[str, Any]] = []
    with atomic_output_dir(outdir, overwrite=overwrite) as tmp:
        for spec in specs:
            progress.step(f"{spec.filename}: {spec.n_points:,} points")
            cloud = spec.generate()
            write_ply(Path(tmp) / spec.filename, cloud, binary=True)
            meta = dict(cloud.meta)
            surfaces.append(
                {
                    **spec.to_dict(),
                    "n_points": len(cloud),
                    "label_fraction": meta["label_fraction"],
                    "n_engraved": meta["n_engraved"],
                    "meta": meta,
                }
            )
            del cloud
        n_total = sum(s["n_points"] for s in surfaces)
        n_engraved = sum(s["n_engraved"] for s in surfaces)
        info: dict[str, Any] = {
            "name": "microtopo synthetic rock-art scans",
            "generator": "microtopo.datasets.write_synthetic_dataset",
            "microtopo_version": __version__,
            "units": "mm",
            "seed": int(seed),
            "n_surfaces": len(specs),
            "n_points": n_total,
            "spacing": float(spacing),
            "difficulty": float(difficulty),
            "label_fraction_target": float(label_fraction),
            "label_fraction": n_engraved / n_total,
            "n_engraved": n_engraved,
            "labels": {"0": "natural rock", "1": "engraving"},
            "ply_properties": list(PLY_PROPERTIES),
            "files": [s["file"] for s in surfaces],
            "surfaces": surfaces,
        }
        text = json.dumps(info, indent=2, allow_nan=False) + "\n"
        (Path(tmp) / "dataset.json").write_text(text, encoding="utf-8")
    progress.done()
    return info
