"""The street fit with the right effects explains a generated street flip to within its noise.

Flips come from ``kickflip.testing.street_flip`` (its own truth forms: a half-sine push normal to the
deck, a viscous foot patch, a spring-damper ground, point-mass trucks, a digital Butterworth filter
on a 2 kHz grid, jittered sampling and millisecond time stamps), drawn from fixed seeds; the truth
compared is the generator's.  The filter's exact update is checked against SciPy's analogue
simulation (an independent integrator)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lsim

import kickflip
from kickflip.planner.fit import sensor_filter
from kickflip.planner.fit.blas_threads import _controls, single_threaded_blas
from kickflip.planner.fit.street import stamp_resolution_s
from kickflip.sensing.recording import gyro_full_scale_dps
from kickflip.testing.street_flip import generate_street_flip


def test_the_filter_update_is_the_analogue_filter_of_the_rates():
    # a half-sine roll acceleration (the rate rises by 11 rad/s in 30 ms) through a 38 Hz filter
    t0, dur, peak = 0.05, 0.03, 600.0

    def rate(t):
        s = np.clip((t - t0) / dur, 0.0, 1.0)
        return peak * dur / np.pi * (1.0 - np.cos(np.pi * s))

    def accel(t):
        return np.where((t > t0) & (t < t0 + dur), peak * np.sin(np.pi * (t - t0) / dur), 0.0)

    wc = 2.0 * np.pi * 38.0
    fine = np.arange(0.0, 0.2, 1e-5)
    _, y_ref, _ = lsim(([wc**2], [1.0, math.sqrt(2.0) * wc, wc**2]), rate(fine), fine)
    grid = np.arange(0.0, 0.2, 2.5e-3)  # the fit's largest substep
    phi, gamma = sensor_filter.step_matrices(wc, np.diff(grid))
    y = sensor_filter.run(phi, gamma, np.zeros((2, 1)), rate(grid)[:, None], accel(grid)[:, None])[:, 0]
    # a cubic Hermite input: its error on this pulse is some 1e-5 rad/s, against a filter's lag of 0.2
    assert np.max(np.abs(y - np.interp(grid, fine, y_ref))) < 1e-4
    delayed = rate(grid - math.sqrt(2.0) / wc)
    assert np.max(np.abs(delayed - np.interp(grid, fine, y_ref))) > 0.1  # a pure delay is not it
    assert sensor_filter.cutoff_rps(math.sqrt(2.0) / wc) == pytest.approx(wc)


def test_stamp_resolution_is_read_off_the_stamps():
    rng = np.random.default_rng(1)
    true = np.sort(np.arange(200) / 100.0 + rng.uniform(0.0, 1e-3, 200))
    assert stamp_resolution_s(np.floor(true / 1e-3) * 1e-3) == 1e-3
    assert stamp_resolution_s(true) == 0.0
    assert stamp_resolution_s(np.arange(200) / 1000.0) == 0.0  # a 1 kHz logger: every stamp on the grid


def test_single_threaded_blas_restores_the_thread_counts():
    before = [get() for _, get in _controls()]
    with single_threaded_blas():
        assert all(get() == 1 for _, get in _controls())
    assert [get() for _, get in _controls()] == before


#: (seed, hidden effect, what the fit is told): a tail contact at 100 Hz with millisecond time
#: stamps and a 38 Hz filter (in the suite: one cold compile and a fit), a foot drag at 200 Hz
#: (a study: another compile)
CASES = [
    (3, "tail_contact", ("tail_contact",)),
    pytest.param(2, "foot_drag", ("foot_drag",), marks=pytest.mark.study),
]


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "hidden", "effects"), CASES)
def test_the_fit_with_the_right_effects_reaches_the_noise_and_covers_the_flick(
    tmp_path, seed, hidden, effects
):
    f = generate_street_flip(seed, effects=(hidden,))
    csv, toml = f.write(tmp_path, f"flip{seed}")
    rec = kickflip.load_recording(csv, toml)
    fit = kickflip.flick(rec, trick=1, effects=effects).fit
    assert fit.noise_ratio <= 2.0
    fl = f.flip["flick"]
    roll = -fl["point_m"][1] * fl["impulse_Ns"]
    true_rate = math.degrees(roll / f.flip["board"]["inertia_kgm2"][0])
    d, se = fit.derived["roll_rate_change_dps"], fit.derived_stderr["roll_rate_change_dps"]
    assert abs(d - true_rate) <= 3.0 * se
    assert se < 0.1 * abs(true_rate)  # determined, not a shrug
    assert abs(fit.params["flick.onset_s"] - fl["start_s"]) <= 3.0 * fit.stderr["flick.onset_s"] + 1e-3
    assert fit.edge == fl["edge"]
    # the model starts after the tail left the ground (a ms of slack) and before the toe's push
    plan = f.pieces[0].plan
    assert plan.takeoff_s - 3e-3 <= fit.window.start_s <= fl["start_s"]


@pytest.mark.slow
def test_a_roll_axis_at_full_scale_is_left_out_and_said(tmp_path):
    """A 1000 deg/s gyro on a flip that rolls faster: the roll axis (mixed into two board axes by the
    mount's tilt) reads full scale through most of the flight.  Those readings say only that the rate
    is beyond the range: the fit leaves them out, takes their noise from the other axes, reaches the
    noise on the rest (the torque-free precession of pitch and yaw carries the roll rate) and says
    that the axis was at full scale."""
    f = generate_street_flip(111, gyro_range_dps=1000.0)
    csv, toml = f.write(tmp_path, "clipped")
    rec = kickflip.load_recording(csv, toml)
    fit = kickflip.flick(rec, trick=1).fit
    clipped = fit.window.sensor_saturated.any(axis=1)
    assert clipped.mean() > 0.5
    assert fit.noise_ratio <= 2.0
    assert any("at full scale" in w for w in fit.warnings)
    fl = f.flip["flick"]
    true_rate = math.degrees(-fl["point_m"][1] * fl["impulse_Ns"] / f.flip["board"]["inertia_kgm2"][0])
    d, se = fit.derived["roll_rate_change_dps"], fit.derived_stderr["roll_rate_change_dps"]
    assert abs(d) > gyro_full_scale_dps(rec.experiment.sensor)  # beyond what any reading showed
    assert abs(d - true_rate) <= 3.0 * se
    # the fit ends before the landing impact
    assert fit.window.end_s <= f.pieces[0].plan.landing_s
