"""A zero-phase second-order Butterworth low-pass, in NumPy (no ``scipy.signal``: importing it costs
a fresh command one to three seconds).

`butterworth2` is the bilinear transform of the analogue prototype with the cut-off pre-warped (as
``scipy.signal.butter(2, fc, fs=fs)``); `filtfilt` runs it forwards and backwards over an odd
extension of the signal with the filter's steady state as the initial condition at each end (as
``scipy.signal.sosfiltfilt`` with its defaults: ``padtype="odd"``, ``padlen`` 9 for one section).
One pass is the recurrence ``y_n + a1 y_{n-1} + a2 y_{n-2} = b0 x_n + b1 x_{n-1} + b2 x_{n-2}``,
solved as one banded lower-triangular system (``scipy.linalg.solve_banded``, O(n)).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_banded

#: samples of odd extension at each end (``3 * (2 * sections + 1)``, as ``sosfiltfilt``)
PAD = 9


def butterworth2(fc_hz: float, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Numerator ``b`` (3,) and denominator ``a`` (3,, ``a[0] = 1``) of the digital second-order
    Butterworth low-pass with cut-off ``fc_hz`` at sampling rate ``fs_hz`` (``0 < fc < fs / 2``)."""
    if not 0.0 < fc_hz < 0.5 * fs_hz:
        raise ValueError(f"cut-off {fc_hz} Hz outside (0, {0.5 * fs_hz}) Hz")
    k = math.tan(math.pi * fc_hz / fs_hz)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm])
    return b, a


def _steady_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The transposed direct form's state (2,) after a unit step has settled (``lfilter_zi``)."""
    lhs = np.array([[1.0 + a[1], -1.0], [a[2], 1.0]])
    return np.linalg.solve(lhs, b[1:] - a[1:] * b[0])


def _pass(b: np.ndarray, a: np.ndarray, x: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """One pass of the filter over ``x`` (n, m) from the transposed direct form's state ``z0`` (2, m)."""
    n = len(x)
    rhs = b[0] * x
    rhs[1:] += b[1] * x[:-1]
    rhs[2:] += b[2] * x[:-2]
    rhs[0] += z0[0]
    rhs[1] += z0[1]
    ab = np.zeros((3, n))
    ab[0] = 1.0
    ab[1, :-1] = a[1]
    ab[2, :-2] = a[2]
    return solve_banded((2, 0), ab, rhs)


def filtfilt(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The zero-phase filtering of ``x`` ((n,) or (n, m), along the first axis; ``n > PAD``)."""
    x = np.asarray(x, float)
    flat = x.ndim == 1
    x2 = x[:, None] if flat else x
    if len(x2) <= PAD:
        raise ValueError(f"filtfilt needs more than {PAD} samples, got {len(x2)}")
    ext = np.concatenate([2.0 * x2[:1] - x2[PAD:0:-1], x2, 2.0 * x2[-1:] - x2[-2 : -PAD - 2 : -1]], axis=0)
    zi = _steady_state(b, a)
    y = _pass(b, a, ext, zi[:, None] * ext[:1])
    y = _pass(b, a, y[::-1].copy(), zi[:, None] * y[-1:])[::-1]
    out = y[PAD:-PAD]
    return out[:, 0] if flat else out
