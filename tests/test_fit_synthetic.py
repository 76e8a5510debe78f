"""The fit on seeded synthetic recordings (sensing recorder) with known effects hidden in them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kickflip.planner.fit import FitSession
from kickflip.testing.synthetic import synthetic_case


@pytest.fixture(scope="module")
def fits():
    out = []
    for seed in (11, 12, 13):
        case = synthetic_case(seed, ("rebound", "table_contact"))
        s = FitSession(case.recording, case.experiment)
        out.append((case, s.base(), s.fit(case.effects)))
    return out


@pytest.mark.slow
def test_right_effects_reach_the_noise(fits):
    for case, base, r in fits:
        # issue 4 done-when: < 1 % of the peak roll rate and < a tenth of the base model's residual
        assert r.rms_dps < 0.01 * r.peak_roll_dps, case.recording.source
        assert r.rms_dps < base.rms_dps / 10, case.recording.source
        # weighted by the rest noise and the time-stamp uncertainty, the residual is noise-like:
        # reduced chi-square within a factor 3 of 1 (the force shape between samples is unknown)
        assert r.chi2 < 3.0


def test_truth_within_three_standard_errors(fits):
    inside, total = 0, 0
    for case, _, r in fits:
        for name, truth in case.truth.items():
            inside += abs(r.params[name] - truth) <= 3 * r.stderr[name]
            total += 1
    # 9 parameters: with calibrated errors almost all fall within 3 SE; the benchmark measures
    # the coverage on 30+ trials (the >= 90 % criterion); here at most two misses are allowed
    assert inside >= total - 2, (inside, total)


def test_pulse_without_force_column_flags_inertia_against_force():
    case = synthetic_case(21, ())
    rec = dataclasses.replace(case.recording, force_N=None)
    s = FitSession(rec, case.experiment)
    r = s.fit(("inertia",), strict=False)
    assert "pulse.force_N" in r.params
    # roll, pitch and yaw torques all scale with F / I: only the ratios are in the gyro rates
    msg = [w for w in r.warnings if "not identifiable" in w]
    assert msg and all(n in msg[0] for n in ("pulse.force_N", "inertia.scale_x")), r.warnings
    assert not np.isfinite(r.stderr["pulse.force_N"])


@pytest.mark.slow
def test_fixed_parameters_are_held(fits):
    case, _, _ = fits[0]
    s = FitSession(case.recording, case.experiment)
    r = s.fit(("rebound",), fixed={"rebound.decay_s": 0.05}, strict=False)
    assert r.params["rebound.decay_s"] == pytest.approx(0.05)
    assert r.stderr["rebound.decay_s"] == 0.0 and "rebound.decay_s" in r.fixed
    assert "rebound.decay_s" not in r.correlation_names


@pytest.mark.slow
def test_sensor_delay_is_modelled_by_the_fit():
    """A gyro behind a 4.8 ms low-pass filter (MPU6050 DLPF_CFG 3) lags the force record (the FSR
    is not filtered).  Ignored, the fit reads the delay as a late force (``force.shift_s`` grows by
    the delay); told by ``[sensor] delay_ms``, the force timing is the undelayed recording's.
    Tolerance 0.5 ms, a tenth of the delay: both recordings share noise and sampling instants."""
    delay_ms = 4.8
    plain = synthetic_case(31, ())
    late = synthetic_case(31, (), delay_ms=delay_ms)
    exp = late.experiment
    told = dataclasses.replace(exp, sensor=dataclasses.replace(exp.sensor, delay_ms=delay_ms))
    ref = FitSession(plain.recording, plain.experiment).base().params["force.shift_s"]
    ignored = FitSession(late.recording, exp).base().params["force.shift_s"]
    modelled = FitSession(late.recording, told).base().params["force.shift_s"]
    assert abs(ignored - (ref + delay_ms * 1e-3)) < 0.5e-3
    assert abs(modelled - ref) < 0.5e-3
