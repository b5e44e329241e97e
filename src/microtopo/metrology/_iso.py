"""The ISO 16610-61 areal Gaussian filter as this project's Gaussian: cutoff <-> sigma."""

from __future__ import annotations

import math

from .._units import parse_length

__all__ = ["SIGMA_PER_CUTOFF", "cutoff_from_sigma", "sigma_from_cutoff"]

#: sigma / lambda_c of the ISO 16610-61 Gaussian weighting function
#: s(x) = exp(-pi (x / (alpha lambda_c))^2) / (alpha lambda_c), alpha = sqrt(ln 2 / pi):
#: sigma = alpha lambda_c / sqrt(2 pi) = lambda_c sqrt(ln 2) / (pi sqrt 2) ~ 0.18739 lambda_c,
#: the Gaussian whose transmission is 50 % at the cutoff wavelength.
SIGMA_PER_CUTOFF = math.sqrt(math.log(2.0) / math.pi) / math.sqrt(2.0 * math.pi)

CUTOFF_DEFINITION = (
    "cutoff = lambda_c of the ISO 16610-61 areal Gaussian filter with this sigma: "
    "sigma = lambda_c sqrt(ln 2 / pi) / sqrt(2 pi) = 0.18739 lambda_c (50 % transmission at "
    "wavelength lambda_c)"
)


def sigma_from_cutoff(cutoff: float | str, units: str | None = None) -> float:
    """sigma of the Gaussian (the data's unit) of the ISO cutoff wavelength ``cutoff``.

    ``cutoff`` is a length in the data's unit, or a string with a unit (``"250um"``,
    ``"0.8mm"``), converted to ``units``.

    Examples
    --------
    >>> round(sigma_from_cutoff(0.8), 6), round(sigma_from_cutoff("250um", "mm"), 6)
    (0.149913, 0.046848)
    """
    return SIGMA_PER_CUTOFF * parse_length(cutoff, units, what="cutoff")


def cutoff_from_sigma(sigma: float) -> float:
    """The ISO cutoff wavelength lambda_c of a Gaussian of standard deviation ``sigma``.

    Examples
    --------
    >>> round(cutoff_from_sigma(sigma_from_cutoff(2.5)), 12)
    2.5
    """
    return sigma / SIGMA_PER_CUTOFF
