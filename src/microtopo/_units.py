"""Length units: the one table of their sizes and the parser of lengths such as ``250um``.

Unit names are first put in their canonical spelling by :func:`normalise_unit`
(``"µm"``, ``"micron"`` -> ``"um"``). The ISO 16610-61 cutoff wavelength of a Gaussian
(:func:`sigma_from_cutoff`) is here too: it is the conversion of one length into another.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

from .errors import InputError

__all__ = [
    "CUTOFF_DEFINITION",
    "METRES_PER_UNIT",
    "SIGMA_PER_CUTOFF",
    "convert_length",
    "cutoff_from_sigma",
    "normalise_unit",
    "parse_length",
    "sigma_from_cutoff",
]

#: Size of each canonical length unit in metres (exact ratios: 0.8 mm is 800 um, not
#: 800.0000000000001).
METRES_PER_UNIT: dict[str, Fraction] = {
    "nm": Fraction(1, 10**9),
    "um": Fraction(1, 10**6),
    "mm": Fraction(1, 1000),
    "cm": Fraction(1, 100),
    "dm": Fraction(1, 10),
    "m": Fraction(1),
    "km": Fraction(1000),
    "in": Fraction(254, 10000),
    "ft": Fraction(3048, 10000),
    "us-ft": Fraction(1200, 3937),
}

_LENGTH_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*)?$")


_UNIT_ALIASES = {
    "nm": "nm",
    "nanometer": "nm",
    "nanometers": "nm",
    "nanometre": "nm",
    "nanometres": "nm",
    "um": "um",
    "µm": "um",
    "μm": "um",
    "micron": "um",
    "microns": "um",
    "micrometer": "um",
    "micrometers": "um",
    "micrometre": "um",
    "micrometres": "um",
    "mm": "mm",
    "millimeter": "mm",
    "millimeters": "mm",
    "millimetre": "mm",
    "millimetres": "mm",
    "cm": "cm",
    "centimeter": "cm",
    "centimeters": "cm",
    "centimetre": "cm",
    "centimetres": "cm",
    "dm": "dm",
    "m": "m",
    "meter": "m",
    "meters": "m",
    "metre": "m",
    "metres": "m",
    "km": "km",
    "in": "in",
    "inch": "in",
    "inches": "in",
    "ft": "ft",
    "foot": "ft",
    "feet": "ft",
    "us-ft": "us-ft",
}


def normalise_unit(text: str) -> str | None:
    """Canonical spelling (``"mm"``, ``"um"``, ``"m"``...) of a unit name, or None if unknown."""
    return _UNIT_ALIASES.get(text.strip().strip("\"'[]()").lower())


def _canonical(unit: str | None) -> str | None:
    if unit is None or not unit.strip():
        return None
    return normalise_unit(unit)


def convert_length(value: float, from_unit: str, to_unit: str) -> float:
    """``value`` given in ``from_unit`` expressed in ``to_unit``.

    Examples
    --------
    >>> convert_length(250.0, "um", "mm")
    0.25
    """
    src, dst = _canonical(from_unit), _canonical(to_unit)
    for given, canon in ((from_unit, src), (to_unit, dst)):
        if canon is None:
            raise InputError(
                f"unknown length unit {given!r}; use one of {', '.join(METRES_PER_UNIT)}"
            )
    assert src is not None and dst is not None
    return float(Fraction(value) * METRES_PER_UNIT[src] / METRES_PER_UNIT[dst])


def parse_length(text: str | float, units: str | None, *, what: str = "length") -> float:
    """A length > 0 (``0.8mm``, ``250 um``, or a plain number) in the data's unit ``units``.

    A plain number is taken in the data's unit. A length with a unit needs the data's unit
    to be known (``--units`` or the file's own), else InputError.

    Examples
    --------
    >>> parse_length("250um", "mm"), parse_length("0.8 mm", "um"), parse_length(2.5, None)
    (0.25, 800.0, 2.5)
    """
    if isinstance(text, int | float):
        value, unit = float(text), None
    else:
        m = _LENGTH_RE.match(text)
        if m is None:
            raise InputError(
                f"{what} must be a length such as 0.8mm, 250um or a number in the data's unit, "
                f"got {text!r}"
            )
        value, unit = float(m.group(1)), (m.group(2) or "").strip() or None
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{what} must be a finite length > 0, got {text!r}")
    if unit is None:
        return value
    if _canonical(unit) is None:
        raise InputError(
            f"{what} {text!r}: unknown unit {unit!r}; use one of {', '.join(METRES_PER_UNIT)}"
        )
    if _canonical(units) is None:
        raise InputError(
            f"{what} {text!r} has a unit but the data's length unit is "
            f"{'unknown' if not units else repr(units)}; give it with --units, or give the "
            f"{what} as a plain number in the data's unit"
        )
    return convert_length(value, unit, str(units))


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
