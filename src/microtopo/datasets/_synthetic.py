"""The synthetic scan generator behind :func:`microtopo.datasets.synthetic_scan`."""

from __future__ import annotations

import math
import numbers
from concurrent.futures import ThreadPoolExecutor
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..errors import InputError
from ..types import PointCloud
from . import _kernels
from ._fields import NodeGrid, fractal_field
from ._figures import make_figure
from ._natural import NATURAL_CODES, blob_shapes, render_natural
from ._params import ScanParams, _check_unit

__all__ = ["synthetic_scan"]

DEFAULT_N_POINTS = 1_000_000
DEFAULT_SIZE = (70.0, 70.0)
DEFAULT_LABEL_FRACTION = 0.166
MIN_POINTS = 100
MAX_POINTS = 50_000_000  # about 160 bytes of memory per point while generating
MIN_SIDE = 2.0
MAX_SIDE = 10_000.0
MAX_SPACING = 1.0
MAX_LABEL_FRACTION = 0.6

# independent random streams, one per component, so that e.g. a different noise level
# leaves the shape, the features and the figures of a surface where they were
_STREAMS = (
    "sampling",
    "shape",
    "roughness",
    "natural",
    "engravings",
    "appearance",
    "scanner",
    "pose",
)

ROCKS = {
    "sandstone": (0.70, 0.56, 0.42),
    "red sandstone": (0.60, 0.38, 0.30),
    "granite": (0.56, 0.55, 0.53),
    "schist": (0.42, 0.45, 0.42),
    "limestone": (0.75, 0.72, 0.64),
}
LICHENS = {
    "grey-green": (0.55, 0.62, 0.48),
    "yellow": (0.78, 0.68, 0.30),
    "orange": (0.80, 0.50, 0.20),
    "white": (0.86, 0.86, 0.82),
    "black": (0.18, 0.18, 0.17),
}
_FAR = np.float32(1e3)


def _as_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise InputError(f"{name} must be an integer, got {value!r}")
    return int(value)


def _as_float(name: str, value: object) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not math.isfinite(float(value))
    ):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def resolve_density(
    n_points: object, size: object, spacing: object
) -> tuple[int, float, float, float]:
    """Validate the density options; returns ``(n_points, width, height, spacing)``.

    ``spacing``, when given, wins over ``n_points``: ``n = round(width * height / spacing**2)``.
    """
    try:
        w_raw, h_raw = cast("tuple[object, object]", size)
    except (TypeError, ValueError):
        raise InputError(f"size must be a (width, height) pair in mm, got {size!r}") from None
    width, height = _as_float("size[0]", w_raw), _as_float("size[1]", h_raw)
    for name, side in (("width", width), ("height", height)):
        if not MIN_SIDE <= side <= MAX_SIDE:
            raise InputError(
                f"patch {name} must be between {MIN_SIDE:g} and {MAX_SIDE:g} mm, got {side:g} mm "
                f"(size={size!r})"
            )
    area = width * height
    if spacing is not None:
        sp = _as_float("spacing", spacing)
        if not sp > 0:
            raise InputError(f"spacing must be > 0 mm, got {sp:g}")
        wanted = area / (sp * sp)
        if wanted > MAX_POINTS:
            raise InputError(
                f"spacing {sp:g} mm over a {width:g} x {height:g} mm patch needs {wanted:.3g} "
                f"points, more than the {MAX_POINTS:,} this generator allows; use a larger "
                "spacing or a smaller size"
            )
        n = round(wanted)
    else:
        n = _as_int("n_points", n_points)
    if n < MIN_POINTS:
        raise InputError(
            f"n_points must be at least {MIN_POINTS}, got {n}"
            + (
                ""
                if spacing is None
                else f" (from spacing {spacing!r} mm over {width:g} x {height:g} mm)"
            )
        )
    if n > MAX_POINTS:
        raise InputError(
            f"n_points must be at most {MAX_POINTS:,}, got {n:,}; generate a data set surface by "
            "surface instead (synthetic_dataset)"
        )
    sp = math.sqrt(area / n)
    if sp > MAX_SPACING:
        raise InputError(
            f"{n:,} points over a {width:g} x {height:g} mm patch give a {sp:.3g} mm spacing; "
            f"engravings 1.5-5 mm wide need at most {MAX_SPACING:g} mm: use at least "
            f"{math.ceil(area / MAX_SPACING**2):,} points or a smaller size"
        )
    return n, width, height, sp


def _positions(
    rng: np.random.Generator, n: int, width: float, height: float, p: ScanParams
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
    """A jittered grid, warped for a smoothly varying density, minus occlusion holes.

    Exactly ``n`` points survive: the grid is made slightly denser than needed and the
    excess is dropped at random.
    """
    area = width * height
    n_holes = int(rng.poisson(p.hole_density * area / 1000.0))
    hole_c = np.column_stack(
        [rng.uniform(-0.5, 0.5, n_holes) * width, rng.uniform(-0.5, 0.5, n_holes) * height]
    )
    hole_r = rng.uniform(*p.hole_radius, size=n_holes)
    hole_amps, hole_ph = blob_shapes(rng, n_holes, 0.15)
    hole_area = float(np.sum(np.pi * hole_r**2 * (1 + 0.5 * (hole_amps**2).sum(1))))
    hole_frac = min(hole_area / area, 0.5)
    # warp: x += sum a sin(pi m xi / W) cos(2 pi k eta / H + phi); zero at the edges
    terms = 3
    m = rng.integers(1, 4, size=(2, terms))
    k = rng.integers(0, 2, size=(2, terms))
    ph = rng.uniform(0, 2 * math.pi, size=(2, terms))
    sides = np.array([[width], [height]])
    amp = (
        p.density_variation
        * rng.uniform(0.5, 1.0, size=(2, terms))
        * rng.choice([-1.0, 1.0], size=(2, terms))
        * sides
        / (math.pi * m * terms)
    )
    want = n / (1.0 - hole_frac) * 1.02 + 64
    for _ in range(8):
        s = math.sqrt(area / want)
        nx, ny = max(round(width / s), 1), max(round(height / s), 1)
        jit = rng.uniform(-p.jitter, p.jitter, size=(2, ny, nx))
        xi = ((np.arange(nx) + 0.5)[None, :] + jit[0]) * (width / nx)
        eta = ((np.arange(ny) + 0.5)[:, None] + jit[1]) * (height / ny)
        xi, eta = xi.ravel(), eta.ravel()
        del jit
        u = xi - width / 2
        v = eta - height / 2
        for t in range(terms):
            u += (
                amp[0, t]
                * np.sin(math.pi * m[0, t] * xi / width)
                * np.cos(2 * math.pi * k[0, t] * eta / height + ph[0, t])
            )
            v += (
                amp[1, t]
                * np.sin(math.pi * m[1, t] * eta / height)
                * np.cos(2 * math.pi * k[1, t] * xi / width + ph[1, t])
            )
        del xi, eta
        if n_holes:
            keep = ~_kernels.in_blobs(
                u, v, hole_c[:, 0].copy(), hole_c[:, 1].copy(), hole_r, hole_amps, hole_ph
            )
            n_grid = len(u)
            u, v = u[keep], v[keep]
            del keep
        else:
            n_grid = len(u)
        if len(u) >= n:
            break
        want *= 1.1
    else:  # pragma: no cover - the holes cover at most half the patch
        raise InputError("could not sample the patch: occlusion holes cover it")
    covered = area * len(u) / n_grid
    excess = len(u) - n
    if excess:
        drop = np.ones(len(u), dtype=bool)
        drop[rng.choice(len(u), size=excess, replace=False)] = False
        u, v = u[drop], v[drop]
    info = {"holes": n_holes, "covered_area": covered, "grid_nodes": n_grid}
    return np.ascontiguousarray(u), np.ascontiguousarray(v), info


def _engrave(
    rng: np.random.Generator,
    grid: NodeGrid,
    counts: NDArray[np.int64],
    n: int,
    target_fraction: float,
    patch: tuple[float, float],
    density: float,
    tone: NDArray[np.float32],
    p: ScanParams,
) -> tuple[NDArray[np.float32], NDArray[np.float32], list[dict[str, Any]]]:
    """Place figures until their footprints hold ``target_fraction`` of the points.

    ``counts`` holds the number of points nearest to each node, so the fraction is met on
    the actual sample (not on the area), without any bias in where points are.
    """
    from scipy.ndimage import gaussian_filter

    sd = np.full(grid.shape, _FAR, dtype=np.float32)
    relief = np.zeros(grid.shape, dtype=np.float32)
    figures: list[dict[str, Any]] = []
    target = round(target_fraction * n)
    if target == 0:
        return sd, relief, figures
    w_lo = p.engraving_width[0]
    smallest = density * math.pi * w_lo * w_lo / 4  # points in the smallest cup-mark
    tol = max(round(0.002 * n), int(0.5 * smallest), 1)
    width, height = patch
    max_size = min(45.0, 0.55 * max(width, height))
    panel_up = rng.uniform(0.0, 2 * math.pi)
    g = grid.step
    placed = 0
    failures = 0
    while target - placed > tol and failures < 300:
        remaining_area = (target - placed) / density
        fig = make_figure(
            rng, p, remaining_area=remaining_area, max_size=max_size, patch=patch, panel_up=panel_up
        )
        win = grid.window(*fig.bbox(3 * g))
        if win is None:
            failures += 1
            continue
        gu, gv = grid.origin_of(win)
        shape = (win[0].stop - win[0].start, win[1].stop - win[1].start)
        sd_l = np.full(shape, _FAR, dtype=np.float32)
        rel_l = np.zeros(shape, dtype=np.float32)
        _kernels.render_strokes(
            sd_l, rel_l, gu, gv, g, fig.xs, fig.ys, fig.hws, fig.deps, fig.starts, fig.profiles
        )
        if fig.craters is not None:
            _kernels.render_craters(rel_l, gu, gv, g, *fig.craters)
        foot = sd_l < 0
        cnt = counts[win]
        inside = int(cnt[foot].sum())
        if inside == 0:
            failures += 1
            continue
        overlap = int(cnt[foot & (sd[win] < 0)].sum())
        new = inside - overlap
        if overlap > 0.1 * inside or placed + new > target + tol:
            failures += 1
            continue
        if fig.eroded:
            rel_l = gaussian_filter(rel_l, fig.blur / g, mode="constant", truncate=3.0)
            rel_l *= np.float32(fig.depth_factor)
        lighter = 0.0
        if rng.random() < p.lighter_prob * (0.25 if fig.eroded else 1.0):
            lighter = rng.uniform(*p.lighter_amount) * (0.5 if fig.eroded else 1.0)
            np.maximum(
                tone[win], np.float32(lighter) * np.clip(-sd_l / 0.3, 0.0, 1.0), out=tone[win]
            )
        np.minimum(sd[win], sd_l, out=sd[win])
        np.maximum(relief[win], rel_l, out=relief[win])
        placed += new
        failures = 0
        fig.meta.update(
            lighter=float(lighter),
            n_points=new,
            craters=0 if fig.craters is None else len(fig.craters[0]),
        )
        figures.append(fig.meta)
    return sd, relief, figures


def _colours(
    rng: np.random.Generator,
    patch: tuple[float, float],
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    gx: NDArray[np.float64],
    gy: NDArray[np.float64],
    relief: NDArray[np.float64],
    tone: NDArray[np.float64],
    p: ScanParams,
) -> tuple[NDArray[np.uint8], dict[str, Any]]:
    """Albedo (rock, patina, lichen, lighter figures, dirty hollows) times oblique shading."""
    width, height = patch
    rock = str(rng.choice(list(ROCKS)))
    lichen = str(rng.choice(list(LICHENS)))
    base = np.asarray(ROCKS[rock]) * rng.uniform(0.92, 1.08, size=3)
    step = max(0.25, math.sqrt(width * height / 250_000.0))
    coarse = NodeGrid.covering(width, height, step)
    fields = [fractal_field(rng, coarse.shape, step, beta=b, rms=1.0) for b in (3.0, 3.5, 4.0)]
    patina, hue, lich = (
        _kernels.sample_bilinear(f, coarse.u0, coarse.v0, step, u, v) for f in fields
    )
    cover = rng.uniform(*p.lichen_cover)
    thr = float(np.quantile(fields[2], 1.0 - cover)) if cover > 0 else np.inf
    del fields
    n = len(u)
    alb = np.empty((n, 3), dtype=np.float32)
    shade_mult = (1.0 + p.patina_contrast * patina) * (1.0 + tone)
    shade_mult *= 1.0 - p.cavity_darkening * np.clip(relief / 0.5, 0.0, 1.0)
    m = np.clip((lich - thr) / 0.3, 0.0, 1.0) if cover > 0 else np.zeros(n)
    speckle = 1.0 + 0.15 * rng.standard_normal(n)
    for c in range(3):
        rock_c = base[c] * (1.0 + 0.04 * hue * (1 - c))
        alb[:, c] = (1.0 - m) * rock_c + m * LICHENS[lichen][c] * speckle
    del patina, hue, lich, speckle
    elev = math.radians(rng.uniform(*p.light_elevation))
    azim = rng.uniform(0.0, 2 * math.pi)
    lx, ly, lz = math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev)
    ndotl = np.maximum((lz - gx * lx - gy * ly) / np.sqrt(1.0 + gx * gx + gy * gy), 0.0)
    ka = p.ambient
    shade = (ka + (1 - ka) * ndotl) / (ka + (1 - ka) * lz)
    shade *= shade_mult * (1.0 + p.colour_noise * rng.standard_normal(n))
    del ndotl, shade_mult
    alb *= shade[:, None].astype(np.float32)
    alb += (0.3 * p.colour_noise * rng.standard_normal((n, 3))).astype(np.float32)
    rgb = np.rint(np.clip(alb, 0.0, 1.0) * 255.0).astype(np.uint8)
    info = {
        "rock": rock,
        "lichen": lichen,
        "lichen_cover": float(cover),
        "light_azimuth_deg": math.degrees(azim),
        "light_elevation_deg": math.degrees(elev),
    }
    return rgb, info


def _pose(
    rng: np.random.Generator, p: ScanParams
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A rotation keeping the patch's normal within ``max_tilt`` of +z, and an offset."""
    spin = rng.uniform(0.0, 2 * math.pi)
    tilt = math.radians(rng.uniform(0.0, p.max_tilt))
    axis_angle = rng.uniform(0.0, 2 * math.pi)
    rz = np.array(
        [
            [math.cos(spin), -math.sin(spin), 0.0],
            [math.sin(spin), math.cos(spin), 0.0],
            [0.0, 0.0, 1.0],
        ]
    )
    k = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    rt = np.eye(3) + math.sin(tilt) * kx + (1 - math.cos(tilt)) * (kx @ kx)
    offset = rng.uniform(-p.max_offset, p.max_offset, size=3)
    return rt @ rz, offset


def _nn_spacing(u: NDArray[np.float64], v: NDArray[np.float64], density: float) -> float:
    """Median nearest-neighbour distance of the points in a central window (~20 000 points)."""
    from scipy.spatial import cKDTree

    half = 0.5 * math.sqrt(20_000 / density)
    every = max(len(u) // 1000, 1)
    cu, cv = float(np.median(u[::every])), float(np.median(v[::every]))
    sel = (np.abs(u - cu) < 1.3 * half) & (np.abs(v - cv) < 1.3 * half)
    pts = np.column_stack([u[sel], v[sel]])
    inner = (np.abs(pts[:, 0] - cu) < half) & (np.abs(pts[:, 1] - cv) < half)
    if inner.sum() < 2:
        return math.nan
    dist, _ = cKDTree(pts).query(pts[inner], k=2)
    return float(np.median(dist[:, 1]))


def kernels_cached() -> bool:
    """Whether the generator's kernels are in the on-disk cache (else the first scan
    compiles them)."""
    from .._jit import is_cached

    return is_cached(_kernels.render_strokes)


def synthetic_scan(
    *,
    seed: int = 0,
    n_points: int = DEFAULT_N_POINTS,
    size: tuple[float, float] = DEFAULT_SIZE,
    spacing: float | None = None,
    difficulty: float = 0.5,
    label_fraction: float = DEFAULT_LABEL_FRACTION,
    params: ScanParams | None = None,
    return_masks: bool = False,
) -> PointCloud:
    """A synthetic high-resolution scan of engraved rock with per-point ground truth.

    The patch, ``size`` mm in its own plane, gets a curved and undulating global shape,
    fractal micro-roughness, natural cracks, pits and flake scars (label 0), and engraved
    figures (label 1) pecked or incised until they hold ``label_fraction`` of the points;
    then colour (albedo and oblique light), scanner sampling, noise, outliers and holes, and a
    random rigid pose. See :mod:`microtopo.datasets` for what each part models.

    Parameters
    ----------
    seed : int
        Seed (>= 0) of all the randomness; the same arguments give identical arrays.
    n_points : int
        Number of points (exactly), 100 to 50 million (generation needs about 160 bytes
        per point). Ignored when ``spacing`` is given.
    size : (float, float)
        Width and height of the patch, mm (each 2 to 10 000).
    spacing : float, optional
        Mean point spacing, mm; when given it wins over ``n_points``, which becomes
        ``round(width * height / spacing**2)``. The spacing must come out at most 1 mm.
    difficulty : float
        From 0 (easy) to 1 (hard); sets the realism parameters through
        :meth:`ScanParams.from_difficulty`. Ignored when ``params`` is given.
    label_fraction : float
        Fraction of the points to put inside engraved strokes (0 to 0.6); the realised
        fraction, in ``meta["label_fraction"]``, is within about 0.2 % of it (within the size
        of one cup-mark on tiny patches).
    params : ScanParams, optional
        Every realism parameter explicitly (wins over ``difficulty``).
    return_masks : bool
        Also return per-point ground truth in ``fields``: ``natural`` (uint8: 0 none,
        1 crack, 2 pit, 3 flake scar) and ``relief`` (float64: designed depth below the
        unfeatured surface, mm, engraved or natural).

    Returns
    -------
    PointCloud
        ``xyz`` (mm), ``rgb`` (uint8), ``labels`` (0 natural rock, 1 engraving),
        ``units="mm"`` and ``meta``: every parameter used, the realised ``label_fraction``,
        ``n_engraved``, ``mean_spacing`` (sqrt of the sampled area per point),
        ``nn_spacing_median``, the pose (``rotation`` whose columns are the patch's e1, e2
        and normal in world coordinates, ``translation``), the figures and feature counts.
        Everything in ``meta`` is JSON-serialisable.

    Raises
    ------
    InputError
        On a bad parameter: no or too many points, a non-positive size or spacing, a spacing
        above 1 mm, ``difficulty`` or ``label_fraction`` out of range.

    Examples
    --------
    >>> from microtopo.datasets import synthetic_scan
    >>> cloud = synthetic_scan(seed=1, n_points=20_000, size=(12.0, 12.0))
    >>> len(cloud), cloud.units, sorted(set(cloud.labels.tolist()))
    (20000, 'mm', [0, 1])
    >>> abs(cloud.meta["label_fraction"] - 0.166) < 0.02
    True
    """
    seed_i = _as_int("seed", seed)
    if seed_i < 0:
        raise InputError(f"seed must be >= 0, got {seed_i}")
    n, width, height, nominal = resolve_density(n_points, size, spacing)
    diff = _check_unit("difficulty", difficulty)
    frac = _as_float("label_fraction", label_fraction)
    if not 0.0 <= frac <= MAX_LABEL_FRACTION:
        raise InputError(f"label_fraction must be between 0 and {MAX_LABEL_FRACTION}, got {frac:g}")
    if params is not None and not isinstance(params, ScanParams):
        raise InputError(f"params must be a ScanParams, got {type(params).__name__}")
    p = params if params is not None else ScanParams.from_difficulty(diff)
    patch = (width, height)
    streams = np.random.SeedSequence(seed_i).spawn(len(_STREAMS))
    rngs = {name: np.random.default_rng(s) for name, s in zip(_STREAMS, streams, strict=True)}
    area = width * height
    step = min(nominal / 1.5, max(0.04, math.sqrt(area / 4e6)))
    grid = NodeGrid.covering(width, height, step)

    # 3 (first, on a thread: its own random stream, FFTs that release the GIL, beside the
    # sampling and the relief): the micro-roughness field on the node grid
    rr = rngs["roughness"]
    beta = rr.uniform(*p.roughness_beta)
    aniso = rr.uniform(*p.roughness_anisotropy)
    grain = rr.uniform(0.0, math.pi)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="microtopo-synth")
    roughness = pool.submit(
        fractal_field,
        rr,
        grid.shape,
        step,
        beta=beta,
        rms=p.roughness_rms,
        cutoff=p.roughness_cutoff,
        anisotropy=aniso,
        angle=grain,
    )
    pool.shutdown(wait=False)

    # 1. where the scanner samples
    u, v, sampling = _positions(rngs["sampling"], n, width, height, p)
    density = n / sampling["covered_area"]
    counts = np.bincount(grid.nearest(u, v), minlength=grid.nx * grid.ny)
    counts = counts.reshape(grid.shape)

    # 2. natural depressions, then engravings, as relief below the surface
    nat_relief, nat_code, tone, natural = render_natural(rngs["natural"], grid, patch, p)
    eng_sd, eng_relief, figures = _engrave(
        rngs["engravings"], grid, counts, n, frac, patch, density, tone, p
    )
    del counts
    relief = np.maximum(nat_relief, eng_relief)
    del nat_relief, eng_relief

    # 3. micro-topography on the node grid: roughness minus relief
    micro = roughness.result()
    micro -= relief
    h, gx, gy = _kernels.sample_with_gradient(micro, grid.u0, grid.v0, step, u, v)
    del micro

    # 4. global shape: a bend and undulations, analytic
    rs = rngs["shape"]
    half_diag2 = (width / 2) ** 2 + (height / 2) ** 2
    sag = min(rs.uniform(*p.bend), p.bend_slope * math.sqrt(half_diag2) / 2)
    k1 = -sag / half_diag2 * rs.uniform(0.5, 1.0)
    k2 = k1 * rs.uniform(-0.6, 1.0)  # dome or trough (same sign) or saddle
    phi = rs.uniform(0.0, math.pi)
    c, s = math.cos(phi), math.sin(phi)
    qa, qb, qc = k1 * c * c + k2 * s * s, 2 * (k1 - k2) * c * s, k1 * s * s + k2 * c * c
    lmax = 1.5 * max(width, height)
    lam = np.minimum(rs.uniform(*p.wave_length, size=p.waves), lmax)
    wdir = rs.uniform(0.0, 2 * math.pi, size=p.waves)
    wamp = rs.uniform(*p.wave_slope, size=p.waves) * lam / (2 * math.pi)
    wph = rs.uniform(0.0, 2 * math.pi, size=p.waves)
    wkx, wky = 2 * math.pi / lam * np.cos(wdir), 2 * math.pi / lam * np.sin(wdir)
    hg, gxg, gyg = _kernels.global_shape(u, v, qa, qb, qc, wkx, wky, wamp, wph)
    h += hg
    gx += gxg
    gy += gyg
    del hg, gxg, gyg

    # 5. ground truth at the points
    labels = (_kernels.sample_bilinear(eng_sd, grid.u0, grid.v0, step, u, v) < 0).astype(np.int32)
    del eng_sd
    node = grid.nearest(u, v)
    relief_pts = _kernels.sample_bilinear(relief, grid.u0, grid.v0, step, u, v)
    del relief
    natural_pts = nat_code.ravel()[node]
    del nat_code
    tone_pts = tone.ravel()[node].astype(np.float64)
    del tone, node

    # 6. colour
    rgb, appearance = _colours(rngs["appearance"], patch, u, v, gx, gy, relief_pts, tone_pts, p)
    del tone_pts
    nn_median = _nn_spacing(u, v, density)

    # 7. scanner noise along the normal, outliers on steep walls
    rn = rngs["scanner"]
    norm = np.sqrt(1.0 + gx * gx + gy * gy)
    eps = rn.normal(0.0, p.noise, size=n) / norm
    u_s = u - eps * gx
    v_s = v - eps * gy
    h += eps
    del eps, u, v
    steep = np.flatnonzero(norm > math.sqrt(1.0 + p.outlier_slope**2))
    del norm, gx, gy
    n_out = min(round(p.outlier_fraction * n), len(steep))
    if n_out:
        idx = np.sort(rn.choice(steep, size=n_out, replace=False))
        h[idx] += rn.uniform(*p.outlier_offset, size=n_out) * rn.choice([-1.0, 1.0], size=n_out)
    del steep

    # 8. pose
    rot, offset = _pose(rngs["pose"], p)
    local = np.column_stack([u_s, v_s, h])
    del u_s, v_s, h
    xyz = local @ rot.T
    del local
    xyz += offset

    n_engraved = int(labels.sum())
    natural_label0 = int(np.count_nonzero((natural_pts > 0) & (labels == 0)))
    meta: dict[str, Any] = {
        "generator": "microtopo.datasets.synthetic_scan",
        "microtopo_version": __version__,
        "units": "mm",
        "seed": seed_i,
        "n_points": n,
        "n_points_requested": None if spacing is not None else n,
        "size": [width, height],
        "spacing_requested": None if spacing is None else float(spacing),
        "spacing": nominal,
        "difficulty": p.difficulty,
        "label_fraction_target": frac,
        "params": p.to_dict(),
        "label_fraction": n_engraved / n,
        "n_engraved": n_engraved,
        "mean_spacing": math.sqrt(sampling["covered_area"] / n),
        "nn_spacing_median": None if math.isnan(nn_median) else nn_median,
        "natural_fraction": natural_label0 / n,
        "grid_step": step,
        "labels": {"0": "natural rock", "1": "engraving"},
        "pose": {
            "rotation": rot.tolist(),
            "translation": offset.tolist(),
            "normal": rot[:, 2].tolist(),
            "tilt_deg": math.degrees(math.acos(min(1.0, float(rot[2, 2])))),
            "meaning": "world = rotation @ (u, v, height) + translation; "
            "columns of rotation: e1, e2, normal",
        },
        "shape": {
            "sag_mm": sag,
            "curvatures": [2 * k1, 2 * k2],
            "waves": [
                {"wavelength_mm": float(a), "amplitude_mm": float(b)}
                for a, b in zip(lam, wamp, strict=True)
            ],
        },
        "roughness": {
            "rms_mm": p.roughness_rms,
            "beta": beta,
            "anisotropy": aniso,
            "grain_deg": math.degrees(grain),
        },
        "natural_features": natural,
        "sampling": {
            "holes": sampling["holes"],
            "covered_area_mm2": sampling["covered_area"],
            "outliers": n_out,
        },
        "appearance": appearance,
        "figures": figures,
    }
    fields: dict[str, NDArray[Any]] = {}
    if return_masks:
        fields = {"natural": natural_pts.astype(np.uint8), "relief": relief_pts}
        meta["masks"] = {
            "natural": {str(k): v for k, v in NATURAL_CODES.items()},
            "relief": "designed depth below the unfeatured surface, mm",
        }
    return PointCloud(xyz, rgb=rgb, labels=labels, fields=fields, units="mm", meta=meta)
