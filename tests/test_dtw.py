"""DTW against a reference: dtaidistance when installed, and always a brute-force recursion."""

import functools

import numpy as np
import pytest

from observe.dtw import band_mask, dtw, dtw_distance
from world.errors import ImitateError


def brute_force(x: np.ndarray, y: np.ndarray, band: int | None) -> float:
    """Textbook recursion over (i, j), squared Euclidean local cost, square root at the end."""
    allowed = band_mask(len(x), len(y), band)

    @functools.cache
    def d(i: int, j: int) -> float:
        if i < 0 or j < 0 or not allowed[i, j]:
            return np.inf
        c = float(((x[i] - y[j]) ** 2).sum())
        if i == 0 and j == 0:
            return c
        return c + min(d(i - 1, j - 1), d(i - 1, j), d(i, j - 1))

    return float(np.sqrt(d(len(x) - 1, len(y) - 1)))


def _cases(n_cases: int = 25):
    rng = np.random.default_rng(7)
    for _ in range(n_cases):
        n, m, dims = int(rng.integers(2, 25)), int(rng.integers(2, 25)), int(rng.integers(1, 4))
        band = None if rng.random() < 0.2 else int(rng.integers(0, 6))
        yield rng.normal(size=(n, dims)), rng.normal(size=(m, dims)), band


def test_matches_brute_force_recursion():
    for x, y, band in _cases():
        assert dtw_distance(x, y, band) == pytest.approx(brute_force(x, y, band), rel=1e-12)


def test_matches_dtaidistance_cost_and_path():
    dtaidistance = pytest.importorskip("dtaidistance")
    from dtaidistance import dtw_ndim

    assert dtaidistance is not None
    for x, y, band in _cases():
        window = None if band is None else band + 1
        ref = dtw_ndim.distance(x, y, window=window, use_c=False)
        assert dtw_distance(x, y, band) == pytest.approx(ref, rel=1e-12)
        path = dtw(x, y, band=band, metric="sqeuclidean").path
        assert [tuple(p) for p in path] == dtw_ndim.warping_path(x, y, window=window)


def test_path_is_monotone_and_inside_the_band():
    x = np.sin(np.linspace(0, 6, 40))[:, None]
    y = np.sin(np.linspace(0, 6, 55) + 0.3)[:, None]
    res = dtw(x, y, band=8)
    steps = np.diff(res.path, axis=0)
    assert res.path[0].tolist() == [0, 0] and res.path[-1].tolist() == [39, 54]
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(axis=1) >= 1).all()
    assert band_mask(40, 55, 8)[res.path[:, 0], res.path[:, 1]].all()
    assert res.cost == pytest.approx(res.local_cost[res.path[:, 0], res.path[:, 1]].sum())


def test_a_narrow_band_costs_at_least_as_much_as_a_wide_one():
    x = np.r_[np.zeros(10), np.ones(10)]
    y = np.r_[np.zeros(16), np.ones(4)]
    assert dtw(x, y, band=1).cost > dtw(x, y, band=None).cost == 0.0


def test_bad_input_is_refused():
    with pytest.raises(ImitateError, match="dimensions"):
        dtw(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ImitateError, match="NaN"):
        dtw(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ImitateError, match="band"):
        dtw(np.zeros(3), np.zeros(3), band=-1)
