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
position, ranges and output delay, initial yaw) and its rest window and
events; with ``[sensor] delay_ms`` every estimate is turned to the logged
times (`sensing.filters.delay`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.rotations import quat_to_euler_unwrapped_deg
from kickflip.sensing.events import Events, detect_events
from kickflip.sensing.filters.common import Attitude, attitude_error_deg, inclination_error_deg, rms
from kickflip.sensing.filters.delay import advance_by_delay
from kickflip.sensing.filters.ekf import EkfConfig, ekf_attitude
from kickflip.sensing.filters.gyro import gyro_attitude, integrate_gyro
from kickflip.sensing.filters.paper import complementary_attitude, kalman_attitude
from kickflip.sensing.filters.tilt import accel_tilt, tilt_attitude
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import RestCalibration, calibrate_rest

#: names accepted by `estimate` (and ``kickflip estimate --filter``)
FILTERS = ("ekf", "complementary", "kalman", "gyro", "tilt", "ekf-rts")
DEFAULT_FILTER = "ekf-rts"

__all__ = [
    "FILTERS",
    "DEFAULT_FILTER",
    "Attitude",
    "EkfConfig",
    "estimate",
    "compensate_delay",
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
    events: Events | Sequence[Events] | None = None,
    config: EkfConfig | None = None,
) -> Attitude:
    """The attitude at every sample of ``rec`` with the named filter.

    ``exp`` gives the sensor position (lever arm), range and output delay and the
    initial yaw (yaw is not observable from gravity); ``rest`` and ``events`` are
    detected when not given (events: only used by ``ekf`` and ``ekf-rts``; a sequence of
    them, possibly empty, for the flights of a session: `sensing.sessions.filter_inputs`).
    """
    if filter not in FILTERS:
        raise InputError(f"unknown filter {filter!r}; choose from {', '.join(FILTERS)}")
    rest = rest or calibrate_rest(rec)
    att = _estimate(rec, exp, filter, rest, events, config)
    delay_s = exp.sensor.delay_ms * 1e-3 if exp is not None else 0.0
    return compensate_delay(att, rec, rest, delay_s)


def compensate_delay(att: Attitude, rec: Recording, rest: RestCalibration, delay_s: float) -> Attitude:
    """``att`` (estimated in the sensor's time, ``delay_s`` behind the logged times) at the logged
    times: each sample turned by the rotation the gyro logged over the next ``delay_s``, with the
    filter's own bias estimate where it has one (else the rest bias).  Euler angles a filter reports
    itself (the paper's) move by the same change of the unwrapped angles."""
    if delay_s <= 0.0:
        return att
    bias = att.gyro_bias_dps if att.gyro_bias_dps is not None else rest.gyro_bias_dps
    omega = np.radians(rec.gyro_dps - bias)
    quat = advance_by_delay(rec.time_s, omega, att.quat, delay_s)
    euler = att.euler_override_deg
    if euler is not None:
        euler = euler + quat_to_euler_unwrapped_deg(quat) - quat_to_euler_unwrapped_deg(att.quat)
    return replace(att, quat=quat, euler_override_deg=euler)


def _estimate(
    rec: Recording,
    exp: Experiment | None,
    filter: str,
    rest: RestCalibration,
    events: Events | Sequence[Events] | None,
    config: EkfConfig | None,
) -> Attitude:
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
