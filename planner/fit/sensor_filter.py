"""The logger's low-pass filter, applied to the model's rates exactly (street fit).

A MEMS gyro's digital low-pass filter delays and smooths the rates it logs.  ``[sensor] delay_ms``
states its group delay; the street fit takes the filter as second order with Butterworth damping
(``zeta = 1/sqrt(2)``), whose low-frequency group delay is ``sqrt(2) / omega_c``: so
``omega_c = sqrt(2) / delay``.  Over a flick of 20-50 ms the readings differ from the delayed
motion by far more than the gyro noise when the cut-off is low (a pure delay agrees with the filter
to second order in frequency only).

Each axis's filter state ``z = (y, y')`` follows ``z' = A z + B u`` with the board's body rate ``u``
as input.  Over one step of the model's grid the input is the cubic Hermite interpolant of the
rates and their derivatives at the step's ends (both from the model), for which the update is
exact: ``z1 = Phi z0 + Gamma [u0, u0', u1, u1']`` (`step_matrices`, from matrix exponentials).  It
is linear, so the parameter sensitivities go through the same recurrence (`run`).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

#: the filter's damping ratio (second-order Butterworth)
ZETA = 1.0 / np.sqrt(2.0)


def cutoff_rps(delay_s: float) -> float:
    """The cut-off ``omega_c`` (rad/s) of the filter whose low-frequency group delay is ``delay_s``."""
    return 2.0 * ZETA / delay_s


def _state_matrices(omega_c: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[0.0, 1.0], [-(omega_c**2), -2.0 * ZETA * omega_c]])
    b = np.array([0.0, omega_c**2])
    return a, b


def step_matrices(omega_c: float, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Phi`` (N, 2, 2) and ``Gamma`` (N, 2, 4) of the exact update over steps of lengths ``h``
    (N,), the input a cubic Hermite interpolant of ``(u0, u0', u1, u1')``."""
    a, b = _state_matrices(omega_c)
    h = np.asarray(h, float)
    phis, gammas = np.empty((len(h), 2, 2)), np.empty((len(h), 2, 4))
    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for k, hk in enumerate(h):
        key = round(float(hk), 12)
        if key not in cache:
            cache[key] = _one_step(a, b, float(hk))
        phis[k], gammas[k] = cache[key]
    return phis, gammas


def _one_step(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    # the input as a cubic in tau, u = sum_k c_k tau^k / k!: an augmented state (z, m_0..m_3) with
    # m_k = tau^k / k! (m_k' = m_(k-1)) and z' = A z + B sum_k c_k m_k
    mono = np.empty((2, 4))
    for k in range(4):
        m = np.zeros((6, 6))
        m[:2, :2] = a
        m[:2, 2 + k] = b
        for j in range(1, 4):
            m[2 + j, 1 + j] = 1.0
        e = expm(m * h)
        mono[:, k] = e[:2, 2]  # m_0 starts at 1, the others at 0
        phi = e[:2, :2]
    # Hermite inputs (u0, u0', u1, u1') to the coefficients c_k of tau^k / k!
    to_mono = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [-6.0 / h**2, -4.0 / h, 6.0 / h**2, -2.0 / h],
            [12.0 / h**3, 6.0 / h**2, -12.0 / h**3, 6.0 / h**2],
        ]
    )
    return phi, mono @ to_mono


def run(phis: np.ndarray, gammas: np.ndarray, z0: np.ndarray, u: np.ndarray, du: np.ndarray) -> np.ndarray:
    """The filter's output at every node: ``z0`` (2, C) the initial state (value and sensitivity
    columns, each axis its own columns), ``u``/``du`` (N + 1, C) the input and its time derivative
    at the nodes; returns ``y`` (N + 1, C)."""
    n = len(phis)
    out = np.empty((n + 1, z0.shape[1]))
    z = z0.copy()
    out[0] = z[0]
    for k in range(n):
        z = phis[k] @ z + gammas[k] @ np.stack([u[k], du[k], u[k + 1], du[k + 1]])
        out[k + 1] = z[0]
    return out
