"""The tracker kernels' cheaper-to-compile parts give numpy's and numba's numbers exactly.

vision/_compiled.py selects instead of sorting (:func:`_sorted_at`, :func:`_median_of`) and
calls numba's LAPACK dgesv directly (:func:`_solve`), so that a first run compiles less; the
truth here is ``np.sort`` (NaNs last) and numba's own ``np.linalg.solve``, compared to the
last digit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lvs.vision import _compiled


def test_selection_is_the_sorted_value_nans_last():
    rng = np.random.default_rng(5)
    for _ in range(300):
        n = int(rng.integers(1, 40))
        dtype = np.float32 if rng.random() < 0.5 else np.float64
        e = rng.normal(size=n).round(int(rng.integers(0, 3))).astype(dtype)  # ties too
        e[rng.random(n) < rng.uniform(0, 0.5)] = np.nan
        s = np.sort(e)
        for k in range(n):
            got = _compiled._sorted_at(e.copy(), k)
            assert (np.isnan(got) and np.isnan(s[k])) or got == s[k], (e, k)
        a = e.astype(float)
        sa = np.sort(a)
        assert np.array_equal(_compiled._median_of(a), 0.5 * (sa[(n - 1) // 2] + sa[n // 2]), equal_nan=True)


@njit
def _numba_solve(A, B):
    return np.linalg.solve(A, B)


def test_solve_is_numbas_solve_to_the_last_digit():
    rng = np.random.default_rng(6)
    for _ in range(500):
        A = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-4, 4)
        B = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-4, 4)
        assert np.array_equal(_compiled._solve(A, B.T), _numba_solve(A, B.T))


def test_compile_ahead_starts_nothing_once_the_kernels_are_loaded():
    _compiled.warm_up()
    _compiled.compile_ahead()
    assert _compiled._ahead is None
    assert all(_compiled._cached(n) for n in _compiled.AHEAD)
