"""Rotation helpers of the street-session generator, on SciPy's `Rotation` and plain NumPy.

Nothing here comes from ``kickflip.dynamics``: the street generator's truth must share no code with
the tool it tests.  Quaternions are scalar-last ``(x, y, z, w)``, as SciPy's, and rotate body vectors
into the world frame.  Euler angles are the spec's ZYX: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def euler_to_rot(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> Rotation:
    """Rotations ``Rz(yaw) Ry(pitch) Rx(roll)`` (radians, arrays of one shape)."""
    return Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=-1))


def euler_rates_to_body(
    angles: tuple[np.ndarray, np.ndarray, np.ndarray], rates: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> np.ndarray:
    """Body angular velocity (N, 3) from ZYX Euler angles ``(roll, pitch, yaw)`` and their rates."""
    phi, theta, _ = angles
    dphi, dtheta, dpsi = rates
    sp, cp = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    p = dphi - dpsi * st
    q = dtheta * cp + dpsi * sp * ct
    r = -dtheta * sp + dpsi * cp * ct
    return np.stack([p, q, r], axis=-1)


def body_rates_from_attitude(rot: Rotation, dt_s: float) -> np.ndarray:
    """Body angular velocity (N, 3) of a uniformly sampled attitude, by central differences of the
    relative rotations (one-sided at the ends)."""
    rel = (rot[:-1].inv() * rot[1:]).as_rotvec() / dt_s  # body rate between samples k and k+1
    out = np.empty((len(rot), 3))
    out[1:-1] = 0.5 * (rel[:-1] + rel[1:])
    out[0] = rel[0]
    out[-1] = rel[-1]
    return out


def heading_rad(rot: Rotation) -> np.ndarray:
    """Unwrapped heading of the nose (body x projected on the ground), rad."""
    x_world = rot.apply(np.array([1.0, 0.0, 0.0]))
    return np.unwrap(np.arctan2(x_world[..., 1], x_world[..., 0]))


def quat_derivative(quat: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """d/dt of a scalar-last quaternion rotating body to world, for body rate ``omega``."""
    x, y, z, w = quat
    p, q, r = omega
    return 0.5 * np.array(
        [
            w * p + y * r - z * q,
            w * q + z * p - x * r,
            w * r + x * q - y * p,
            -x * p - y * q - z * r,
        ]
    )


def smoothstep(s: np.ndarray) -> np.ndarray:
    """C1 step from 0 (s <= 0) to 1 (s >= 1): ``3 s^2 - 2 s^3``."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def half_sine(t: np.ndarray, start_s: float, duration_s: float) -> np.ndarray:
    """Unit-peak half-sine pulse on ``[start_s, start_s + duration_s]``, zero outside."""
    s = (np.asarray(t, float) - start_s) / duration_s
    return np.where((s > 0) & (s < 1), np.sin(np.pi * np.clip(s, 0, 1)), 0.0)
