"""Accelerometer tilt (the seed paper's eqs 21-22): roll and pitch from the gravity direction.

``roll = atan(a_y / a_z)``, ``pitch = -atan(a_x / sqrt(a_y^2 + a_z^2))``; roll
is evaluated with ``atan2`` so it covers the full circle.  Valid only when
the accelerometer reads gravity alone (at rest): in free flight it reads
about 0 g and these angles are noise.
"""

from __future__ import annotations

import numpy as np

from kickflip.dynamics.rotations import euler_to_quat, gravity_tilt
from kickflip.sensing.filters.common import Attitude
from kickflip.sensing.recording import Recording


def accel_tilt(acc_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (radians) of each specific-force sample (N, 3)."""
    return gravity_tilt(acc_g)


def tilt_attitude(rec: Recording, yaw_rad: float = 0.0) -> Attitude:
    """The accelerometer-only estimate of a recording (yaw held at ``yaw_rad``)."""
    roll, pitch = accel_tilt(rec.acc_g)
    q = euler_to_quat(roll, pitch, np.full_like(roll, yaw_rad))
    return Attitude(rec.time_s, q, "tilt")
