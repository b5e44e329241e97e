"""The files of an extraction: the output contract of ``microtopo extract`` (see
``DESIGN.md``).

:func:`write_maps` writes a :class:`~microtopo.TopographyMaps` (TIFFs, PNG previews,
``metadata.json``, and on request ``maps.npz``, X3P files, the points with their maps, the
overview figure); :func:`write_multiscale` the multi-band files of a
:class:`~microtopo.topography.MultiScaleMaps`. :class:`OutputOptions` chooses the files,
the TIFF codec and the preview size. The format adapters they use (TIFF, GeoTIFF, X3P,
NPZ, PLY/LAS) are in :mod:`microtopo.io`; the renders in :mod:`microtopo.viz`. This
package sits above both and above :mod:`microtopo.topography`: the result objects'
``save`` methods are thin wrappers of these functions.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> import microtopo
>>> from microtopo.outputs import OutputOptions, write_maps
>>> g = np.mgrid[0:50, 0:50].reshape(2, -1).T * 0.1
>>> maps = microtopo.extract(np.c_[g, 0.01 * np.sin(5 * g[:, 0])], resolution=0.1, sigma=0.5)
>>> out = write_maps(maps, pathlib.Path(tempfile.mkdtemp()) / "maps",
...                  outputs=OutputOptions(maps=("valleys",)))
>>> sorted(p.name for p in out.glob("valleys.*"))
['valleys.png', 'valleys.tif']
"""

from __future__ import annotations

from .maps import (
    OUTPUT_NAMES,
    POINTS_FORMATS,
    TERRAIN_MAPS,
    TIFF_MAPS,
    OutputOptions,
    check_points_format,
    write_maps,
)
from .multiscale import MULTIBAND_MAPS, write_multiscale

__all__ = [
    "MULTIBAND_MAPS",
    "OUTPUT_NAMES",
    "POINTS_FORMATS",
    "TERRAIN_MAPS",
    "TIFF_MAPS",
    "OutputOptions",
    "check_points_format",
    "write_maps",
    "write_multiscale",
]
