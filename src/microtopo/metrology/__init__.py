"""Surface metrology: the ISO 16610-61 Gaussian as a cutoff wavelength, ISO 25178-2 areal
parameters of the scale-limited surface.

The extraction's Gaussian D^ is the L-filter of ISO 16610-61 with
``sigma = 0.18739 lambda_c`` (:func:`sigma_from_cutoff`); the S-L surface is
``-topography`` (heights upward; ``TopographyMaps.sl_surface``), and
:func:`areal_parameters` (``TopographyMaps.parameters()``, ``microtopo parameters``)
computes its height, hybrid and spatial parameters. See ``docs/metrology.md``.
"""

from __future__ import annotations

from .._units import CUTOFF_DEFINITION, SIGMA_PER_CUTOFF, cutoff_from_sigma, sigma_from_cutoff
from ._parameters import PARAMETERS, areal_parameters
from ._report import parameter_report, write_parameter_report

__all__ = [
    "CUTOFF_DEFINITION",
    "PARAMETERS",
    "SIGMA_PER_CUTOFF",
    "areal_parameters",
    "cutoff_from_sigma",
    "parameter_report",
    "sigma_from_cutoff",
    "write_parameter_report",
]
