"""Parameters of the synthetic rock-art scans, and how ``difficulty`` maps onto them."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..errors import InputError

__all__ = ["ScanParams"]

Range = tuple[float, float]


@dataclass(frozen=True)
class ScanParams:
    """Every realism parameter of :func:`~microtopo.datasets.synthetic_scan`.

    Lengths are in millimetres; a ``(low, high)`` pair is a range a value is drawn from,
    uniformly, per surface or per feature. Densities are counts per 1000 mm² (a 31.6 mm
    square). Build one with :meth:`from_difficulty` and adjust it with
    :func:`dataclasses.replace`.

    Parameters
    ----------
    difficulty : float
        The value of the knob these parameters were derived from (recorded only).
    bend : (float, float)
        Sag of the quadratic bend (dome, trough or saddle) over the patch, mm; capped so that
        the bend's slope stays below ``bend_slope``.
    bend_slope : float
        Largest slope (rise over run) of the bend at the patch edge.
    waves : int
        Number of sinusoidal undulations summed on top of the bend.
    wave_length : (float, float)
        Wavelength of each undulation, mm.
    wave_slope : (float, float)
        Largest slope of each undulation (amplitude = slope * wavelength / 2 pi).
    roughness_rms : float
        RMS of the fractal micro-roughness, mm (tens of micrometres).
    roughness_beta : (float, float)
        Exponent beta of the 1/f**beta power spectrum (beta = 2 + 2H, Hurst exponent H).
    roughness_cutoff : float
        Wavelengths longer than this, mm, are removed from the roughness (they belong to the
        global shape).
    roughness_anisotropy : (float, float)
        Ratio of the roughness' correlation lengths along and across its grain (bedding).
    crack_density, crack_length, crack_width, crack_depth_ratio, crack_branching
        Natural cracks: random-walk fissures with V profile, tapered ends, depth =
        width * ratio (at most 1 mm) and a probability of branching.
    pit_density, pit_radius, pit_depth_ratio, pit_clustering
        Weathering pits and vesicles: irregular bowls, depth = radius * ratio;
        ``pit_clustering`` of them sit in clusters.
    spall_density, spall_radius, spall_depth
        Flake scars (crannies): irregular flat-floored depressions with a steep wall.
    engraving_width : (float, float)
        Width of the engraved strokes, mm.
    engraving_depth : (float, float)
        Depth of fresh strokes, mm.
    technique_weights : (float, float, float)
        Relative frequency of pecking, V incision and U incision.
    peck_coverage : float
        Mean number of impact craters covering a point of a pecked stroke (low = sparse
        pecking with untouched surface between craters).
    peck_crater_radius : (float, float)
        Radius of the impact craters, mm (diameter 0.2–1 mm).
    peck_base : (float, float)
        Depth of the worn bowl under the craters, as a fraction of the stroke depth.
    eroded_fraction : float
        Fraction of the figures that are eroded: shallower by ``eroded_depth_factor`` and
        smoothed by a Gaussian of ``eroded_blur`` mm.
    eroded_depth_factor, eroded_blur : (float, float)
        See ``eroded_fraction``.
    lighter_prob : float
        Probability that a fresh figure is lighter than the rock around it (eroded figures:
        a quarter of that), by a relative ``lighter_amount``.
    lighter_amount : (float, float)
        See ``lighter_prob``.
    spall_lighter_prob : float
        Probability that a natural flake scar is lighter too (fresh rock), a confound.
    lichen_cover : (float, float)
        Fraction of the surface under lichen.
    patina_contrast : float
        Relative amplitude of the smooth albedo variation (patina, staining).
    cavity_darkening : float
        Darkening of depressions (dirt) at 0.5 mm depth and below, engraved or natural.
    light_elevation : (float, float)
        Elevation of the oblique light above the mean surface, degrees.
    ambient : float
        Share of ambient light in the shading.
    colour_noise : float
        Relative per-point colour noise.
    noise : float
        Standard deviation of the scanner noise along the surface normal, mm.
    outlier_fraction : float
        Fraction of the points turned into outliers; they are taken on steep walls (slope
        above ``outlier_slope``) and moved along the viewing direction by ``outlier_offset``.
    outlier_offset : (float, float)
        See ``outlier_fraction``.
    outlier_slope : float
        See ``outlier_fraction``.
    density_variation : float
        Amplitude of the smooth variation of the sampling density (0.25 = about +-25 %).
    jitter : float
        Jitter of the sampling grid, as a fraction of its step (at most 0.5).
    hole_density : float
        Occlusion holes (blank regions) per 1000 mm².
    hole_radius : (float, float)
        Radius of the holes, mm.
    max_tilt : float
        The patch is tilted by up to this angle, degrees, away from +z (then rotated about z
        at random and translated by up to ``max_offset`` mm per axis).
    max_offset : float
        See ``max_tilt``.

    Examples
    --------
    >>> import dataclasses
    >>> p = ScanParams.from_difficulty(0.2)
    >>> round(p.noise, 3), round(p.eroded_fraction, 2)
    (0.008, 0.2)
    >>> dataclasses.replace(p, noise=0.02).noise
    0.02
    """

    difficulty: float = 0.5
    # global shape
    bend: Range = (1.0, 5.0)
    bend_slope: float = 0.2
    waves: int = 4
    wave_length: Range = (8.0, 40.0)
    wave_slope: Range = (0.02, 0.06)
    # fractal roughness
    roughness_rms: float = 0.0325
    roughness_beta: Range = (2.8, 3.6)
    roughness_cutoff: float = 3.0
    roughness_anisotropy: Range = (1.0, 2.0)
    # natural features (label 0)
    crack_density: float = 4.0
    crack_length: Range = (3.0, 30.0)
    crack_width: Range = (0.1, 0.8)
    crack_depth_ratio: Range = (0.5, 2.5)
    crack_branching: float = 0.3
    pit_density: float = 23.0
    pit_radius: Range = (0.15, 1.75)
    pit_depth_ratio: Range = (0.15, 0.6)
    pit_clustering: float = 0.5
    spall_density: float = 0.9
    spall_radius: Range = (1.5, 6.0)
    spall_depth: Range = (0.08, 0.5)
    # engravings (label 1)
    engraving_width: Range = (1.5, 5.0)
    engraving_depth: Range = (0.1, 0.8)
    technique_weights: tuple[float, float, float] = (0.6, 0.25, 0.15)
    peck_coverage: float = 2.25
    peck_crater_radius: Range = (0.1, 0.5)
    peck_base: Range = (0.2, 0.5)
    eroded_fraction: float = 0.35
    eroded_depth_factor: Range = (0.25, 0.6)
    eroded_blur: Range = (0.15, 0.6)
    # appearance
    lighter_prob: float = 0.55
    lighter_amount: Range = (0.05, 0.25)
    spall_lighter_prob: float = 0.35
    lichen_cover: Range = (0.0, 0.25)
    patina_contrast: float = 0.12
    cavity_darkening: float = 0.25
    light_elevation: Range = (25.0, 45.0)
    ambient: float = 0.35
    colour_noise: float = 0.03
    # scanner
    noise: float = 0.0125
    outlier_fraction: float = 0.00175
    outlier_offset: Range = (0.05, 0.6)
    outlier_slope: float = 1.7
    density_variation: float = 0.25
    jitter: float = 0.35
    hole_density: float = 1.0
    hole_radius: Range = (0.4, 2.5)
    max_tilt: float = 35.0
    max_offset: float = 1000.0

    @classmethod
    def from_difficulty(cls, difficulty: float = 0.5) -> ScanParams:
        """Parameters for a difficulty between 0 (easy) and 1 (hard).

        Difficulty raises linearly: the eroded fraction (0.1 -> 0.6), the density and width
        of natural cracks (1 -> 7 per 1000 mm², up to 0.3 -> 1.3 mm wide), of pits (8 -> 38,
        up to 1.0 -> 2.5 mm radius) and of flake scars (0.3 -> 1.5), the roughness (15 -> 50
        µm RMS), the scanner noise (5 -> 20 µm) and the outliers (0.05 -> 0.3 %); and lowers
        the link between colour and engraving (lighter figures 90 -> 20 %, lighter natural
        scars 10 -> 60 %) and the pecking coverage (3 -> 1.5 craters per point).
        """
        d = _check_unit("difficulty", difficulty)
        return cls(
            difficulty=d,
            roughness_rms=0.015 + 0.035 * d,
            crack_density=1.0 + 6.0 * d,
            crack_width=(0.1, 0.3 + 1.0 * d),
            pit_density=8.0 + 30.0 * d,
            pit_radius=(0.15, 1.0 + 1.5 * d),
            spall_density=0.3 + 1.2 * d,
            peck_coverage=3.0 - 1.5 * d,
            eroded_fraction=0.1 + 0.5 * d,
            lighter_prob=0.9 - 0.7 * d,
            spall_lighter_prob=0.1 + 0.5 * d,
            noise=0.005 + 0.015 * d,
            outlier_fraction=0.0005 + 0.0025 * d,
        )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "waves":
                if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 64:
                    raise InputError(
                        f"ScanParams.waves must be an integer in [0, 64], got {value!r}"
                    )
                continue
            if isinstance(value, tuple):
                if not all(_finite_nonneg(x) for x in value):
                    raise InputError(
                        f"ScanParams.{f.name} must hold finite numbers >= 0, got {value!r}"
                    )
                if f.name == "technique_weights":
                    if len(value) != 3 or sum(value) <= 0:
                        raise InputError(
                            "ScanParams.technique_weights must be three weights (pecked, "
                            f"V-incised, U-incised) with a positive sum, got {value!r}"
                        )
                elif len(value) != 2 or value[0] > value[1]:
                    raise InputError(
                        f"ScanParams.{f.name} must be a (low, high) pair with low <= high, "
                        f"got {value!r}"
                    )
            elif not _finite_nonneg(value):
                raise InputError(f"ScanParams.{f.name} must be a finite number >= 0, got {value!r}")
        for name in (
            "difficulty",
            "crack_branching",
            "pit_clustering",
            "eroded_fraction",
            "lighter_prob",
            "spall_lighter_prob",
            "ambient",
            "outlier_fraction",
            "density_variation",
        ):
            _check_unit(f"ScanParams.{name}", getattr(self, name))
        if self.jitter > 0.5:
            raise InputError(f"ScanParams.jitter must be in [0, 0.5], got {self.jitter!r}")
        if self.max_tilt > 60.0:
            raise InputError(
                f"ScanParams.max_tilt must be at most 60 degrees so that +z stays the up side, "
                f"got {self.max_tilt!r}"
            )
        if self.lichen_cover[1] > 0.9:
            raise InputError(
                f"ScanParams.lichen_cover must lie in [0, 0.9], got {self.lichen_cover}"
            )
        positive = (
            "engraving_width",
            "peck_crater_radius",
            "crack_width",
            "pit_radius",
            "spall_radius",
            "hole_radius",
            "wave_length",
            "crack_length",
            "eroded_blur",
        )
        for name in positive:
            if getattr(self, name)[0] <= 0:
                raise InputError(f"ScanParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.roughness_cutoff <= 0:
            raise InputError("ScanParams.roughness_cutoff must be > 0")
        if self.engraving_width[0] < 0.2 or self.engraving_width[1] > 50:
            raise InputError(
                f"ScanParams.engraving_width must lie in [0.2, 50] mm, got {self.engraving_width}"
            )
        if self.roughness_anisotropy[0] < 1.0:
            raise InputError("ScanParams.roughness_anisotropy must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (ranges become lists)."""
        return {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
        }


def _finite_nonneg(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x >= 0


def _check_unit(name: str, value: object) -> float:
    if not (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and 0.0 <= value <= 1.0
    ):
        raise InputError(f"{name} must be a number between 0 and 1, got {value!r}")
    return float(value)
