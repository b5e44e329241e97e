"""Dense local 3D descriptors: PFH, FPFH, SHOT and 3D Shape Context, as PCL defines them.

The paper compares its maps with these dense descriptors (and finds them weak and
expensive); microtopo implements them from their definitions with PCL 1.13's conventions
so the comparison can be repeated on any scan (checked against real PCL output on
reference fixtures):

================  ======  ===================================================================
:func:`pfh`        125    pair features of every pair in the neighbourhood, 5 x 5 x 5 bins
:func:`fpfh`        33    distance-weighted sum of the neighbours' :func:`spfh` (PCL: no self
                          term; Open3D adds SPFH(p))
:func:`shot`       352    32 volumes of a local reference frame (:func:`shot_lrf`) x 11
                          cosine slots, linearly interpolated, unit L2 norm
:func:`shape_context`  1980  15 radial x 11 elevation x 12 azimuth bins weighted by
                          1 / (density cbrt(volume)); azimuth from a fixed reference axis
================  ======  ===================================================================

Normals come from :func:`estimate_normals` (local PCA, oriented toward ``up``). Radii are
lengths in the cloud's unit; neighbourhoods are the points strictly within the radius.

**How it runs.** :class:`PointSet` holds the points, their k-d tree (scipy's ``cKDTree``,
both cores) and the normals and densities computed so far; :func:`describe` computes one
descriptor at given points, or the mean of it per group of points, in chunks whose
fixed-width neighbour arrays (``query(k, distance_upper_bound)``) and outputs stay below
:data:`CHUNK_ENTRIES` entries; the numba kernels (``_kernels``) run the queries in
parallel. FPFH computes SPFH only for the neighbours of its queries. Per-point
descriptors are never all held: 3DSC for a million points would be 16 GB in float64.

Block features on the ``3d`` representation (:func:`microtopo.features.block_features`,
``microtopo evaluate --methods 3d``) build on :func:`describe`; see
:mod:`microtopo.features` and DESIGN.md ("Dense 3D descriptors").

Examples
--------
>>> import numpy as np
>>> from microtopo import descriptors3d
>>> rng = np.random.default_rng(0)
>>> pts = np.c_[rng.uniform(0, 20, (5000, 2)), rng.normal(0, 0.1, 5000)]
>>> nrm = descriptors3d.estimate_normals(pts, radius=1.0)
>>> h = descriptors3d.fpfh(pts, nrm, radius=1.5, indices=[10, 20])
>>> h.shape, bool(np.allclose(h[:, :11].sum(axis=1), 100.0))
((2, 33), True)
"""

from ._cloud import CHUNK_ENTRIES, PointSet
from ._describe import (
    DESCRIPTORS,
    describe,
    estimate_normals,
    fpfh,
    pfh,
    sc_bin_edges,
    shape_context,
    shot,
    shot_lrf,
    spfh,
)

__all__ = [
    "CHUNK_ENTRIES",
    "DESCRIPTORS",
    "PointSet",
    "describe",
    "estimate_normals",
    "fpfh",
    "pfh",
    "sc_bin_edges",
    "shape_context",
    "shot",
    "shot_lrf",
    "spfh",
]
