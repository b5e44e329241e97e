"""Synthetic high-resolution scans of engraved rock, with per-point ground truth.

No public data set pairs high-resolution rock-surface scans with engraving masks, so
microtopo generates realistic labelled ones. :func:`synthetic_scan` makes one surface (the
default, about 1 million points over 70 x 70 mm at 0.07 mm spacing, is what ``microtopo
demo`` uses); :func:`synthetic_dataset` gives the per-surface parameters of a multi-surface
data set and :func:`write_synthetic_dataset` (``microtopo synth``) writes it, by default the
size of the ICIP 2015 paper's data set: 4 surfaces, 12.3 million points, 16.6 % engraved.
Units are millimetres. Labels: 0 natural rock, 1 engraving.

How a surface is built (every number is a field of :class:`ScanParams`):

1. **Global shape** -- a quadratic bend (dome, trough or saddle) sagging by 1-5 mm over the
   patch plus a few sinusoidal undulations 8-40 mm long; slopes stay below about 25°.
2. **Natural micro-structure (label 0)** -- fractal roughness (1/f**beta spectrum, beta
   2.8-3.6, wavelengths below 3 mm, 15-50 µm RMS, anisotropic grain) synthesised by FFT on
   a node grid finer than the point spacing and sampled by bilinear interpolation; natural
   **cracks** (random-walk V fissures 3-30 mm long, 0.1 to ~1.3 mm wide, up to 1 mm deep,
   branching),
   weathering **pits** and vesicle clusters (irregular bowls up to ~2.5 mm radius), and
   **flake scars** (flat-floored crannies with steep walls, 1.5-6 mm radius).
3. **Engravings (label 1)** -- figures built from strokes: humanoids, animals, concentric
   circles, spirals, grids, cup-marks and cup-and-rings, lines, zig-zags, crosses, combs.
   Strokes are 1.5-5 mm wide and 0.1-0.8 mm deep, with hand-drawn wobble and varying width
   and depth; **pecked** (a worn bowl plus overlapping impact craters 0.2-1 mm across) or
   **incised** (V or U grooves). A share of the figures is **eroded**: 0.25-0.6 times as
   deep and smoothed by 0.15-0.6 mm. The label is 1 for points inside a stroke footprint.
   Figures are placed until they hold ``label_fraction`` of the actual points.
4. **Appearance** -- rock colour, smooth patina, lichen patches, dirt darkening every
   hollow, and lighter figures (fresh pecking) only with some probability, as are some
   natural flake scars; times Lambert shading under an oblique light (25-45° elevation).
5. **Scanner** -- a jittered grid warped for a smoothly varying density (about +-25 %; not
   Poisson, so nearest neighbours are regular), a few occlusion holes, noise of 5-20 µm
   along the normal, outliers (0.05-0.3 %) on steep walls moved along the line of sight,
   then a random rigid pose: tilted up to 35° from +z (+z stays the up side), spun about z,
   offset by up to 1000 mm per axis.

What makes each class hard: engravings are not the only depressions (cracks are deeper and
narrower, pits look like small cup-marks, flake scars have steep walls like grooves, and at
high difficulty cracks get as wide as incised lines), eroded figures are shallow and smooth
under roughness and noise, sparse pecking leaves untouched rock inside the stroke, figures
cross natural features, and colour is only weakly tied to the label (lichen ignores it,
dirt darkens any hollow, natural scars can be light too). ``difficulty`` (0..1) scales the
eroded fraction, the density and width of natural features, roughness, noise and outliers,
and weakens the colour cue and the pecking density (:meth:`ScanParams.from_difficulty`).

Everything is deterministic: the seed feeds ``numpy.random.SeedSequence``, one stream per
component (sampling, shape, roughness, natural features, engravings, appearance, scanner,
pose), and the kernels are order-independent, so the same arguments give identical arrays
and byte-identical files.

Examples
--------
>>> from microtopo.datasets import synthetic_scan
>>> cloud = synthetic_scan(seed=0, n_points=20_000, size=(12.0, 12.0), return_masks=True)
>>> cloud.xyz.shape, cloud.rgb.dtype.name, cloud.units
((20000, 3), 'uint8', 'mm')
>>> sorted(cloud.fields)
['natural', 'relief']
"""

from __future__ import annotations

from ._dataset import (
    DEFAULT_SPACING,
    PAPER_LABEL_FRACTION,
    PAPER_N_POINTS,
    PAPER_N_SURFACES,
    PLY_PROPERTIES,
    SurfaceSpec,
    synthetic_dataset,
    write_synthetic_dataset,
)
from ._figures import FIGURE_KINDS
from ._natural import NATURAL_CODES
from ._params import ScanParams
from ._synthetic import kernels_cached, synthetic_scan

__all__ = [
    "DEFAULT_SPACING",
    "FIGURE_KINDS",
    "NATURAL_CODES",
    "PAPER_LABEL_FRACTION",
    "PAPER_N_POINTS",
    "PAPER_N_SURFACES",
    "PLY_PROPERTIES",
    "ScanParams",
    "SurfaceSpec",
    "kernels_cached",
    "synthetic_dataset",
    "synthetic_scan",
    "write_synthetic_dataset",
]
