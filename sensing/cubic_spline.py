"""The not-a-knot cubic interpolating spline, in NumPy (no ``scipy.interpolate``: importing it
costs a fresh command about a second).

The same spline as ``scipy.interpolate.CubicSpline(x, y)`` (its default end condition): the second
derivatives at the knots from one banded linear system (``scipy.linalg.solve_banded``, O(n)), the
third derivative continuous at the second and the last-but-one knot.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded


def not_a_knot_spline(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The not-a-knot cubic spline through ``(x, y)`` (``x`` increasing; ``y`` (n,) or (n, m)) at the
    points ``at`` (outside ``[x[0], x[-1]]``: the end pieces extended); linear through fewer than
    four knots."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    at = np.asarray(at, float)
    n = len(x)
    if n < 2:
        raise ValueError("a spline needs two knots or more")
    if n < 4:
        if y.ndim == 1:
            return np.interp(at, x, y)
        return np.stack([np.interp(at, x, y[:, k]) for k in range(y.shape[1])], axis=-1)
    h = np.diff(x)
    slope = np.diff(y, axis=0) / (h if y.ndim == 1 else h[:, None])
    # rows of the system for the second derivatives m: band storage with two diagonals either side
    ab = np.zeros((5, n))
    rhs = np.zeros((n,) + y.shape[1:])
    i = np.arange(1, n - 1)
    ab[3, i - 1] = h[i - 1]  # sub-diagonal (band storage: ab[2 + row - column, column])
    ab[2, i] = 2.0 * (h[i - 1] + h[i])
    ab[1, i + 1] = h[i]  # super-diagonal
    rhs[1:-1] = 6.0 * (slope[1:] - slope[:-1])
    # not-a-knot: h1 m0 - (h0 + h1) m1 + h0 m2 = 0, and the mirror image at the end
    ab[2, 0], ab[1, 1], ab[0, 2] = h[1], -(h[0] + h[1]), h[0]
    ab[4, n - 3], ab[3, n - 2], ab[2, n - 1] = h[-1], -(h[-2] + h[-1]), h[-2]
    m = solve_banded((2, 2), ab, rhs)
    k = np.clip(np.searchsorted(x, at, side="right") - 1, 0, n - 2)
    hk, left, right = h[k], at - x[k], x[k + 1] - at
    if y.ndim > 1:
        hk, left, right = hk[:, None], left[:, None], right[:, None]
    return (
        m[k] * right**3 / (6 * hk)
        + m[k + 1] * left**3 / (6 * hk)
        + (y[k] / hk - m[k] * hk / 6) * right
        + (y[k + 1] / hk - m[k + 1] * hk / 6) * left
    )
