"""Rock-art figures built from strokes: templates, hand-drawn variation, pecking craters.

A template draws a figure in unit coordinates (about one unit across, +y up) as a list of
strokes: a polyline, or a single point with a disc radius (cup-marks, heads). It also gives
the smallest ratio of figure size to stroke width at which its strokes stay apart.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._params import ScanParams

__all__ = ["FIGURE_KINDS", "Figure", "make_figure"]

Stroke = tuple[NDArray[np.float64], float]
Template = Callable[[np.random.Generator], tuple[list[Stroke], float]]

TECHNIQUES = ("pecked", "incised_v", "incised_u")
PROFILE_V, PROFILE_U, PROFILE_BOWL = 0, 1, 2
TWO_PI = 2.0 * math.pi


def _pts(*xy: tuple[float, float]) -> NDArray[np.float64]:
    return np.array(xy, dtype=np.float64)


def _arc(cx: float, cy: float, r: float, a0: float, a1: float) -> NDArray[np.float64]:
    n = max(8, int(abs(a1 - a0) / TWO_PI * 48))
    t = np.linspace(a0, a1, n)
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def _humanoid(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    neck = 0.3
    hip = -0.1 + rng.uniform(-0.05, 0.05)
    strokes: list[Stroke] = [(_pts((0.0, neck), (rng.uniform(-0.03, 0.03), hip)), 0.0)]
    head_r = rng.uniform(0.08, 0.11)
    head_y = neck + head_r + 0.02
    if rng.random() < 0.5:
        strokes.append((_arc(0.0, head_y, head_r, 0.0, TWO_PI), 0.0))
    else:
        strokes.append((_pts((0.0, head_y)), head_r))
    sh = neck - 0.06
    arms = int(rng.integers(3))
    if arms == 0:  # praying figure ("orant"), forearms raised
        arm = _pts((-0.32, sh + 0.22), (-0.3, sh), (0.3, sh), (0.32, sh + 0.22))
    elif arms == 1:
        arm = _pts((-0.28, sh - 0.3), (0.0, sh), (0.28, sh - 0.3))
    else:
        arm = _pts((-0.34, sh - 0.02), (0.34, sh + 0.02))
    strokes.append((arm, 0.0))
    if rng.random() < 0.5:
        legs = _pts((-0.22, -0.5), (0.0, hip), (0.22, -0.5))
    else:
        legs = _pts((-0.26, -0.5), (-0.2, -0.3), (0.0, hip), (0.2, -0.3), (0.26, -0.5))
    strokes.append((legs, 0.0))
    if rng.random() < 0.3:  # weapon or staff in the right hand
        hx, hy = arm[-1]
        strokes.append((_pts((hx - 0.02, hy - 0.12), (hx + 0.06, hy + 0.3)), 0.0))
    return strokes, 9.0


def _animal(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    sag = rng.uniform(-0.03, 0.06)
    back = _pts((-0.42, 0.0), (-0.1, sag), (0.25, 0.02))
    strokes: list[Stroke] = [(back, 0.0)]
    for x in (-0.38, -0.26, 0.12, 0.24):
        y = float(np.interp(x, back[:, 0], back[:, 1]))
        foot = -0.38 + rng.uniform(-0.04, 0.04)
        strokes.append((_pts((x, y), (x + rng.uniform(-0.05, 0.05), foot)), 0.0))
    strokes.append((_pts((0.25, 0.02), (0.36, 0.24), (0.5, 0.18)), 0.0))
    crown = rng.random()
    if crown < 0.45:  # ibex horns sweeping back
        strokes.append((_arc(0.28, 0.26, 0.13, 0.2, 2.4), 0.0))
    elif crown < 0.7:  # deer antlers
        strokes.append((_pts((0.36, 0.24), (0.3, 0.45), (0.2, 0.55)), 0.0))
        strokes.append((_pts((0.31, 0.42), (0.42, 0.5)), 0.0))
        strokes.append((_pts((0.24, 0.52), (0.3, 0.62)), 0.0))
    else:
        strokes.append((_pts((0.36, 0.24), (0.33, 0.35)), 0.0))
    strokes.append((_pts((-0.42, 0.0), (-0.5, -0.12 + rng.uniform(-0.05, 0.05))), 0.0))
    return strokes, 12.0


def _circles(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    n = int(rng.integers(1, 4))
    strokes: list[Stroke] = [
        (_arc(0.0, 0.0, 0.5 * k / n, 0.0, TWO_PI), 0.0) for k in range(1, n + 1)
    ]
    if rng.random() < 0.5:
        strokes.append((_pts((0.0, 0.0)), 0.12 / n))
    return strokes, 4.0 * n + 1.0


def _spiral(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    turns = rng.uniform(1.5, 3.5)
    theta = np.linspace(0.0, TWO_PI * turns, int(48 * turns))
    r = 0.03 + 0.47 * theta / theta[-1]
    sign = 1.0 if rng.random() < 0.5 else -1.0
    return [(np.column_stack([r * np.cos(sign * theta), r * np.sin(theta)]), 0.0)], 4.0 * turns + 1


def _grid(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    nx, ny = int(rng.integers(1, 5)), int(rng.integers(2, 5))
    aspect = rng.uniform(0.7, 1.3)
    w, h = (0.5, 0.5 * aspect) if aspect <= 1 else (0.5 / aspect, 0.5)
    strokes: list[Stroke] = []
    for x in np.linspace(-w, w, nx + 1):
        strokes.append((_pts((x, -h), (x, h)), 0.0))
    for y in np.linspace(-h, h, ny + 1):
        strokes.append((_pts((-w, y), (w, y)), 0.0))
    return strokes, 2.5 * max(nx, ny) + 1.0


def _cupmarks(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    if rng.random() < 0.4:
        return [(_pts((0.0, 0.0)), 0.5)], 1.0
    k = int(rng.integers(3, 8))
    centres: list[tuple[float, float]] = []
    for _ in range(200):
        if len(centres) == k:
            break
        a, rr = rng.uniform(0, TWO_PI), 0.4 * math.sqrt(rng.random())
        c = (rr * math.cos(a), rr * math.sin(a))
        if all(math.hypot(c[0] - q[0], c[1] - q[1]) > 0.3 for q in centres):
            centres.append(c)
    strokes: list[Stroke] = [(_pts(c), rng.uniform(0.1, 0.16)) for c in centres]
    if len(centres) > 1 and rng.random() < 0.3:  # a channel joining two cups
        strokes.append((_pts(centres[0], centres[1]), 0.0))
    return strokes, 8.0


def _cup_and_ring(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    strokes: list[Stroke] = [(_pts((0.0, 0.0)), 0.14)]
    gap = rng.uniform(0.3, 0.8) if rng.random() < 0.4 else 0.0
    strokes.append((_arc(0.0, 0.0, 0.42, gap / 2, TWO_PI - gap / 2), 0.0))
    if rng.random() < 0.5:
        strokes.append((_pts((0.0, 0.0), (0.65, 0.0)), 0.0))
    return strokes, 5.0


def _lines(rng: np.random.Generator) -> tuple[list[Stroke], float]:
    style = int(rng.integers(4))
    if style == 0:  # parallel strokes
        k = int(rng.integers(2, 6))
        ys = (np.arange(k) - (k - 1) / 2) * 0.22
        return [(_pts((-0.5, y), (0.5, y)), 0.0) for y in ys], 9.0
    if style == 1:  # zig-zag
        k = int(rng.integers(3, 7))
        x = np.linspace(-0.5, 0.5, 2 * k + 1)
        y = 0.15 * (np.arange(2 * k + 1) % 2 * 2 - 1)
        return [(np.column_stack([x, y]), 0.0)], 9.0
    if style == 2:  # cross
        return [(_pts((-0.5, 0.0), (0.5, 0.0)), 0.0), (_pts((0.0, -0.5), (0.0, 0.5)), 0.0)], 3.0
    k = int(rng.integers(3, 7))  # comb: a base line with teeth
    xs = np.linspace(-0.5, 0.5, k)
    return [(_pts((-0.5, 0.0), (0.5, 0.0)), 0.0)] + [
        (_pts((x, 0.0), (x, 0.35)), 0.0) for x in xs
    ], 2.5 * (k - 1) + 1.0


TEMPLATES: dict[str, Template] = {
    "humanoid": _humanoid,
    "animal": _animal,
    "circles": _circles,
    "spiral": _spiral,
    "grid": _grid,
    "cupmarks": _cupmarks,
    "cup_and_ring": _cup_and_ring,
    "lines": _lines,
}
FIGURE_KINDS = tuple(TEMPLATES)
"""The figure types, in the order of :data:`FIGURE_WEIGHTS`."""
FIGURE_WEIGHTS = np.array([0.2, 0.18, 0.12, 0.08, 0.1, 0.12, 0.08, 0.12])
UPRIGHT = {"humanoid", "animal"}
_PROFILES = {"pecked": PROFILE_BOWL, "incised_v": PROFILE_V, "incised_u": PROFILE_U}


@dataclass
class Figure:
    """A figure ready to render: stroke vertices in mm (plane frame) and impact craters."""

    kind: str
    technique: str
    xs: NDArray[np.float64]
    ys: NDArray[np.float64]
    hws: NDArray[np.float64]
    deps: NDArray[np.float64]
    starts: NDArray[np.int64]
    profiles: NDArray[np.int64]
    craters: tuple[NDArray[np.float64], ...] | None
    eroded: bool
    depth_factor: float
    blur: float
    meta: dict[str, Any] = field(default_factory=dict)

    def bbox(self, pad: float) -> tuple[float, float, float, float]:
        """``(umin, umax, vmin, vmax)`` of the footprint, grown by ``pad`` plus the blur."""
        m = float(self.hws.max()) + pad + 3.0 * self.blur
        return (
            float(self.xs.min()) - m,
            float(self.xs.max()) + m,
            float(self.ys.min()) - m,
            float(self.ys.max()) + m,
        )


def _estimate_area(strokes: list[Stroke], size: float, width: float) -> float:
    area = 0.0
    for pts, radius in strokes:
        if radius > 0:
            r = max(radius * size, width / 2)
            area += math.pi * r * r
        else:
            area += float(np.hypot(*np.diff(pts, axis=0).T).sum()) * size * width
            area += math.pi * width * width / 8  # the two half caps, minus overlap at joints
    return area


def _smooth_noise(
    rng: np.random.Generator, s: NDArray[np.float64], wavelength: tuple[float, float]
) -> NDArray[np.float64]:
    """Sum of two random sinusoids of the arc length ``s``, within [-1, 1]."""
    lam = rng.uniform(*wavelength, size=2)
    ph = rng.uniform(0, TWO_PI, size=2)
    a = 0.6 * np.sin(TWO_PI * s / lam[0] + ph[0])
    return np.asarray(a + 0.4 * np.sin(TWO_PI * s / lam[1] + ph[1]))


def _resample(
    pts: NDArray[np.float64], step: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
    n = max(math.ceil(cum[-1] / step), 1)
    s = np.linspace(0.0, cum[-1], n + 1)
    return np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])]), s


def make_figure(
    rng: np.random.Generator,
    p: ScanParams,
    *,
    remaining_area: float,
    max_size: float,
    patch: tuple[float, float],
    panel_up: float,
) -> Figure:
    """Draw one figure at a random place, sized to fit ``remaining_area`` mm² if it can."""
    tw = np.asarray(p.technique_weights, dtype=np.float64)
    technique = TECHNIQUES[int(rng.choice(3, p=tw / tw.sum()))]
    w_lo, w_hi = p.engraving_width
    if technique == "pecked":
        width = rng.uniform(w_lo, w_hi)
    else:
        width = rng.uniform(w_lo, w_lo + 0.5 * (w_hi - w_lo))
    kind = FIGURE_KINDS[int(rng.choice(len(FIGURE_KINDS), p=FIGURE_WEIGHTS / FIGURE_WEIGHTS.sum()))]
    strokes, ratio = TEMPLATES[kind](rng)
    size = width * ratio * rng.uniform(1.0, 1.5)
    if size > max_size:
        size = max_size
        width = max(w_lo, min(width, size / ratio))
    if _estimate_area(strokes, size, width) > remaining_area:
        # a filler sized to what is missing: one cup-mark or one short line
        if rng.random() < 0.5:
            kind = "cupmark"
            size = float(np.clip(math.sqrt(4.0 * remaining_area / math.pi), w_lo, max(w_lo, 6.0)))
            strokes = [(_pts((0.0, 0.0)), 0.5)]
        else:
            kind = "line"
            width = rng.uniform(w_lo, min(w_hi, max(w_lo, 2.5)))
            size = max(remaining_area / width - 0.8 * width, 0.5 * width)
            strokes = [(_pts((-0.5, 0.0), (0.5, 0.0)), 0.0)]

    width_m, height_m = patch
    centre = np.array(
        [rng.uniform(-width_m / 2, width_m / 2), rng.uniform(-height_m / 2, height_m / 2)]
    )
    if kind in UPRIGHT:
        angle = panel_up - math.pi / 2 + rng.normal(0.0, 0.35)
        flip = -1.0 if rng.random() < 0.5 else 1.0
    else:
        angle = rng.uniform(0.0, TWO_PI)
        flip = 1.0
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    # a smooth warp of the whole figure: the hand's wobble, joints stay joined
    wk = rng.uniform(0.7, 2.0, size=(2, 2)) * TWO_PI / size * rng.choice([-1.0, 1.0], size=(2, 2))
    wph = rng.uniform(0, TWO_PI, size=2)
    wamp = min(0.02 * size, 0.6) * rng.uniform(0.3, 1.0)

    def place(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        q = (xy * [flip, 1.0]) * size @ rot.T
        q = q + wamp * np.sin(q @ wk.T + wph)
        return np.asarray(q + centre)

    step = min(0.5, 0.25 * width)
    depth = rng.uniform(*p.engraving_depth)
    xs, ys, hws, deps, starts, profiles = [], [], [], [], [0], []
    for pts, radius in strokes:
        if radius > 0:
            xy = place(pts)
            hw = np.array([max(radius * size, width / 2) * rng.uniform(0.9, 1.1)])
            dp = np.array([depth * rng.uniform(0.8, 1.1)])
            profiles.append(PROFILE_BOWL)
        else:
            dense, _ = _resample(pts * size, step)  # resample in mm before placing
            xy = place(dense / size)
            s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
            hw = width / 2 * (1.0 + 0.12 * _smooth_noise(rng, s, (3.0, 12.0)))
            dp = depth * np.clip(1.0 + 0.25 * _smooth_noise(rng, s, (4.0, 15.0)), 0.3, None)
            profiles.append(_PROFILES[technique])
        xs.append(xy[:, 0])
        ys.append(xy[:, 1])
        hws.append(hw)
        deps.append(dp)
        starts.append(starts[-1] + len(hw))
    fx, fy, fh, fd = (np.concatenate(a) for a in (xs, ys, hws, deps))
    start_arr = np.asarray(starts, dtype=np.int64)
    prof_arr = np.asarray(profiles, dtype=np.int64)

    craters = None
    base = 1.0
    if technique == "pecked":
        base = rng.uniform(*p.peck_base)
        craters = _craters(rng, p, fx, fy, fh, fd, start_arr)
    eroded = bool(rng.random() < p.eroded_fraction)
    factor = rng.uniform(*p.eroded_depth_factor) if eroded else 1.0
    blur = rng.uniform(*p.eroded_blur) if eroded else 0.0
    meta = {
        "kind": kind,
        "technique": technique,
        "centre": [float(centre[0]), float(centre[1])],
        "size_mm": float(size),
        "width_mm": float(width),
        "depth_mm": float(depth * factor),
        "rotation_deg": float(math.degrees(angle) % 360.0),
        "eroded": eroded,
        "erosion_blur_mm": float(blur),
    }
    return Figure(
        kind,
        technique,
        fx,
        fy,
        fh,
        fd * base,
        start_arr,
        prof_arr,
        craters,
        eroded,
        factor,
        blur,
        meta,
    )


def _craters(
    rng: np.random.Generator,
    p: ScanParams,
    xs: NDArray[np.float64],
    ys: NDArray[np.float64],
    hws: NDArray[np.float64],
    deps: NDArray[np.float64],
    starts: NDArray[np.int64],
) -> tuple[NDArray[np.float64], ...]:
    """Overlapping impact craters spread over the stroke footprints of a pecked figure."""
    ia, ib = [], []
    for a0, a1 in itertools.pairwise(starts):
        if a1 - a0 == 1:
            ia.append(np.array([a0]))
            ib.append(np.array([a0]))
        else:
            ia.append(np.arange(a0, a1 - 1))
            ib.append(np.arange(a0 + 1, a1))
    a, b = np.concatenate(ia), np.concatenate(ib)
    dx, dy = xs[b] - xs[a], ys[b] - ys[a]
    length = np.hypot(dx, dy)
    disc = a == b
    weight = np.where(disc, math.pi * hws[a] ** 2, length * (hws[a] + hws[b]))
    total = float(weight.sum())
    r_lo, r_hi = p.peck_crater_radius
    mean_r2 = (r_hi**3 - r_lo**3) / (3 * (r_hi - r_lo)) if r_hi > r_lo else r_lo**2
    n = int(rng.poisson(p.peck_coverage * total / (math.pi * mean_r2)))
    pick = rng.choice(len(weight), size=n, p=weight / total)
    t = rng.random(n)
    r = rng.uniform(r_lo, r_hi, size=n)
    hw = hws[a[pick]] + t * (hws[b[pick]] - hws[a[pick]])
    dep = deps[a[pick]] + t * (deps[b[pick]] - deps[a[pick]])
    r = np.minimum(r, 0.6 * hw)
    room = np.maximum(hw - 0.8 * r, 0.0)
    seg_len = np.where(length[pick] > 0, length[pick], 1.0)
    nx_, ny_ = -dy[pick] / seg_len, dx[pick] / seg_len
    off = rng.uniform(-1.0, 1.0, size=n) * room
    ang = rng.uniform(0.0, TWO_PI, size=n)
    rad = np.sqrt(rng.random(n)) * room
    is_disc = disc[pick]
    cx = np.where(is_disc, xs[a[pick]] + rad * np.cos(ang), xs[a[pick]] + t * dx[pick] + off * nx_)
    cy = np.where(is_disc, ys[a[pick]] + rad * np.sin(ang), ys[a[pick]] + t * dy[pick] + off * ny_)
    d = dep * rng.uniform(0.6, 1.0, size=n)
    return cx, cy, r, d
