"""Rest calibration and flight events on the lab flips and on synthetic flips with known truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import default_experiment
from kickflip.sensing.data import load_lab
from kickflip.sensing.events import detect_events
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import calibrate_rest
from kickflip.testing.recorder import RecorderConfig, record, truth_from_model


@pytest.fixture(scope="module")
def truth():
    return truth_from_model(default_experiment())


def test_lab_flip_5N_phases():
    rec, _ = load_lab("flip-5N")
    rest = calibrate_rest(rec)
    ev = detect_events(rec, rest)
    # the force rises after the 0.295 s sample and is back to 0 at 0.331 s; the impact
    # (9 g, -921 deg/s) is the 0.731 s sample: the fit window ends at 0.724 s
    assert ev.flick_source == "force"
    assert 0.295 < ev.flick_start_s < 0.301
    assert 0.324 < ev.flick_end_s < 0.331
    assert ev.flight_start_s == pytest.approx(0.331)
    assert ev.landing_s == pytest.approx(0.731)
    assert rec.time_s[ev.fit_end_index - 1] == pytest.approx(0.724)
    assert rec.time_s[ev.fit_start_index] <= ev.flick_start_s
    # the rest ends before the flick; bias is the lab MPU6050's (~1 deg/s), noise a few LSB
    assert rec.time_s[rest.end_index - 1] < ev.flick_start_s
    assert rest.n > 50
    assert np.all(np.abs(rest.gyro_bias_dps) < 2.0)
    assert np.all((rest.gyro_noise_dps > 0.06) & (rest.gyro_noise_dps < 1.0))
    assert abs(np.degrees(rest.roll_rad)) < 2 and abs(np.degrees(rest.pitch_rad)) < 2


@pytest.mark.parametrize("name", ["flip-5N", "flip-2.2N", "flip-scuff"])
def test_gyro_only_events_agree_with_force_events(name):
    rec, _ = load_lab(name)
    ev = detect_events(rec, calibrate_rest(rec))
    no_force = dataclasses.replace(rec, force_N=None)
    ev_g = detect_events(no_force, calibrate_rest(no_force))
    assert ev_g.flick_source == "gyro"
    period = 1 / rec.fs_hz
    # the rotation starts within a sample of the force and ends within two
    assert abs(ev_g.flick_start_s - ev.flick_start_s) < 1.5 * period
    assert abs(ev_g.flick_end_s - ev.flick_end_s) < 2.5 * period
    assert ev_g.landing_s == ev.landing_s


@pytest.mark.parametrize("fs, seed", [(200.0, 1), (500.0, 2), (1000.0, 3), (100.0, 4)])
def test_synthetic_events_match_truth(truth, fs, seed):
    rng = np.random.default_rng(seed)
    bias = rng.uniform(-20, 20, 3)
    cfg = RecorderConfig(
        fs_hz=fs, jitter_ms=0.5, gyro_bias_dps=tuple(bias), sensor_position_m=(0.04, 0.0, 0.0)
    )
    rec = record(truth, cfg, rng)
    rest = calibrate_rest(rec)
    ev = detect_events(rec, rest)
    exp = default_experiment()
    t_start = cfg.rest_s + exp.flick.start_s  # recording clock: rest prepended
    t_land = cfg.rest_s + truth.time_s[-1]
    # millis() stamps are up to 1 ms early, plus one sample period of resolution
    tol = 1.0 / fs + 1.5e-3
    assert abs(ev.flick_start_s - t_start) < tol
    assert abs(ev.flick_end_s - (t_start + exp.flick.duration_s)) < tol
    assert ev.landing_s is not None and abs(ev.landing_s - t_land) < tol
    # bias from ~0.3 s of rest: noise 0.05 deg/s and quantisation 0.061 deg/s average down
    np.testing.assert_allclose(rest.gyro_bias_dps, bias, atol=0.05)
    assert np.all(rest.gyro_noise_dps < 0.12)


def test_recording_without_landing_and_without_rest(truth):
    cfg = RecorderConfig(landing=None)
    rec = record(truth, cfg, np.random.default_rng(0))
    ev = detect_events(rec, calibrate_rest(rec))
    assert ev.landing_s is None and ev.fit_end_index == rec.n
    moving = RecorderConfig(rest_s=0.0)  # the model's truth has only 29 ms of rest
    rec = record(truth, moving, np.random.default_rng(0))
    with pytest.raises(InputError, match="no rest window"):
        calibrate_rest(rec)


def test_a_recording_that_never_flicks_is_an_input_error():
    t = np.arange(200) * 0.005
    acc = np.tile([0.0, 0.0, 1.0], (200, 1))
    rec = Recording(t, acc, np.random.default_rng(0).normal(0, 0.05, (200, 3)), source="still.csv")
    with pytest.raises(InputError, match="still.csv: no flick found"):
        detect_events(rec, calibrate_rest(rec))


@pytest.mark.parametrize("fs, lead_ms", [(200.0, 8.0), (500.0, 6.0), (100.0, 12.0)])
def test_a_push_that_outlasts_an_early_force_record_is_no_landing(truth, fs, lead_ms):
    """A force record that runs ahead of the board (a lagging board, or a late clock on the
    IMU) ends while the board is still pushed: the push's end, a drop of the specific force and
    a step of the rising rates, falls inside the "flight" the force dates.  The landing is the
    impact that arrives in free fall, at the truth's landing."""
    rng = np.random.default_rng(int(fs))
    cfg = RecorderConfig(fs_hz=fs, jitter_ms=0.0)
    rec = record(truth, cfg, rng)
    lead = int(round(lead_ms * 1e-3 * fs))
    early = np.concatenate([rec.force_N[lead:], np.zeros(lead)])
    ev = detect_events(dataclasses.replace(rec, force_N=early), calibrate_rest(rec))
    t_land = cfg.rest_s + truth.time_s[-1]
    flick = default_experiment().flick
    assert ev.flick_end_s < cfg.rest_s + flick.start_s + flick.duration_s  # the force record ends early
    assert ev.landing_s is not None and abs(ev.landing_s - t_land) < 1.0 / fs + 1.5e-3
