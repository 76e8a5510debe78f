"""Gyro-only attitude: quaternion integration with the exact rotation of each interval.

Between samples ``k-1`` and ``k`` the body turns by the rotation vector
``phi = (w_{k-1} + w_k) / 2 dt + (w_{k-1} x w_k) dt^2 / 12`` (trapezoidal rate
plus the coning correction), applied exactly: ``q_k = q_{k-1} (x) exp(phi)``
with ``exp(phi) = (cos(|phi|/2), sin(|phi|/2) phi/|phi|)``, no first-order
approximation.  Same propagation as the default filter, without any correction.
"""

from __future__ import annotations

import numpy as np

from kickflip.dynamics.rotations import quat_from_rotvec, quat_normalize
from kickflip.sensing.filters.common import Attitude, initial_quat
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import RestCalibration, calibrate_rest


def interval_rotations(time_s: np.ndarray, omega_rps: np.ndarray) -> np.ndarray:
    """Rotation vectors of the N-1 intervals (rad), body frame."""
    dt = np.diff(time_s)[:, None]
    w0, w1 = omega_rps[:-1], omega_rps[1:]
    return 0.5 * (w0 + w1) * dt + np.cross(w0, w1) * dt**2 / 12


def integrate_gyro(time_s: np.ndarray, omega_rps: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) from ``q0`` at the first sample, body rates ``omega_rps`` (N, 3) rad/s."""
    dq = quat_from_rotvec(interval_rotations(time_s, omega_rps))
    out = np.empty((len(time_s), 4))
    q = np.asarray(q0, float)
    out[0] = q
    # sequential Hamilton products (cheap: a few scalar operations per sample)
    w, x, y, z = q
    for k, (bw, bx, by, bz) in enumerate(dq, start=1):
        w, x, y, z = (
            w * bw - x * bx - y * by - z * bz,
            w * bx + x * bw + y * bz - z * by,
            w * by - x * bz + y * bw + z * bx,
            w * bz + x * by - y * bx + z * bw,
        )
        out[k] = (w, x, y, z)
    return quat_normalize(out)


def gyro_attitude(rec: Recording, rest: RestCalibration | None = None, yaw_rad: float = 0.0) -> Attitude:
    """Gyro-only estimate: rest bias removed, initial tilt from the rest window."""
    rest = rest or calibrate_rest(rec)
    omega = np.radians(rec.gyro_dps - rest.gyro_bias_dps)
    return Attitude(rec.time_s, integrate_gyro(rec.time_s, omega, initial_quat(rest, yaw_rad)), "gyro")
