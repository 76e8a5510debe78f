"""Sensor output delay: the attitude at the logged times from estimates that lag them.

A MEMS IMU filters its readings before they are logged: the MPU6050's digital
low-pass filter delays them by 0.98-18.6 ms (datasheet, register 26), so the
sample stamped ``t_k`` shows the board at ``t_k - d``.  Every estimator here
works in the sensor's time (all channels share the delay), so its estimate at
sample ``k`` is the attitude at ``t_k - d``.  `advance_by_delay` turns it to
``t_k``: it applies the body rotation over ``[t_k - d, t_k]``, which the gyro
logged over ``[t_k, t_k + d]``, taken from the samples that follow (the rate
piecewise linear between samples, held after the last one).

Spanning several samples, the rotation is ``G_k^-1 (x) G_j (x) delta``, with
``G`` the gyro-only integration of `sensing.filters.gyro` from the first
sample, ``j`` the last sample at or before ``t_k + d`` and ``delta`` the part
of the next interval: ``(w_j + (w_j+1 - w_j) s / (2 T_j)) s`` with
``s = t_k + d - t_j``.
"""

from __future__ import annotations

import numpy as np

from kickflip.dynamics.rotations import quat_conjugate, quat_from_rotvec, quat_multiply, quat_normalize
from kickflip.sensing.filters.gyro import integrate_gyro


def delay_rotations(time_s: np.ndarray, omega_rps: np.ndarray, delay_s: float) -> np.ndarray:
    """Body-frame rotation (N, 4) quaternions from each sample's time to ``delay_s`` later,
    from the body rates ``omega_rps`` (N, 3, rad/s, bias removed) at ``time_s`` (N,, s)."""
    t = np.asarray(time_s, float)
    w = np.asarray(omega_rps, float)
    n = len(t)
    if delay_s <= 0.0 or n == 0:
        out = np.zeros((n, 4))
        out[:, 0] = 1.0
        return out
    g = integrate_gyro(t, w, np.array([1.0, 0.0, 0.0, 0.0]))
    target = t + delay_s
    j = np.clip(np.searchsorted(t, target, side="right") - 1, 0, n - 1)
    whole = quat_multiply(quat_conjugate(g), g[j])
    s = (target - t[j])[:, None]
    nxt = np.minimum(j + 1, n - 1)
    interval = np.where(nxt > j, t[nxt] - t[j], 1.0)[:, None]
    slope = np.where((nxt > j)[:, None], (w[nxt] - w[j]) / interval, 0.0)
    part = quat_from_rotvec((w[j] + 0.5 * slope * s) * s)
    return quat_normalize(quat_multiply(whole, part))


def advance_by_delay(
    time_s: np.ndarray, omega_rps: np.ndarray, quat: np.ndarray, delay_s: float
) -> np.ndarray:
    """Quaternions (N, 4, body to world) estimated in the sensor's delayed time, turned to the
    logged times: ``q_k (x) rotation over the next delay_s`` (see the module doc)."""
    if delay_s <= 0.0:
        return np.asarray(quat, float)
    return quat_normalize(quat_multiply(np.asarray(quat, float), delay_rotations(time_s, omega_rps, delay_s)))
