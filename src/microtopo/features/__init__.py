"""Block-wise features on 2D representations of a scan (texture classification).

The paper treats the classification of engraved and natural rock as texture
classification on a 2D representation, block by block. :func:`representation` builds the
representations of an extraction -- ``color``, ``depth``, ``dgm`` (depth gradient),
``etm`` (the enhanced topography maps Ev and Ep; ``etm_valleys``, ``etm_peaks`` alone) and
``topography`` -- all on the same grid; :func:`block_features` cuts one into square blocks
and describes every block with LBP, SIFT, HOG, GLCM, the paper's GHS and SF, or the
ISO 25178 height parameters (``areal``), returning a :class:`BlockFeatures` (X, labels,
centres, groups, valid_fraction, ...). :func:`value_ranges` fixes the histogram range of a
whole data set once; :func:`stack_block_features` joins the blocks of several surfaces.
The ``3d`` representation (:func:`cloud_representation`) is the scan's points on the same
grid: the same blocks described by the dense 3D descriptors PFH, FPFH, SHOT and 3DSC
(:mod:`microtopo.descriptors3d`), the paper's other baseline.

**Missing values** are never turned into zeros. Statistics of the values (GHS, GLCM, the
ISO 25178 parameters) use a block's finite pixels only: the histogram is normalised by
their number, a co-occurrence pair with a missing pixel is not counted, the moments are
taken over the finite heights. Image features that need a full block (LBP, HOG, SIFT, SF)
see it with its gaps filled in two steps: a missing pixel with finite 8-neighbours takes
their mean (the scattered empty pixels of irregular sampling, about a fifth of a depth
map at the default resolution: filled so on a plane, SF is off by 0.1 %, by 21 % with the
block mean alone), then what is still missing (holes)
takes the mean of the block's finite values. LBP codes are counted only at pixels that
have a value; SIFT smooths with a hole-aware (normalised) Gaussian first. Blocks with too
little data are skipped before any of this (see :mod:`microtopo.features.blocks` for the
block grid, the labels and the default block size).

Examples
--------
>>> import numpy as np
>>> import microtopo
>>> from microtopo.features import block_features
>>> g = np.mgrid[0:100, 0:100].reshape(2, -1).T * 0.1
>>> maps = microtopo.extract(np.c_[g, 0.02 * np.sin(g[:, 0] * 4)], resolution=0.1, sigma=0.6)
>>> bf = block_features(maps, representation="etm", feature="lbp", block=2.5)
>>> bf.X.shape, bool(np.allclose(bf.X[:, :10].sum(axis=1), 1.0))
((16, 20), True)
"""

from ._areal import AREAL_PARAMETERS, Areal, height_parameters
from ._base import Feature
from ._cloud import (
    CLOUD_REPRESENTATION,
    FPFH,
    PFH,
    SHOT,
    CloudRepresentation,
    Descriptor3D,
    ShapeContext3D,
    cloud_representation,
)
from ._gradient import HOG, SIFT
from ._spectral import GHS, SF
from ._texture import GLCM, GLCM_PROPERTIES, LBP
from .blocks import (
    DEFAULT_BLOCK_MM,
    DEFAULT_MIN_VALID,
    FEATURES,
    MIN_BLOCK_PX,
    BlockFeatures,
    BlockGrid,
    block_features,
    block_grid,
    parse_features,
    stack_block_features,
)
from .representations import (
    MULTISCALE_FACTORS,
    REPRESENTATIONS,
    Representation,
    depth_gradient,
    grey_level,
    read_representation,
    representation,
    value_ranges,
)

__all__ = [
    "AREAL_PARAMETERS",
    "CLOUD_REPRESENTATION",
    "DEFAULT_BLOCK_MM",
    "DEFAULT_MIN_VALID",
    "FEATURES",
    "FPFH",
    "GHS",
    "GLCM",
    "GLCM_PROPERTIES",
    "HOG",
    "LBP",
    "MIN_BLOCK_PX",
    "MULTISCALE_FACTORS",
    "PFH",
    "REPRESENTATIONS",
    "SF",
    "SHOT",
    "SIFT",
    "Areal",
    "BlockFeatures",
    "BlockGrid",
    "CloudRepresentation",
    "Descriptor3D",
    "Feature",
    "Representation",
    "ShapeContext3D",
    "block_features",
    "block_grid",
    "cloud_representation",
    "depth_gradient",
    "grey_level",
    "height_parameters",
    "parse_features",
    "read_representation",
    "representation",
    "stack_block_features",
    "value_ranges",
]
