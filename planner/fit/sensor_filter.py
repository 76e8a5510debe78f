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
exact: ``z1 = Phi z0 + Gamma [u0, u0', u1, u1']`` (`step_matrices`, in closed form).  It
is linear, so the parameter sensitivities go through the same recurrence (`run`).
"""

from __future__ import annotations

import numpy as np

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
    (N,), the input a cubic Hermite interpolant of ``(u0, u0', u1, u1')``.

    In the eigenbasis of ``A`` (poles ``lambda = omega_c (-zeta +- i sqrt(1 - zeta^2))``) the
    response to the input ``tau^k / k!`` over a step is
    ``int_0^h exp(lambda (h - tau)) tau^k / k! dtau = (exp(lambda h) - sum_(j <= k) (lambda h)^j / j!)
    / lambda^(k + 1)``."""
    a, b = _state_matrices(omega_c)
    h = np.asarray(h, float)
    lam, v = np.linalg.eig(a)
    vinv = np.linalg.inv(v)
    lh = lam[None, :] * h[:, None]  # (N, 2)
    e = np.exp(lh)
    phi = np.real(np.einsum("ij,nj,jk->nik", v, e, vinv))
    vb = vinv @ b  # (2,)
    mono = np.empty((len(h), 2, 4))
    partial = np.ones_like(lh)
    term = np.ones_like(lh)
    for k in range(4):
        if k:
            term = term * lh / k
            partial = partial + term
        ik = (e - partial) / lam[None, :] ** (k + 1)  # (N, 2)
        mono[:, :, k] = np.real(np.einsum("ij,nj,j->ni", v, ik, vb))
    # Hermite inputs (u0, u0', u1, u1') to the coefficients c_k of tau^k / k!
    to_mono = np.zeros((len(h), 4, 4))
    to_mono[:, 0, 0] = 1.0
    to_mono[:, 1, 1] = 1.0
    to_mono[:, 2] = np.stack([-6.0 / h**2, -4.0 / h, 6.0 / h**2, -2.0 / h], axis=1)
    to_mono[:, 3] = np.stack([12.0 / h**3, 6.0 / h**2, -12.0 / h**3, 6.0 / h**2], axis=1)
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
