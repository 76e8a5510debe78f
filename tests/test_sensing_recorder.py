"""The synthetic MPU6050: each part of the sensor model does what the datasheet and physics say."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.rotations import quat_from_rotvec, quat_multiply, quat_to_matrix
from kickflip.testing.recorder import (
    LandingImpact,
    RecorderConfig,
    TruthTrajectory,
    full_truth,
    record,
    truth_from_model,
)

EXACT = dict(gyro_noise_dps=0.0, acc_noise_g=0.0, quantise=False, jitter_ms=0.0, timestamp_resolution_s=0.0)


def spin_truth(
    rate_dps: float, t_end: float = 0.5, axis=(1.0, 0.0, 0.0), free_fall: bool = True
) -> TruthTrajectory:
    """Rest for 0.3 s, then a constant spin about a body axis (exact attitude)."""
    t = np.arange(0, t_end, 1e-3)
    w = np.radians(rate_dps) * np.asarray(axis)
    on = (t >= 0.3)[:, None]
    omega = np.where(on, w, 0.0)
    quat = quat_from_rotvec(np.where(on, w * (t[:, None] - 0.3), 0.0))
    acc = np.where(on & free_fall, [0.0, 0.0, -9.80665], 0.0)
    return TruthTrajectory(t, quat, omega, np.zeros_like(omega), acc)


def test_model_truth_is_consistent():
    exp = default_experiment()
    tr = truth_from_model(exp, fs_hz=2000)
    # attitude follows the rates: q(t+h) = q(t) exp(omega h) to second order
    h = np.diff(tr.time_s)[:, None]
    mid = 0.5 * (tr.omega_rps[1:] + tr.omega_rps[:-1])
    pred = quat_multiply(tr.quat[:-1], quat_from_rotvec(mid * h))
    err = np.abs(np.sum(pred * tr.quat[1:], axis=1))
    assert np.all(err > 1 - 1e-8)
    # resting before the flick, free fall (a = g) after it, F/m + g during it
    t = tr.time_s
    np.testing.assert_allclose(tr.acc_world_mps2[t < exp.flick.start_s - 1e-9], 0.0)
    after = t > exp.flick.end_s + 1e-3
    np.testing.assert_allclose(tr.acc_world_mps2[after], [[0, 0, -9.80665]] * after.sum(), atol=1e-12)
    during = (t > exp.flick.start_s + 1e-3) & (t < exp.flick.end_s - 1e-3)
    np.testing.assert_allclose(tr.acc_world_mps2[during, 2], -5.0 / 0.3 - 9.80665, rtol=1e-9)


def test_rest_reads_gravity_and_bias_and_quantises():
    q = quat_from_rotvec([0.3, -0.2, 0.0])
    t = np.linspace(0, 0.5, 501)
    z = np.zeros((501, 3))
    truth = TruthTrajectory(t, np.tile(q, (501, 1)), z, z, z)
    cfg = RecorderConfig(
        gyro_bias_dps=(3.0, -7.0, 19.0), rest_s=0.0, landing=None, gyro_noise_dps=0.0, acc_noise_g=0.0
    )
    rec = record(truth, cfg, np.random.default_rng(0))
    g_body = quat_to_matrix(q).T @ [0, 0, 1.0]
    # readings are whole counts: 2048 LSB per g, 16.4 LSB per deg/s
    np.testing.assert_allclose(rec.acc_g * 2048, np.round(rec.acc_g * 2048), atol=1e-9)
    np.testing.assert_allclose(rec.gyro_dps * 16.4, np.round(rec.gyro_dps * 16.4), atol=1e-9)
    np.testing.assert_allclose(rec.acc_g, np.tile(g_body, (rec.n, 1)), atol=0.5 / 2048 + 1e-12)
    np.testing.assert_allclose(rec.gyro_dps, np.tile([3.0, -7.0, 19.0], (rec.n, 1)), atol=0.5 / 16.4 + 1e-12)


def test_lever_arm_centrifugal_term():
    # free-falling spin at 1000 deg/s, sensor 4 cm along y: reads omega x (omega x r) = -w^2 r
    tr = spin_truth(1000.0)
    cfg = RecorderConfig(sensor_position_m=(0.0, 0.04, 0.0), rest_s=0.0, landing=None, **EXACT)
    rec = record(tr, cfg, np.random.default_rng(0))
    spin = rec.true_time_s > 0.31
    w = np.radians(1000.0)
    np.testing.assert_allclose(rec.acc_g[spin, 1], -(w**2) * 0.04 / 9.80665, rtol=1e-9)
    np.testing.assert_allclose(rec.acc_g[spin][:, [0, 2]], 0.0, atol=1e-9)


def test_full_scale_clipping_is_flagged():
    tr = spin_truth(2500.0)
    rec = record(tr, RecorderConfig(rest_s=0.0, landing=None), np.random.default_rng(0))
    spin = rec.true_time_s > 0.301  # the truth is at full rate 1 ms after 0.3 s
    assert np.all(rec.gyro_saturated[spin, 0]) and not rec.gyro_saturated[rec.true_time_s < 0.3].any()
    assert rec.gyro_dps[spin, 0].max() == pytest.approx(32767 / 16.4)


def test_scale_and_cross_axis():
    tr = spin_truth(500.0, axis=(0, 0, 1))
    cfg = RecorderConfig(
        gyro_scale=(0, 0, 0.03), cross_axis=(0.02, 0, 0, 0, 0, 0), rest_s=0.0, landing=None, **EXACT
    )
    rec = record(tr, cfg, np.random.default_rng(0))
    spin = rec.true_time_s > 0.305
    np.testing.assert_allclose(rec.gyro_dps[spin, 2], 500 * 1.03, rtol=1e-9)
    # cross-axis xz is 0: x reads nothing of z; xy = 0.02 but y rate is 0
    np.testing.assert_allclose(rec.gyro_dps[spin, 0], 0.0, atol=1e-9)
    tr = spin_truth(500.0, axis=(0, 1, 0))
    rec = record(tr, cfg, np.random.default_rng(0))
    np.testing.assert_allclose(rec.gyro_dps[rec.true_time_s > 0.305, 0], 0.02 * 500, rtol=1e-9)


@pytest.mark.parametrize("fs", [100.0, 200.0, 500.0, 1000.0])
def test_timing_jitter_and_millis(fs):
    tr = truth_from_model(default_experiment())
    cfg = RecorderConfig(fs_hz=fs, jitter_ms=0.3)
    rec = record(tr, cfg, np.random.default_rng(5))
    assert abs(rec.fs_hz - fs) / fs < 0.2
    assert np.all(np.diff(rec.time_s) > 0)
    lag = rec.true_time_s - rec.time_s
    res = cfg.stamp_resolution_s
    # floored stamps: never later than the sample, at most one resolution step earlier
    assert np.all(lag > -1e-9) and np.all(lag < res + 1e-9)
    # the full truth is rest + model + landing: the recording covers it
    full = full_truth(tr, cfg)
    assert rec.true_time_s[-1] <= full.time_s[-1] + 1e-12
    assert full.time_s[-1] - rec.true_time_s[-1] < 3 / fs


def test_landing_spike_and_rate_collapse():
    tr = spin_truth(700.0, t_end=0.6)
    impact = LandingImpact(peak_g=8.0, pulse_s=0.01, rate_decay_s=0.01, after_s=0.2)
    rec = record(tr, RecorderConfig(fs_hz=500, rest_s=0.0, landing=impact), np.random.default_rng(0))
    after = rec.true_time_s > 0.6
    assert np.linalg.norm(rec.acc_g[after], axis=1).max() > 5.0
    # rates decay with a 10 ms time constant: after 0.1 s, e^-10 of 700 deg/s
    late = rec.true_time_s > 0.7
    assert np.all(np.abs(rec.gyro_dps[late]) < 0.5)
    np.testing.assert_allclose(np.linalg.norm(rec.acc_g[late], axis=1), 1.0, atol=0.02)


def test_force_channel_resampled():
    exp = default_experiment()
    rec = record(truth_from_model(exp), RecorderConfig(fs_hz=500), np.random.default_rng(0))
    on = rec.force_N > 0
    t_on = rec.true_time_s[on]
    # the 5 N pulse: from 0.3 + 0.029 s for 25 ms on the recording clock
    assert np.all(rec.force_N[on] == pytest.approx(5.0))
    assert t_on.min() >= 0.329 - 1e-9 and t_on.max() < 0.354 + 1e-9
    assert on.sum() >= 10
