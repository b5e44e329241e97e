"""Pass 1 and 2 of an out-of-core extraction: decomposable summaries of point chunks.

Every summary here is built from one chunk and merged with another by an associative
operation, so the same code serves a loop over chunks (streaming), a tree reduction over
partitions (Dask) and, with one chunk, reproduces the in-memory computation.

- :class:`Moments`: count, mean and centred covariance, merged with the parallel-axis
  formula of Chan, Golub and LeVeque (1979); the plane follows from it exactly as
  :func:`microtopo.fit_plane` (``"lstsq"``) computes it from all points.
- :class:`Survey`: the moments plus what ``up``, the resolution estimate and the outputs need
  (sums of normals, a point sample, the first chunk's metadata).
- :func:`uv_bounds`: the extent of the points in the plane frame (pass 2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..raster import uv_bounds
from ..types import Plane, PointCloud

__all__ = [
    "DENSITY_SAMPLE",
    "Moments",
    "Survey",
    "merge_bounds",
    "plane_of",
    "resolution_of",
    "sample_indices",
    "uv_bounds",
]

#: Points in the sample the resolution is estimated from (as ``estimate_spacing`` uses).
DENSITY_SAMPLE = 100_000
#: Clouds up to this size get the whole-cloud nearest-neighbour fallback of the estimate.
_NN_WHOLE = 50_000

Bounds = tuple[float, float, float, float]


@dataclass(frozen=True)
class Moments:
    """Count, mean and (population) covariance of a set of points.

    ``a.merge(b)`` gives the moments of the union (Chan et al.'s pairwise update: the
    covariances are combined about their own means, plus the parallel-axis term
    ``n_a n_b / n * d d^T`` with ``d`` the difference of the means), so no sum of squares
    about a distant origin is ever formed and far-from-origin clouds keep their precision.

    Examples
    --------
    >>> import numpy as np
    >>> xyz = np.random.default_rng(0).normal(1e6, 1.0, (1000, 3))
    >>> m = Moments.of(xyz[:300]).merge(Moments.of(xyz[300:]))
    >>> bool(np.allclose(m.cov, np.cov(xyz.T, bias=True), rtol=1e-9))
    True
    """

    n: int
    mean: NDArray[np.float64]
    cov: NDArray[np.float64]

    @classmethod
    def empty(cls) -> Moments:
        """The moments of no point (the identity of :meth:`merge`)."""
        return cls(0, np.zeros(3), np.zeros((3, 3)))

    @classmethod
    def of(cls, xyz: ArrayLike) -> Moments:
        """Moments of one chunk, computed as :func:`microtopo.fit_plane` does (one pass
        about the mean of a strided sample of the chunk)."""
        from ..geometry import centroid_covariance

        pts = np.ascontiguousarray(xyz, dtype=np.float64)
        n = int(pts.shape[0])
        if n == 0:
            return cls.empty()
        centre, cov = centroid_covariance(pts)
        return cls(n, centre, cov)

    def merge(self, other: Moments) -> Moments:
        """Moments of the union of the two point sets."""
        if other.n == 0:
            return self
        if self.n == 0:
            return other
        n = self.n + other.n
        delta = other.mean - self.mean
        mean = self.mean + delta * (other.n / n)
        cov = (
            self.cov * (self.n / n)
            + other.cov * (other.n / n)
            + np.outer(delta, delta) * (self.n / n) * (other.n / n)
        )
        return Moments(n, mean, cov)


def sample_indices(n: int, seed: int = 0) -> NDArray[np.int64] | None:
    """The indices :func:`~microtopo.estimate_spacing` samples from a cloud of ``n`` points.

    ``None`` when the whole cloud is used (``n <= DENSITY_SAMPLE``). Sorted (the estimate
    does not depend on the order of the sample), with repeats kept.
    """
    if n <= DENSITY_SAMPLE:
        return None
    rng = np.random.default_rng(seed)
    return np.sort(rng.integers(0, n, DENSITY_SAMPLE))


@dataclass(frozen=True)
class Survey:
    """What pass 1 learns from the chunks; :meth:`merge` combines two surveys.

    Attributes
    ----------
    moments : Moments
    normal_sum, normal_length : per-point normals summed, and their lengths summed (for
        the default ``up``, as :func:`~microtopo.geometry.resolve_up` uses them).
    sample : ndarray of shape (k, 3)
        Points for the resolution estimate: with ``n_expected`` known, exactly the points
        :func:`~microtopo.estimate_spacing` samples (:func:`sample_indices`); otherwise the
        ``DENSITY_SAMPLE`` points of smallest seeded random key (a mergeable reservoir).
    sample_keys : ndarray of shape (k,), or None
        The keys of a reservoir sample (None for an index sample).
    first : PointCloud, or None
        The first chunk's first point with its metadata (units, source, CRS, attributes).
    """

    moments: Moments = field(default_factory=Moments.empty)
    normal_sum: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    normal_length: float = 0.0
    has_normals: bool = False
    sample: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 3)))
    sample_keys: NDArray[np.float64] | None = None
    first: PointCloud | None = None
    order: int = 0

    @property
    def n_points(self) -> int:
        """Points seen."""
        return self.moments.n

    @classmethod
    def of(
        cls,
        chunk: PointCloud,
        *,
        start: int,
        n_expected: int | None,
        order: int,
        seed: int = 0,
    ) -> Survey:
        """Survey of one chunk holding points ``start .. start + len(chunk)`` of the input.

        ``order`` (the chunk's position) decides which of two surveys comes first when
        merged and seeds the reservoir keys when ``n_expected`` is unknown.
        """
        n = len(chunk)
        normal_sum = np.zeros(3)
        length = 0.0
        if chunk.normals is not None and n:
            normal_sum = chunk.normals.sum(axis=0)
            length = float(np.linalg.norm(chunk.normals, axis=1).sum())
        keys: NDArray[np.float64] | None = None
        if n_expected is not None:
            idx = sample_indices(n_expected, seed)
            if idx is None:
                sample = chunk.xyz.copy()
            else:
                lo, hi = np.searchsorted(idx, [start, start + n])
                sample = chunk.xyz[idx[lo:hi] - start]
        else:
            rng = np.random.default_rng([seed, order])
            keys = rng.random(n)
            keep = _smallest(keys, DENSITY_SAMPLE)
            keys, sample = keys[keep], chunk.xyz[keep]
        first = chunk.subset(np.arange(min(n, 1))) if n else None
        return cls(
            moments=Moments.of(chunk.xyz),
            normal_sum=normal_sum,
            normal_length=length,
            has_normals=chunk.normals is not None,
            sample=sample,
            sample_keys=keys,
            first=first,
            order=order,
        )

    def merge(self, other: Survey) -> Survey:
        """The survey of both chunks (``self`` and ``other`` in their input order)."""
        a, b = (self, other) if self.order <= other.order else (other, self)
        if a.n_points == 0 and a.first is None:
            return replace(b, order=min(a.order, b.order))
        sample = np.concatenate([a.sample, b.sample])
        keys = None
        if a.sample_keys is not None and b.sample_keys is not None:
            keys = np.concatenate([a.sample_keys, b.sample_keys])
            keep = _smallest(keys, DENSITY_SAMPLE)
            keys, sample = keys[keep], sample[keep]
        return Survey(
            moments=a.moments.merge(b.moments),
            normal_sum=a.normal_sum + b.normal_sum,
            normal_length=a.normal_length + b.normal_length,
            has_normals=a.has_normals or b.has_normals,
            sample=sample,
            sample_keys=keys,
            first=a.first if a.first is not None else b.first,
            order=a.order,
        )

    @property
    def meta(self) -> Mapping[str, Any]:
        """The reader's metadata of the first chunk."""
        return {} if self.first is None else self.first.meta

    @property
    def units(self) -> str | None:
        """Length unit of the coordinates, as the reader found it."""
        return None if self.first is None else self.first.units


def _smallest(keys: NDArray[np.float64], k: int) -> NDArray[np.intp]:
    if keys.size <= k:
        return np.arange(keys.size)
    return np.sort(np.argpartition(keys, k - 1)[:k])


def _up_of(survey: Survey, up: ArrayLike | None) -> NDArray[np.float64]:
    """The ``up`` vector, decided as :func:`~microtopo.geometry.resolve_up` decides it."""
    from ..geometry import COHERENT_NORMALS

    if up is not None:
        vec = np.asarray(up, dtype=float)
        if vec.shape != (3,):
            raise InputError(f"up must be a 3-vector such as (0, 0, 1), got shape {vec.shape}")
    elif survey.meta.get("scanner_position") is not None:
        vec = np.asarray(survey.meta["scanner_position"], float) - survey.moments.mean
    elif (
        survey.has_normals
        and survey.normal_length > 0
        and np.linalg.norm(survey.normal_sum) >= COHERENT_NORMALS * survey.normal_length
    ):
        vec = survey.normal_sum
    else:
        vec = np.array([0.0, 0.0, 1.0])
    with np.errstate(over="ignore", invalid="ignore"):  # refused below, with the reason
        norm = float(np.linalg.norm(vec))
    if not math.isfinite(norm) or norm == 0.0:
        raise InputError(
            "up must be a finite non-zero 3-vector of moderate size, got "
            f"{np.asarray(vec).tolist()}"
        )
    return np.asarray(vec, dtype=np.float64) / norm


def plane_of(survey: Survey, *, up: ArrayLike | None = None, method: str = "lstsq") -> Plane:
    """The least-squares (or ``method="horizontal"``) support plane of the surveyed points
    (as ``fit_plane``)."""
    from ..geometry import check_degenerate, horizontal_plane, plane_frame

    m = survey.moments
    if m.n < 3:
        raise InputError(f"a support plane needs at least 3 points, got {m.n}")
    up_vec = _up_of(survey, up)
    check_degenerate(np.linalg.eigvalsh(m.cov), m.mean, m.n)
    if method == "horizontal":
        plane = horizontal_plane(m.mean, m.cov, up_vec, m.n)
        return replace(plane, rms=float(np.sqrt(max(m.cov[2, 2], 0.0))))
    evals, e1, e2, normal = plane_frame(m.mean, m.cov, up_vec)
    rms = float(np.sqrt(max(evals[0], 0.0)))
    return Plane(m.mean, e1, e2, normal, rms=rms, method="lstsq", n_points=m.n)


def resolution_of(survey: Survey, plane: Plane, method: str = "mean") -> float:
    """The default resolution from the pass-1 sample (the mean point spacing).

    With an index sample (a point count known before reading) this is exactly the value
    :func:`~microtopo.estimate_spacing` gives for the whole cloud.
    """
    from ..raster import mean_spacing, nn_distances

    if method != "mean":
        raise InputError(
            f"resolution={method!r} needs every point of a dozen windows of the cloud, which "
            "the out-of-core extraction does not collect; give the resolution as a length "
            "(microtopo info prints the estimates) or use the default mean spacing"
        )
    n = survey.n_points
    if n < 2:
        raise InputError(f"the spacing needs at least 2 points, got {n}")
    u, v, _ = plane.project(survey.sample)
    spacing = mean_spacing(u, v, n)
    if spacing is not None:
        return spacing
    if n <= _NN_WHOLE and len(survey.sample) == n:
        d = nn_distances(np.c_[u, v], None)
        d = d[d > 0]
        if d.size:
            return float(np.median(d))
    raise InputError(
        "cannot estimate the point spacing from the sample (too few cells inside the data); "
        "give the resolution explicitly"
    )


def merge_bounds(a: Bounds, b: Bounds) -> Bounds:
    """Bounds of the union."""
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))
