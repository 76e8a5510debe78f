"""Attitude estimators for IMU recordings.

=================  ==========================================================
``ekf-rts``        the default: ``ekf`` followed by a Rauch-Tung-Striebel
                   backward pass (offline smoothing: every sample uses the whole
                   recording, so the tilt seen after a landing also corrects the
                   flight before it)
``ekf``            error-state quaternion EKF with gyro bias, gated
                   accelerometer, lever-arm correction, saturation repair
                   (causal: each sample uses the samples up to it)
``complementary``  the seed paper's complementary filter (eq 25, alpha 0.96)
``kalman``         the seed paper's Kalman variant (filterpy)
``gyro``           gyro-only quaternion integration (exact per-sample rotation)
``tilt``           accelerometer tilt only (paper eqs 21-22)
=================  ==========================================================

`estimate` runs one of them on a recording with its experiment (sensor
position and ranges, initial yaw) and its rest window and events.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dynamics.errors import InputError
from dynamics.experiment import Experiment
from sensing.events import Events, detect_events
from sensing.filters.common import Attitude, attitude_error_deg, inclination_error_deg, rms
from sensing.filters.ekf import EkfConfig, ekf_attitude
from sensing.filters.gyro import gyro_attitude, integrate_gyro
from sensing.filters.paper import complementary_attitude, kalman_attitude
from sensing.filters.tilt import accel_tilt, tilt_attitude
from sensing.recording import Recording
from sensing.rest import RestCalibration, calibrate_rest

#: names accepted by `estimate` (and ``kickflip estimate --filter``)
FILTERS = ("ekf", "complementary", "kalman", "gyro", "tilt", "ekf-rts")
DEFAULT_FILTER = "ekf-rts"

__all__ = [
    "FILTERS",
    "DEFAULT_FILTER",
    "Attitude",
    "EkfConfig",
    "estimate",
    "ekf_attitude",
    "complementary_attitude",
    "kalman_attitude",
    "gyro_attitude",
    "tilt_attitude",
    "integrate_gyro",
    "accel_tilt",
    "attitude_error_deg",
    "inclination_error_deg",
    "rms",
]


def estimate(
    rec: Recording,
    exp: Experiment | None = None,
    filter: str = DEFAULT_FILTER,
    rest: RestCalibration | None = None,
    events: Events | None = None,
    config: EkfConfig | None = None,
) -> Attitude:
    """The attitude at every sample of ``rec`` with the named filter.

    ``exp`` gives the sensor position (lever arm) and range and the initial yaw
    (yaw is not observable from gravity); ``rest`` and ``events`` are detected
    when not given (events: only used by ``ekf`` and ``ekf-rts``).
    """
    if filter not in FILTERS:
        raise InputError(f"unknown filter {filter!r}; choose from {', '.join(FILTERS)}")
    rest = rest or calibrate_rest(rec)
    yaw = float(np.radians(exp.initial.yaw_deg)) if exp is not None else 0.0
    if filter in ("ekf", "ekf-rts"):
        cfg = config or EkfConfig()
        if filter == "ekf-rts":
            cfg = replace(cfg, smoother=True)
        if exp is not None:
            cfg = replace(
                cfg,
                sensor_position_m=exp.sensor.position_m,
                gyro_range_dps=exp.sensor.gyro_range_dps,
                inertia_kgm2=tuple(exp.board.inertia),
            )
        if events is None:
            events = detect_events(rec, rest)
        return ekf_attitude(rec, rest, events, cfg, yaw_rad=yaw)
    if filter == "complementary":
        return complementary_attitude(rec, rest, yaw_rad=yaw)
    if filter == "kalman":
        return kalman_attitude(rec, rest, yaw_rad=yaw)
    if filter == "gyro":
        return gyro_attitude(rec, rest, yaw_rad=yaw)
    return tilt_attitude(rec, yaw_rad=yaw)
