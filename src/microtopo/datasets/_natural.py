"""Natural depressions that are not engravings: cracks, weathering pits, flake scars."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _kernels
from ._fields import NodeGrid
from ._params import ScanParams

__all__ = ["NATURAL_CODES", "blob_shapes", "render_natural"]

NATURAL_CODES = {0: "none", 1: "crack", 2: "pit", 3: "spall"}
"""Codes of the per-point ``natural`` mask returned with ``return_masks=True``."""

_HARMONICS = 6


def blob_shapes(
    rng: np.random.Generator, n: int, roughness: float, harmonics: int = 4
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Outline harmonics ``(amplitudes, phases)`` of shape ``(n, 6)`` for irregular blobs."""
    amps = np.zeros((n, _HARMONICS))
    k = np.arange(1, harmonics + 1)
    amps[:, :harmonics] = rng.normal(0.0, 1.0, size=(n, harmonics)) * roughness / k
    phases = rng.uniform(0.0, 2 * math.pi, size=(n, _HARMONICS))
    return amps, phases


def _crack(
    rng: np.random.Generator,
    start: NDArray[np.float64],
    heading: float,
    length: float,
    half_width: float,
    ratio: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A persistent random walk: vertices, half-widths (tapered ends) and depths."""
    step = 0.25
    n = max(int(length / step), 2)
    turn = rng.normal(0.0, 0.08, size=n)
    kinks = rng.random(n) < 0.02
    turn[kinks] += rng.choice([-0.5, 0.5], size=int(kinks.sum()))
    theta = heading + np.cumsum(turn)
    xy = start + np.cumsum(step * np.column_stack([np.cos(theta), np.sin(theta)]), axis=0)
    xy = np.vstack([start, xy])
    s = np.linspace(0.0, 1.0, len(xy))
    hw = half_width * (0.25 + 0.75 * np.sin(math.pi * s) ** 0.5)
    hw *= 1.0 + 0.2 * np.sin(2 * math.pi * s * rng.uniform(2, 6) + rng.uniform(0, 6.3))
    depth = np.minimum(2.0 * hw * ratio * rng.uniform(0.8, 1.2), 1.0)
    return xy, hw, depth


def render_natural(
    rng: np.random.Generator,
    grid: NodeGrid,
    patch: tuple[float, float],
    p: ScanParams,
) -> tuple[NDArray[np.float32], NDArray[np.uint8], NDArray[np.float32], dict[str, Any]]:
    """Relief (mm below the surface), feature codes and tone of the natural depressions."""
    width, height = patch
    area = width * height
    relief = np.zeros(grid.shape, dtype=np.float32)
    code = np.zeros(grid.shape, dtype=np.uint8)
    tone = np.zeros(grid.shape, dtype=np.float32)
    g = grid.step

    # cracks: V-shaped fissures, some branching
    n_cracks = int(rng.poisson(p.crack_density * area / 1000.0))
    xs, ys, hws, deps, starts = [], [], [], [], [0]
    lmax = 1.5 * max(width, height)
    for _ in range(n_cracks):
        start = np.array([rng.uniform(-0.6, 0.6) * width, rng.uniform(-0.6, 0.6) * height])
        heading = rng.uniform(0.0, 2 * math.pi)
        length = min(rng.uniform(*p.crack_length), lmax)
        hw = rng.uniform(*p.crack_width) / 2
        ratio = rng.uniform(*p.crack_depth_ratio)
        parts = [_crack(rng, start, heading, length, hw, ratio)]
        if rng.random() < p.crack_branching:
            xy0 = parts[0][0]
            j = int(rng.integers(len(xy0) // 4, max(len(xy0) * 3 // 4, len(xy0) // 4 + 1)))
            side = rng.choice([-1.0, 1.0]) * rng.uniform(0.35, 1.0)
            parts.append(
                _crack(rng, xy0[j], heading + side, length * rng.uniform(0.2, 0.5), hw * 0.7, ratio)
            )
        for xy, h, d in parts:
            xs.append(xy[:, 0])
            ys.append(xy[:, 1])
            hws.append(h)
            deps.append(d)
            starts.append(starts[-1] + len(h))
    if n_cracks:
        sd = np.full(grid.shape, 1e3, dtype=np.float32)
        _kernels.render_strokes(
            sd,
            relief,
            grid.u0,
            grid.v0,
            g,
            np.concatenate(xs),
            np.concatenate(ys),
            np.concatenate(hws),
            np.concatenate(deps),
            np.asarray(starts, dtype=np.int64),
            np.zeros(len(starts) - 1, dtype=np.int64),
        )
        code[sd < 0] = 1
        del sd

    # pits: irregular bowls, half of them in clusters (vesicles)
    n_pits = int(rng.poisson(p.pit_density * area / 1000.0))
    n_clustered = round(n_pits * p.pit_clustering)
    n_clusters = max(1, n_clustered // 8)
    cc = np.column_stack(
        [rng.uniform(-0.5, 0.5, n_clusters) * width, rng.uniform(-0.5, 0.5, n_clusters) * height]
    )
    member = rng.integers(0, n_clusters, size=n_clustered)
    spread = rng.uniform(1.0, 3.0, size=n_clusters)[member, None]
    centres = np.vstack(
        [
            cc[member] + rng.normal(0.0, 1.0, size=(n_clustered, 2)) * spread,
            np.column_stack(
                [
                    rng.uniform(-0.5, 0.5, n_pits - n_clustered) * width,
                    rng.uniform(-0.5, 0.5, n_pits - n_clustered) * height,
                ]
            ),
        ]
    )
    lo, hi = p.pit_radius
    radius = np.exp(rng.uniform(math.log(lo), math.log(hi), size=n_pits))
    radius[:n_clustered] *= 0.6  # vesicles are small
    depth = np.minimum(radius * rng.uniform(*p.pit_depth_ratio, size=n_pits), 1.0)
    amps, phases = blob_shapes(rng, n_pits, 0.12)
    pit_args = (
        centres[:, 0].copy(),
        centres[:, 1].copy(),
        radius,
        depth,
        np.full(n_pits, 0.1),
        rng.uniform(0.5, 1.5, size=n_pits),
        amps,
        phases,
        np.zeros(n_pits, dtype=np.int64),
        np.full(n_pits, 2, dtype=np.uint8),
        np.zeros(n_pits),
    )

    # flake scars (spalls): steep-walled flat depressions, sometimes lighter (fresh rock)
    n_spalls = int(rng.poisson(p.spall_density * area / 1000.0))
    s_amps, s_phases = blob_shapes(rng, n_spalls, 0.25, harmonics=6)
    lighter = rng.random(n_spalls) < p.spall_lighter_prob
    spall_args = (
        rng.uniform(-0.5, 0.5, n_spalls) * width,
        rng.uniform(-0.5, 0.5, n_spalls) * height,
        rng.uniform(*p.spall_radius, size=n_spalls),
        rng.uniform(*p.spall_depth, size=n_spalls),
        rng.uniform(0.05, 0.3, size=n_spalls),
        np.ones(n_spalls),
        s_amps,
        s_phases,
        np.ones(n_spalls, dtype=np.int64),
        np.full(n_spalls, 3, dtype=np.uint8),
        np.where(lighter, rng.uniform(0.04, 0.15, size=n_spalls), 0.0),
    )
    for args in (spall_args, pit_args):  # pits drawn last: their code wins where they overlap
        if len(args[0]):
            _kernels.render_blobs(relief, code, tone, grid.u0, grid.v0, g, *args)
    info = {
        "cracks": n_cracks,
        "pits": n_pits,
        "spalls": n_spalls,
        "lighter_spalls": int(lighter.sum()),
    }
    return relief, code, tone, info
