"""Multi-dimensional dynamic time warping with a Sakoe-Chiba band.

Used to align fluents and state sequences: several demonstrations of one task, and an
execution against its demonstration. The local cost comes from `scipy.spatial.distance.cdist`;
the dynamic programme runs one anti-diagonal at a time (every cell on an anti-diagonal depends
only on the two before it), so each step is one vectorised numpy operation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

from world.errors import ImitateError

METRICS = ("euclidean", "sqeuclidean", "cityblock")


@dataclass(frozen=True)
class DtwResult:
    """`cost` is the accumulated local cost along the best path (for 'sqeuclidean', the
    square root of it is the usual DTW distance); `path` is (L, 2) index pairs (i, j) from
    (0, 0) to (n - 1, m - 1); `accumulated` is the (n, m) matrix, inf outside the band."""

    cost: float
    path: np.ndarray
    local_cost: np.ndarray
    accumulated: np.ndarray


def _as_2d(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] == 0:
        raise ImitateError(
            f"{name} has shape {a.shape}; give a non-empty (length,) or (length, dims) array"
        )
    if not np.isfinite(a).all():
        raise ImitateError(f"{name} holds NaN or inf; fill or drop those samples first")
    return a


def band_mask(n: int, m: int, band: int | None) -> np.ndarray:
    """(n, m) cells allowed by a Sakoe-Chiba band of half-width `band` around the diagonal,
    widened by the length difference so the corner (n-1, m-1) stays reachable
    (dtaidistance's `window` = band + 1)."""
    i = np.arange(n)[:, None]
    j = np.arange(m)[None, :]
    if band is None:
        return np.ones((n, m), dtype=bool)
    lo = i - max(0, n - m) - band
    hi = i + max(0, m - n) + band
    return (j >= lo) & (j <= hi)


def dtw(x: np.ndarray, y: np.ndarray, band: int | None = None,
        metric: str = "euclidean") -> DtwResult:
    """Align sequences x (n, d) and y (m, d); `band` in samples (None: unconstrained)."""
    a, b = _as_2d(x, "x"), _as_2d(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ImitateError(
            f"x has {a.shape[1]} dimensions and y {b.shape[1]}; both need the same features"
        )
    if band is not None and band < 0:
        raise ImitateError(f"band={band!r} must be >= 0 samples (or None for no band)")
    if metric not in METRICS:
        raise ImitateError(f"metric={metric!r} is unknown; choose one of {METRICS}")
    n, m = len(a), len(b)
    local = cdist(a, b, metric=metric)
    allowed = band_mask(n, m, band)
    cost = np.where(allowed, local, np.inf)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for s in range(2, n + m + 1):  # anti-diagonal i + j = s in the padded matrix
        i = np.arange(max(1, s - m), min(n, s - 1) + 1)
        j = s - i
        best = np.minimum(np.minimum(acc[i - 1, j - 1], acc[i - 1, j]), acc[i, j - 1])
        acc[i, j] = cost[i - 1, j - 1] + best
    total = float(acc[n, m])
    if not np.isfinite(total):
        raise ImitateError(f"band={band} leaves no path between lengths {n} and {m}; widen it")
    return DtwResult(cost=total, path=_backtrack(acc), local_cost=local, accumulated=acc[1:, 1:])


def _backtrack(acc: np.ndarray) -> np.ndarray:
    """Best path through the padded accumulated matrix, preferring the diagonal on ties."""
    i, j = acc.shape[0] - 1, acc.shape[1] - 1
    path = [(i - 1, j - 1)]
    while (i, j) != (1, 1):
        steps = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(steps, key=lambda c: acc[c])
        path.append((i - 1, j - 1))
    return np.array(path[::-1], dtype=np.int64)


def dtw_distance(x: np.ndarray, y: np.ndarray, band: int | None = None) -> float:
    """The usual DTW distance: square root of the summed squared Euclidean local costs."""
    return float(np.sqrt(dtw(x, y, band=band, metric="sqeuclidean").cost))
