"""Surface metrology: the ISO 16610-61 Gaussian as a cutoff wavelength, ISO 25178-2 areal
parameters of the scale-limited surface.

The extraction's Gaussian D^ is the L-filter of ISO 16610-61 with
``sigma = 0.18739 lambda_c`` (:func:`sigma_from_cutoff`); the S-L surface is
``-topography`` (heights upward; ``TopographyMaps.sl_surface``), and
:func:`areal_parameters` (``TopographyMaps.parameters()``, ``microtopo parameters``)
computes its height, hybrid and spatial parameters. See ``docs/metrology.md``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._iso import CUTOFF_DEFINITION, SIGMA_PER_CUTOFF, cutoff_from_sigma, sigma_from_cutoff

#: Imported on first use: the parameters need ``microtopo.features`` (0.1-0.4 s to import),
#: which an extraction that only records its cutoff (``_iso``) does not.
_LAZY = {
    "PARAMETERS": "._parameters",
    "areal_parameters": "._parameters",
    "parameter_report": "._report",
    "write_parameter_report": "._report",
}

if TYPE_CHECKING:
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


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
