"""Attitude estimators: the default filter survives a kickflip; the paper's filters do not.

Synthetic flips come from the dynamics model through the MPU6050 recorder, so
the true attitude of every sample is known.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.rotations import euler_to_quat, quat_from_rotvec, quat_multiply, quat_to_matrix
from kickflip.sensing.events import detect_events
from kickflip.sensing.filters import (
    DEFAULT_FILTER,
    EkfConfig,
    accel_tilt,
    attitude_error_deg,
    complementary_attitude,
    estimate,
    inclination_error_deg,
    integrate_gyro,
    kalman_attitude,
    rms,
)
from kickflip.sensing.filters.ekf import ekf_attitude, lever_arm_corrected
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import calibrate_rest
from kickflip.testing.recorder import RecorderConfig, TruthTrajectory, full_truth, record, truth_from_model

LEVER_M = (0.04, 0.0, 0.0)


def experiment(force_N: float = 5.0):
    exp = default_experiment().with_flick(force_N=force_N)
    return dataclasses.replace(exp, sensor=dataclasses.replace(exp.sensor, position_m=LEVER_M))


@pytest.fixture(scope="module")
def flip_truth():
    return truth_from_model(experiment())


def synthetic(truth, fs, seed, exp=None, **changes):
    """A recording with noise, +-20 deg/s gyro bias, 1 ms jitter, millis() stamps, 4 cm lever arm, landing.

    (No accelerometer bias: it tilts the gravity reference itself, 0.02 g is 1.1 deg that no filter
    can see at rest.)"""
    rng = np.random.default_rng(seed)
    cfg = RecorderConfig(
        fs_hz=fs,
        jitter_ms=1.0,
        gyro_bias_dps=tuple(rng.uniform(-20, 20, 3)),
        sensor_position_m=LEVER_M,
        **changes,
    )
    rec = record(truth, cfg, rng)
    q_true = full_truth(truth, cfg).at(rec.true_time_s).quat
    rest = calibrate_rest(rec)
    ev = detect_events(rec, rest)
    flight = (rec.time_s >= ev.flick_start_s) & (np.arange(rec.n) < ev.fit_end_index)
    return rec, q_true, rest, ev, flight


@pytest.mark.parametrize("fs, seed", [(200.0, 11), (250.0, 12), (333.0, 13), (500.0, 14)])
def test_default_filter_under_1_deg_and_5x_better_than_paper(flip_truth, fs, seed):
    rec, q_true, rest, ev, flight = synthetic(flip_truth, fs, seed)
    exp = experiment()
    err_cf = attitude_error_deg(estimate(rec, exp, "complementary", rest, ev).quat, q_true)
    for name in (DEFAULT_FILTER, "ekf"):
        err = attitude_error_deg(estimate(rec, exp, name, rest, ev).quat, q_true)
        # budget: millis() stamps are up to 1 ms early, ~0.4 ms RMS between two stamps, at
        # ~900 deg/s that is ~0.4 deg; gyro noise 0.05 deg/s and quantisation add little
        assert rms(err[flight]) < 1.0, name
        assert rms(err_cf[flight]) > 5 * rms(err[flight]), name


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_default_filter_at_100_and_1000_hz(flip_truth, fs):
    rec, q_true, rest, ev, flight = synthetic(flip_truth, fs, 21)
    for name in (DEFAULT_FILTER, "ekf"):
        err = attitude_error_deg(estimate(rec, experiment(), name, rest, ev).quat, q_true)
        assert rms(err[flight]) < 1.0, name


def test_saturated_gyro_in_flight_is_repaired():
    # a 12 N flick spins the board at up to ~2090 deg/s: the x gyro clips at +-1998 deg/s for most
    # of the flight; clipped integration loses ~90 deg/s for ~0.3 s (several degrees)
    exp = experiment(12.0)
    truth = truth_from_model(exp)
    rec, q_true, rest, ev, flight = synthetic(truth, 500.0, 5)
    assert rec.gyro_saturated[flight].any(axis=1).mean() > 0.3
    err_gyro = attitude_error_deg(estimate(rec, exp, "gyro", rest, ev).quat, q_true)
    assert rms(err_gyro[flight]) > 3.0
    for name in (DEFAULT_FILTER, "ekf"):
        err = attitude_error_deg(estimate(rec, exp, name, rest, ev).quat, q_true)
        assert rms(err[flight]) < 1.0, name


def test_lever_arm_ignored_would_feed_the_filter_wrong_gravity():
    # spinning slowly (a quasi-static rate) with the IMU 4 cm off the axis: the centrifugal term is
    # w^2 r = 0.15 g at 360 deg/s; eq 19 removes it, leaving gravity in body axes
    t = np.arange(0, 1.0, 0.002)
    w = np.array([0.0, 0.0, 2 * np.pi])
    quat = quat_from_rotvec(np.outer(t, w))
    n = len(t)
    truth = TruthTrajectory(t, quat, np.tile(w, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3)))
    cfg = RecorderConfig(
        fs_hz=500,
        rest_s=0.0,
        landing=None,
        sensor_position_m=LEVER_M,
        jitter_ms=0.0,
        timestamp_resolution_s=0,
    )
    rec = record(truth, cfg, np.random.default_rng(0))
    omega = np.radians(rec.gyro_dps)
    corrected = lever_arm_corrected(rec.time_s, omega, rec.acc_g, np.array(LEVER_M))
    inner = slice(5, -5)
    np.testing.assert_allclose(corrected[inner], np.tile([0, 0, 1.0], (n - 10, 1)), atol=0.02)
    # uncorrected, the centripetal 0.16 g along x tilts the apparent gravity by ~9 deg
    assert np.all(rec.acc_g[inner, 0] < -0.15)


def test_gyro_integration_is_exact_for_constant_rate():
    # constant body rate about a tilted axis: q(t) = q0 exp(w t) exactly, whatever the intervals
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.001, 0.02, 300))
    w = np.radians([1500.0, -700.0, 300.0])
    q0 = euler_to_quat(0.3, -0.2, 1.0)
    q = integrate_gyro(t, np.tile(w, (len(t), 1)), q0)
    exact = quat_multiply(q0, quat_from_rotvec(np.outer(t - t[0], w)))
    assert attitude_error_deg(q, exact).max() < 1e-9


def test_accel_tilt_is_paper_eqs_21_22():
    roll, pitch = np.radians([30.0, -120.0, 170.0]), np.radians([10.0, 45.0, -60.0])
    q = euler_to_quat(roll, pitch, np.zeros(3))
    g_body = np.einsum("nji,j->ni", quat_to_matrix(q), [0.0, 0.0, 1.0])
    r, p = accel_tilt(g_body)
    np.testing.assert_allclose(r, roll, atol=1e-12)
    np.testing.assert_allclose(p, pitch, atol=1e-12)


def still_recording(roll_deg: float, pitch_deg: float, n: int = 400, bias=(0.0, 0.0, 0.0)) -> Recording:
    q = euler_to_quat(np.radians(roll_deg), np.radians(pitch_deg), 0.0)
    acc = np.tile(quat_to_matrix(q).T @ [0, 0, 1.0], (n, 1))
    rng = np.random.default_rng(0)
    gyro = np.asarray(bias) + rng.normal(0, 0.05, (n, 3))
    return Recording(np.arange(n) * 0.005, acc + rng.normal(0, 0.004, (n, 3)), gyro)


def test_paper_filters_at_rest_settle_on_the_tilt():
    rec = still_recording(20.0, -10.0)
    for att in (complementary_attitude(rec), kalman_attitude(rec)):
        np.testing.assert_allclose(att.euler_deg[-50:, :2], [[20.0, -10.0]] * 50, atol=0.5)


def test_complementary_filter_trusts_free_fall_accelerometer():
    # the paper's failure: spinning in free fall the accelerometer reads ~0 g and the blend
    # pulls roll towards noise; the default filter ignores it (gated) and integrates the gyro
    n, fs = 400, 200.0
    t = np.arange(n) / fs
    spin = t >= 0.5
    w = np.where(spin, -np.radians(800.0), 0.0)
    gyro = np.stack([np.degrees(w), np.zeros(n), np.zeros(n)], 1)
    rng = np.random.default_rng(1)
    acc = np.where(spin[:, None], 0.0, [0.0, 0.0, 1.0]) + rng.normal(0, 0.004, (n, 3))
    rec = Recording(t, acc, gyro + rng.normal(0, 0.05, (n, 3)))
    roll_true = np.degrees(np.cumsum(np.concatenate([[0], 0.5 * (w[1:] + w[:-1]) / fs])))
    q_true = euler_to_quat(np.radians(roll_true), 0 * t, 0 * t)
    e_cf = attitude_error_deg(complementary_attitude(rec).quat, q_true)
    e_ekf = attitude_error_deg(ekf_attitude(rec).quat, q_true)
    assert rms(e_cf[spin]) > 20.0
    assert rms(e_ekf[spin]) < 0.5


@pytest.mark.parametrize("smoother", [False, True])
def test_ekf_compiled_and_virtual_machine_agree(flip_truth, smoother):
    rec, _, rest, ev, _ = synthetic(flip_truth, 200.0, 3)
    a = ekf_attitude(rec, rest, ev, EkfConfig(compiled=True, smoother=smoother))
    b = ekf_attitude(rec, rest, ev, EkfConfig(compiled=False, smoother=smoother))
    np.testing.assert_allclose(a.quat, b.quat, atol=1e-10)


def test_ekf_long_recording_chunks_are_seamless():
    # longer than one compiled chunk (8192 steps): the state carries over between chunks
    rec = still_recording(5.0, 3.0, n=20000, bias=(2.0, -1.0, 0.5))
    att = ekf_attitude(rec)
    assert att.quat.shape == (20000, 4)
    e = att.euler_deg
    assert np.all(np.abs(e[:, 0] - 5.0) < 0.5) and np.all(np.abs(e[:, 1] - 3.0) < 0.5)
    np.testing.assert_allclose(att.gyro_bias_dps[-1], [2.0, -1.0, 0.5], atol=0.02)


def test_inclination_error_ignores_heading():
    q = euler_to_quat(0.1, 0.2, 0.3)
    yawed = quat_multiply(euler_to_quat(0.0, 0.0, 1.2), q)  # heading offset in the world frame
    assert inclination_error_deg(yawed, q) == pytest.approx(0.0, abs=1e-6)
    tilted = quat_multiply(euler_to_quat(np.radians(5.0), 0.0, 0.0), q)
    assert inclination_error_deg(tilted, q) == pytest.approx(5.0, abs=1e-6)


def test_tilt_relevels_after_a_flight_the_gyro_could_not_follow():
    # 14 N: the whole flight is beyond +-2000 deg/s, so the attitude is lost in flight; once the
    # board rests after landing, gravity must re-level roll and pitch (yaw stays unobservable)
    from kickflip.testing.recorder import LandingImpact

    exp = experiment(14.0)
    truth = truth_from_model(exp)
    rec, q_true, rest, ev, _ = synthetic(truth, 200.0, 8, landing=LandingImpact(after_s=1.0))
    incl_gyro = inclination_error_deg(estimate(rec, exp, "gyro", rest, ev).quat, q_true)
    late = rec.time_s > ev.landing_s + 0.7
    assert np.median(incl_gyro[late]) > 10.0
    for name in (DEFAULT_FILTER, "ekf"):
        incl = inclination_error_deg(estimate(rec, exp, name, rest, ev).quat, q_true)
        # at rest the accelerometer gives the tilt to its noise (0.004 g ~ 0.2 deg per sample)
        assert np.max(incl[late]) < 0.5, name


def test_whole_flight_saturated_is_rebuilt_from_euler_equations():
    # 16 N: ~2700 deg/s, x clipped on every flight sample; the clipped rate is recovered from
    # the measured y, z rates through the torque-free Euler equations (derivatives over +-3 ms)
    exp = experiment(16.0)
    truth = truth_from_model(exp)
    rec, q_true, rest, ev, flight = synthetic(truth, 500.0, 9)
    assert rec.gyro_saturated[flight & (rec.time_s > ev.flight_start_s)].any(axis=1).all()
    err_gyro = attitude_error_deg(estimate(rec, exp, "gyro", rest, ev).quat, q_true)
    assert rms(err_gyro[flight]) > 20.0
    for name in (DEFAULT_FILTER, "ekf"):
        err = attitude_error_deg(estimate(rec, exp, name, rest, ev).quat, q_true)
        assert rms(err[flight]) < 2.0, name


def _scaled_gyro_flight(fs: float = 500.0, scale: float = 1.003):
    """Rest 1 s, a smooth 360 deg roll in 0.5 s of free fall (0 g), rest 1 s; the gyro reads
    ``scale`` times the rate (a scale error the rest window cannot reveal)."""
    t = np.arange(0.0, 2.5, 1.0 / fs)
    s = np.clip((t - 1.0) / 0.5, 0.0, 1.0)
    angle = 2 * np.pi * (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    rate = np.where(s < 1, 2 * np.pi / 0.5 * (1 - np.cos(2 * np.pi * s)), 0.0) * (s > 0)
    q_true = np.stack([np.cos(angle / 2), np.sin(angle / 2), 0 * t, 0 * t], axis=1)
    up = quat_to_matrix(q_true)[:, 2, :]  # R^T e_z: gravity's reaction in sensor axes
    flight = (s > 0) & (s < 1)
    acc = np.where(flight[:, None], 0.0, up)
    gyro = np.zeros((len(t), 3))
    gyro[:, 0] = scale * np.degrees(rate)
    rng = np.random.default_rng(3)
    rec = Recording(t, acc + rng.normal(0, 0.002, acc.shape), gyro + rng.normal(0, 0.05, gyro.shape))
    return rec, q_true, flight


def test_smoother_carries_the_landing_tilt_back_through_the_flight():
    # filtered, a 0.3 % scale error tilts the estimate about the roll axis (always horizontal here)
    # by 1.1 deg at the end of the flight, growing with the angle turned (RMS ~0.6 deg); the rest
    # after it reveals the final error, and the backward (Rauch-Tung-Striebel) pass spreads the
    # correction over the flight in proportion to the variance the gyro accumulated (which, like
    # the error, grows with the motion): most of the error is removed
    rec, q_true, flight = _scaled_gyro_flight()
    rest = calibrate_rest(rec)
    cfg = EkfConfig(inertial_lowpass_s=None)
    filt = ekf_attitude(rec, rest, None, cfg)
    smooth = ekf_attitude(rec, rest, None, dataclasses.replace(cfg, smoother=True))
    e_f = rms(attitude_error_deg(filt.quat, q_true)[flight])
    e_s = rms(attitude_error_deg(smooth.quat, q_true)[flight])
    assert 0.3 < e_f < 1.0
    assert e_s < 0.5 * e_f
    # at the end both have seen everything: the same estimate
    assert attitude_error_deg(smooth.quat[-1:], filt.quat[-1:])[0] < 1e-6


@pytest.mark.parametrize("smoother", [False, True])
def test_chunk_boundaries_change_nothing(monkeypatch, smoother):
    # the same recording in chunks of 8192 steps (one chunk) and of 256 (five, the last padded):
    # forward and backward passes must carry their state across boundaries exactly
    from kickflip.sensing.filters import ekf_kernel

    rec, _, _ = _scaled_gyro_flight()
    cfg = EkfConfig(smoother=smoother, compiled=False)
    one = ekf_attitude(rec, None, None, cfg)
    monkeypatch.setattr(ekf_kernel, "CHUNK", 256)
    many = ekf_attitude(rec, None, None, cfg)
    np.testing.assert_allclose(many.quat, one.quat, atol=1e-12)
    np.testing.assert_allclose(many.gyro_bias_dps, one.gyro_bias_dps, atol=1e-12)


@pytest.mark.slow
def test_ekf_rts_by_name_is_the_smoothed_default_and_survives_a_flip(flip_truth):
    # the same < 1 deg budget as the forward filter (the smoother only adds information)
    rec, q_true, rest, ev, flight = synthetic(flip_truth, 200.0, 11)
    exp = experiment()
    att = estimate(rec, exp, "ekf-rts", rest, ev)
    assert att.filter == "ekf-rts"
    assert rms(attitude_error_deg(att.quat, q_true)[flight]) < 1.0
    fwd = estimate(rec, exp, "ekf", rest, ev)
    own = estimate(rec, exp, "ekf", rest, ev, config=EkfConfig(smoother=True))
    np.testing.assert_allclose(att.quat, own.quat, atol=1e-12)
    assert np.max(attitude_error_deg(att.quat, fwd.quat)[flight]) > 1e-3  # the backward pass did act


@pytest.mark.parametrize("delay_ms, fs", [(1.9, 500.0), (4.8, 200.0)])
def test_sensor_delay_is_compensated(flip_truth, delay_ms, fs):
    """An MPU6050 with its low-pass filter on (datasheet group delays 1.9 ms at DLPF_CFG 1,
    4.8 ms at 3) reads the board ``delay_ms`` late.  Ignored, the estimate lags by about the peak
    roll rate times the delay (~900 deg/s here: 1.7 / 4.3 deg at the peak); with ``[sensor]
    delay_ms`` the default filter is back under its 1 deg budget, and so is the gyro-only
    integration against its own undelayed result."""
    rec, q_true, rest, ev, flight = synthetic(flip_truth, fs, 21, delay_ms=delay_ms)
    exp = experiment()
    told = dataclasses.replace(exp, sensor=dataclasses.replace(exp.sensor, delay_ms=delay_ms))
    peak_dps = np.max(np.abs(rec.gyro_dps[flight, 0]))
    lag_deg = peak_dps * delay_ms * 1e-3
    for name in (DEFAULT_FILTER, "gyro"):
        late = attitude_error_deg(estimate(rec, exp, name, rest, ev).quat, q_true)
        on_time = attitude_error_deg(estimate(rec, told, name, rest, ev).quat, q_true)
        # uncompensated: the error at the peak rate is most of rate x delay
        assert np.max(late[flight]) > 0.7 * lag_deg, name
        if name == DEFAULT_FILTER:
            assert rms(on_time[flight]) < 1.0
        assert rms(on_time[flight]) < 0.5 * rms(late[flight]), name
    # the paper's filters report their own Euler angles: they move with the quaternion
    cf = estimate(rec, told, "complementary", rest, ev)
    e = np.radians(cf.euler_deg)
    assert np.max(attitude_error_deg(euler_to_quat(e[:, 0], e[:, 1], e[:, 2]), cf.quat)) < 1e-6


def test_delay_rotation_spans_several_samples():
    """Constant rate: the rotation over any delay, across sample boundaries and past the last
    sample (rate held), is exactly rate x delay."""
    from kickflip.sensing.filters.delay import delay_rotations

    t = np.cumsum(np.r_[0.0, np.random.default_rng(2).uniform(0.002, 0.006, 40)])
    w = np.tile([3.0, -1.0, 2.0], (len(t), 1))
    for d in (0.0007, 0.004, 0.013):
        q = delay_rotations(t, w, d)
        expected = quat_from_rotvec(w * d)
        assert np.max(np.abs(q - expected)) < 1e-12
