"""What every attitude estimator returns, and the shared preprocessing.

`Attitude` holds the estimate at every sample of a recording: the
body-to-world quaternion (spec section 1) and, from it, unwrapped ZYX Euler
angles in degrees.  `attitude_error_deg` and `inclination_error_deg` are the
accuracy measures of the tests and benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.rotations import (
    euler_to_quat,
    quat_angle,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_to_euler_unwrapped_deg,
)
from kickflip.sensing.rest import RestCalibration


@dataclass(frozen=True)
class Attitude:
    """An attitude estimate: ``quat`` (N, 4) body to world at ``time_s`` (N,), s.

    ``gyro_bias_dps`` (N, 3) the bias estimate if the filter has one; ``accel_used``
    (N,) True where the accelerometer corrected the estimate; ``filter`` its name.
    ``euler_deg`` gives unwrapped ZYX angles (roll, pitch, yaw), degrees.
    """

    time_s: np.ndarray
    quat: np.ndarray
    filter: str
    gyro_bias_dps: np.ndarray | None = None
    accel_used: np.ndarray | None = None
    euler_override_deg: np.ndarray | None = None

    @property
    def euler_deg(self) -> np.ndarray:
        """ZYX roll, pitch, yaw in degrees, roll and yaw unwrapped (N, 3).

        Filters that work in Euler angles (the paper's) report their own angles."""
        if self.euler_override_deg is not None:
            return self.euler_override_deg
        return quat_to_euler_unwrapped_deg(self.quat)


def initial_quat(rest: RestCalibration, yaw_rad: float = 0.0) -> np.ndarray:
    """Attitude at the start: roll and pitch from gravity at rest, the given yaw."""
    return euler_to_quat(rest.roll_rad, rest.pitch_rad, yaw_rad)


def attitude_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Rotation angle between estimate and truth (both body to world), degrees."""
    return np.degrees(quat_angle(quat_multiply(quat_conjugate(q_true), quat_normalize(q_est))))


def inclination_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """The BROAD metric: inclination part of ``q_est (x) q_true^-1`` (heading ignored), degrees.

    For the world-frame error quaternion ``(w, x, y, z)`` with z vertical the
    inclination angle is ``2 acos(sqrt(w^2 + z^2))``.
    """
    e = quat_multiply(quat_normalize(q_est), quat_conjugate(quat_normalize(q_true)))
    c = np.sqrt(np.clip(e[..., 0] ** 2 + e[..., 3] ** 2, 0.0, 1.0))
    return np.degrees(2 * np.arccos(c))


def rms(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")
