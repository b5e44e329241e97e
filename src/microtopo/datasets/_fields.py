"""Node grids and random fields (FFT-synthesised 1/f**beta noise) for the generator."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
from numpy.typing import NDArray

__all__ = ["NodeGrid", "fractal_field"]


@dataclass(frozen=True)
class NodeGrid:
    """Nodes ``(iy, ix)`` at plane positions ``(u0 + ix*step, v0 + iy*step)``."""

    u0: float
    v0: float
    step: float
    nx: int
    ny: int

    @classmethod
    def covering(cls, width: float, height: float, step: float, margin: int = 3) -> NodeGrid:
        """A grid over ``[-width/2, width/2] x [-height/2, height/2]`` plus ``margin`` nodes."""
        nx = math.ceil(width / step) + 1 + 2 * margin
        ny = math.ceil(height / step) + 1 + 2 * margin
        return cls(-width / 2 - margin * step, -height / 2 - margin * step, step, nx, ny)

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``."""
        return (self.ny, self.nx)

    def window(
        self, umin: float, umax: float, vmin: float, vmax: float
    ) -> tuple[slice, slice] | None:
        """Index slices ``(rows, cols)`` of the nodes inside a box; None if it misses the grid."""
        ix0 = max(math.floor((umin - self.u0) / self.step), 0)
        ix1 = min(math.ceil((umax - self.u0) / self.step) + 1, self.nx)
        iy0 = max(math.floor((vmin - self.v0) / self.step), 0)
        iy1 = min(math.ceil((vmax - self.v0) / self.step) + 1, self.ny)
        if ix0 >= ix1 or iy0 >= iy1:
            return None
        return slice(iy0, iy1), slice(ix0, ix1)

    def origin_of(self, window: tuple[slice, slice]) -> tuple[float, float]:
        """Plane position of the first node of a window."""
        return (
            self.u0 + int(window[1].start) * self.step,
            self.v0 + int(window[0].start) * self.step,
        )

    def nearest(self, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.int64]:
        """Flat index ``iy * nx + ix`` of the node nearest to each point (clamped)."""
        ix = np.clip(np.rint((u - self.u0) / self.step), 0, self.nx - 1).astype(np.int64)
        iy = np.clip(np.rint((v - self.v0) / self.step), 0, self.ny - 1).astype(np.int64)
        return iy * self.nx + ix


def fractal_field(
    rng: np.random.Generator,
    shape: tuple[int, int],
    step: float,
    *,
    beta: float,
    rms: float,
    cutoff: float | None = None,
    anisotropy: float = 1.0,
    angle: float = 0.0,
) -> NDArray[np.float32]:
    """A Gaussian random field with power spectrum ``1/|k|**beta``, scaled to ``rms``.

    Synthesised in the Fourier domain on a periodic grid of ``shape`` nodes ``step`` apart.
    Wavelengths longer than ``cutoff`` (same unit as ``step``) are suppressed by a Gaussian
    high-pass; ``anisotropy`` > 1 stretches the correlation along the direction ``angle``
    (radians) by that factor.
    """
    ny, nx = shape
    ky = np.fft.fftfreq(ny, d=step)[:, None]
    kx = np.fft.rfftfreq(nx, d=step)[None, :]
    c, s = math.cos(angle), math.sin(angle)
    k_along = (kx * c + ky * s) * anisotropy
    k_across = ky * c - kx * s
    k2 = k_along**2 + k_across**2
    k2[0, 0] = 1.0
    amp = k2 ** (-beta / 4.0)
    amp[0, 0] = 0.0
    if cutoff is not None:
        amp *= -np.expm1(-k2 * cutoff**2)
    del k_along, k_across, k2
    spec = np.empty(amp.shape, dtype=np.complex64)
    spec.real = rng.standard_normal(amp.shape, dtype=np.float32)
    spec.imag = rng.standard_normal(amp.shape, dtype=np.float32)
    spec *= amp.astype(np.float32)
    del amp
    field = scipy.fft.irfft2(spec, s=shape, workers=1)
    del spec
    sd = float(field.std(dtype=np.float64))
    if sd > 0:
        field *= np.float32(rms / sd)
    return np.ascontiguousarray(field, dtype=np.float32)
