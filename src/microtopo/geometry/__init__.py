"""Geometry: support surfaces (plane, cylinder, quadric), their fits, and patches.

A support surface maps a world point to support coordinates ``(u, v, h)`` -- a position on
the unrolled surface and the signed height along its normal -- and back, and reports the
distortion of the unrolling (see :mod:`microtopo.geometry._support`).
"""

from ._cylinder import Cylinder, fit_cylinder
from ._patches import (
    DEFAULT_MAX_NORMAL_SPREAD_DEG,
    DEFAULT_MIN_POINTS,
    MOSAIC_FRAME,
    PatchMosaic,
    mosaic_layout,
    orient_patches,
    patch_planes,
    split_patches,
    sub_cloud,
)
from ._plane import (
    COHERENT_NORMALS,
    centroid_covariance,
    check_degenerate,
    fit_plane,
    horizontal_plane,
    plane_frame,
    resolve_up,
)
from ._quadric import Quadric, distortion_bound, fit_quadric
from ._support import (
    SUPPORTS,
    UNROLLED_FRAME,
    Support,
    is_curved,
    resolve_support,
    support_from_dict,
    unroll,
)

__all__ = [
    "COHERENT_NORMALS",
    "DEFAULT_MAX_NORMAL_SPREAD_DEG",
    "DEFAULT_MIN_POINTS",
    "MOSAIC_FRAME",
    "SUPPORTS",
    "UNROLLED_FRAME",
    "Cylinder",
    "PatchMosaic",
    "Quadric",
    "Support",
    "centroid_covariance",
    "check_degenerate",
    "distortion_bound",
    "fit_cylinder",
    "fit_plane",
    "fit_quadric",
    "horizontal_plane",
    "is_curved",
    "mosaic_layout",
    "orient_patches",
    "patch_planes",
    "plane_frame",
    "resolve_support",
    "resolve_up",
    "split_patches",
    "sub_cloud",
    "support_from_dict",
    "unroll",
]
