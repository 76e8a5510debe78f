"""Quaternion and Euler-angle helpers (numpy), conventions of spec section 1.

Quaternions are scalar-first ``(w, x, y, z)`` and rotate body to world:
``v_world = R(q) v_body``.  Euler angles are ZYX: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
All angles in radians unless a name says ``_deg``.  Functions accept arrays
of shape ``(..., 4)`` / ``(..., 3)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def quat_multiply(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a (x) b``."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> Array:
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: ArrayLike) -> Array:
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_from_rotvec(v: ArrayLike) -> Array:
    """Quaternion of the rotation by angle ``|v|`` about axis ``v/|v|`` (exact)."""
    v = np.asarray(v, float)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle, with its limit 1/2 at zero
    k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), k * v], axis=-1)


def quat_to_rotvec(q: ArrayLike) -> Array:
    """Rotation vector of a quaternion (angle in [0, pi])."""
    q = quat_normalize(q)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * q[..., 1:]


def quat_angle(q: ArrayLike) -> Array:
    """Rotation angle of a quaternion in radians, in [0, pi]."""
    return np.linalg.norm(quat_to_rotvec(q), axis=-1)


def quat_to_matrix(q: ArrayLike) -> Array:
    """Body-to-world rotation matrix of a unit quaternion, shape ``(..., 3, 3)``."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def euler_to_quat(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> Array:
    """Quaternion of ``Rz(yaw) Ry(pitch) Rx(roll)`` (radians)."""
    roll, pitch, yaw = (np.asarray(v, float) for v in (roll, pitch, yaw))
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_euler(q: ArrayLike) -> Array:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in radians, each wrapped to (-pi, pi]."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def unwrap_euler(angles: ArrayLike) -> Array:
    """Unwrap roll and yaw along the first axis (time); pitch is left as is."""
    a = np.array(angles, float, copy=True)
    a[..., 0] = np.unwrap(a[..., 0], axis=0)
    a[..., 2] = np.unwrap(a[..., 2], axis=0)
    return a


def quat_to_euler_unwrapped_deg(q: ArrayLike) -> Array:
    """Time series of quaternions -> ZYX Euler angles in degrees, roll and yaw unwrapped."""
    return np.degrees(unwrap_euler(quat_to_euler(q)))


def gravity_tilt(acc: ArrayLike) -> tuple[Array, Array]:
    """Roll and pitch (radians) from a specific-force vector at rest (paper eqs 21-22).

    With the board at rest the accelerometer reads ``R^T (0, 0, +g)``.
    """
    a = np.asarray(acc, float)
    roll = np.arctan2(a[..., 1], a[..., 2])
    pitch = np.arctan2(-a[..., 0], np.hypot(a[..., 1], a[..., 2]))
    return roll, pitch
