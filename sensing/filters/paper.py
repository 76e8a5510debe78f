"""The seed paper's two attitude filters, implemented faithfully as baselines.

Both work in ZYX Euler angles and integrate the body rates as if they were
Euler-angle rates (paper eqs 23-24: ``roll_{i+1} = roll_i + p dt``, same for
pitch with q and yaw with r), and both trust the accelerometer tilt (eqs
21-22) at every sample:

- `complementary_attitude` (eq 25, alpha = 0.96):
  ``roll = a (roll + p dt) + (1 - a) roll_acc``, the same for pitch,
  ``yaw = yaw + r dt``.
- `kalman_attitude` (section 3.3.3): a Kalman filter (filterpy) on the
  gyroscope and one on the accelerometer angles, fused "once more" by the
  same complementary formula with alpha = 0.96.

Two details the paper leaves open are chosen in the paper's favour: the gyro
bias measured at rest is removed, and the accelerometer roll (``atan2``, in
(-180, 180] deg) is put on the 360-degree branch nearest the current roll, so
blending it with an unwrapped roll of -300 deg is meaningful (the paper
reports -341 deg at landing, which needs the same).  In free flight the
accelerometer reads about 0 g, its angles are noise, and these filters are
pulled towards them: that is the failure the default filter fixes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.rotations import euler_to_quat
from kickflip.sensing.filters.common import Attitude
from kickflip.sensing.filters.tilt import accel_tilt
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import RestCalibration, calibrate_rest

#: the paper's complementary weight on the gyroscope
PAPER_ALPHA = 0.96


def _branch(angle: float, near: float) -> float:
    """``angle`` plus the multiple of 2 pi that brings it nearest ``near``."""
    return angle + 2 * math.pi * round((near - angle) / (2 * math.pi))


def _inputs(
    rec: Recording, rest: RestCalibration | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rest = rest or calibrate_rest(rec)
    rates = np.radians(rec.gyro_dps - rest.gyro_bias_dps)
    roll_acc, pitch_acc = accel_tilt(rec.acc_g)
    dt = np.diff(rec.time_s, prepend=rec.time_s[0])
    return rates, roll_acc, pitch_acc, dt


def _result(rec: Recording, angles: np.ndarray, name: str) -> Attitude:
    q = euler_to_quat(angles[:, 0], angles[:, 1], angles[:, 2])
    return Attitude(rec.time_s, q, name, euler_override_deg=np.degrees(angles))


def complementary_attitude(
    rec: Recording, rest: RestCalibration | None = None, alpha: float = PAPER_ALPHA, yaw_rad: float = 0.0
) -> Attitude:
    """The paper's complementary filter (eq 25)."""
    rates, roll_acc, pitch_acc, dt = _inputs(rec, rest)
    out = np.empty((rec.n, 3))
    roll, pitch, yaw = float(roll_acc[0]), float(pitch_acc[0]), yaw_rad
    for k in range(rec.n):
        p, q, r = rates[k]
        h = dt[k]
        roll = alpha * (roll + p * h) + (1 - alpha) * _branch(float(roll_acc[k]), roll)
        pitch = alpha * (pitch + q * h) + (1 - alpha) * float(pitch_acc[k])
        yaw = yaw + r * h
        out[k] = (roll, pitch, yaw)
    return _result(rec, out, "complementary")


@dataclass(frozen=True)
class PaperKalmanConfig:
    """Noise settings of the paper's Kalman filters (the paper does not give its Q and R).

    Gyro filter (state: rate, random walk): ``rate_q_dps2`` process variance per
    step, (deg/s)^2; measurement variance = the rest noise variance.  Accelerometer
    filter (state: angle, random walk): ``angle_q_deg2`` process variance per step,
    deg^2; ``angle_r_deg2`` measurement variance, deg^2.
    """

    rate_q_dps2: float = 100.0
    angle_q_deg2: float = 1.0
    angle_r_deg2: float = 4.0
    alpha: float = PAPER_ALPHA


def kalman_attitude(
    rec: Recording,
    rest: RestCalibration | None = None,
    config: PaperKalmanConfig | None = None,
    yaw_rad: float = 0.0,
) -> Attitude:
    """The paper's Kalman variant: filtered gyro and filtered accelerometer angles, then eq 25."""
    from filterpy.kalman import KalmanFilter

    cfg = config or PaperKalmanConfig()
    rest = rest or calibrate_rest(rec)
    rates, roll_acc, pitch_acc, dt = _inputs(rec, rest)
    noise_r = np.radians(np.maximum(rest.gyro_noise_dps, 0.05)) ** 2

    def scalar_kf(x0: float, q: float, r: float) -> KalmanFilter:
        kf = KalmanFilter(dim_x=1, dim_z=1)
        kf.x = np.array([[x0]])
        kf.F = np.array([[1.0]])
        kf.H = np.array([[1.0]])
        kf.P = np.array([[r]])
        kf.Q = np.array([[q]])
        kf.R = np.array([[r]])
        return kf

    rate_q = math.radians(math.sqrt(cfg.rate_q_dps2)) ** 2
    gyro_kf = [scalar_kf(0.0, rate_q, float(noise_r[i])) for i in range(3)]
    aq, ar = math.radians(math.sqrt(cfg.angle_q_deg2)) ** 2, math.radians(math.sqrt(cfg.angle_r_deg2)) ** 2
    roll_kf = scalar_kf(float(roll_acc[0]), aq, ar)
    pitch_kf = scalar_kf(float(pitch_acc[0]), aq, ar)

    a = cfg.alpha
    out = np.empty((rec.n, 3))
    roll, pitch, yaw = float(roll_acc[0]), float(pitch_acc[0]), yaw_rad
    for k in range(rec.n):
        w = []
        for i in range(3):
            gyro_kf[i].predict()
            gyro_kf[i].update(rates[k, i])
            w.append(float(gyro_kf[i].x[0, 0]))
        roll_kf.predict()
        roll_kf.update(_branch(float(roll_acc[k]), float(roll_kf.x[0, 0])))
        pitch_kf.predict()
        pitch_kf.update(float(pitch_acc[k]))
        h = dt[k]
        roll = a * (roll + w[0] * h) + (1 - a) * _branch(float(roll_kf.x[0, 0]), roll)
        pitch = a * (pitch + w[1] * h) + (1 - a) * float(pitch_kf.x[0, 0])
        yaw = yaw + w[2] * h
        out[k] = (roll, pitch, yaw)
    return _result(rec, out, "kalman")
