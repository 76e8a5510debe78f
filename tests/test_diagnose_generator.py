"""The hidden-effect generator: an independent truth that agrees with the model where it must
(no effect) and differs from the candidates' shapes where it should (effects)."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.simulate import simulate
from kickflip.testing.hidden_effects import HIDEABLE, SIZE_RANGE_X_NOISE, draw_case
from kickflip.testing.hidden_truth import PULSE_SHAPES, TruthBoard, TruthEffects, TruthFlick, simulate_truth

BOARD = TruthBoard(0.30372, 0.120, 0.300)


@pytest.mark.parametrize("shape", PULSE_SHAPES[:3])
def test_truth_without_effects_agrees_with_the_model(shape: str) -> None:
    # two independent integrators (SciPy DOP853 at rtol 1e-10 vs RK4 on the split grid at 0.25 ms)
    # of the same physics: they must agree far below the gyro noise (0.1 deg/s); the RK4 error at
    # this step is ~1e-6 deg/s, so 1e-3 deg/s leaves a wide margin yet catches any physics slip
    flick = TruthFlick(5.0, (0.0895, 0.0425, 0.0), 0.3, 0.03, shape)
    t = np.arange(0.0, 0.8, 0.005)
    truth = simulate_truth(BOARD, flick, t)
    model = simulate(
        default_experiment(),
        force=(flick.force, [flick.start_s, flick.end_s]),
        t_end_s=t[-1],
        fs_hz=200,
        max_step_s=2.5e-4,
    )
    assert len(model.time_s) == len(t)
    err = np.abs(np.degrees(truth.omega_rps) - model.rates_dps).max()
    assert err < 1e-3, err
    # and it is a real flip: the roll rate reaches hundreds of deg/s
    assert np.abs(model.rates_dps[:, 0]).max() > 300


def test_truth_rebound_is_a_damped_oscillation_not_the_candidate_decay() -> None:
    # the truth's rebound torque changes sign (a ring), the candidate's exponential never does:
    # the roll acceleration after the flick must take both signs
    eff = TruthEffects(rebound_torque_Nm=-0.004, rebound_decay_s=0.05, rebound_freq_hz=6.0)
    flick = TruthFlick(5.0, (0.0895, 0.0425, 0.0), 0.1, 0.03)
    t = np.arange(0.0, 0.5, 0.001)
    with_r = simulate_truth(TruthBoard(0.30372, 0.12, 0.3, eff), flick, t)
    without = simulate_truth(BOARD, flick, t)
    after = t > flick.end_s + 1e-3
    d = (with_r.omega_dot_rps2 - without.omega_dot_rps2)[after, 0]
    assert d.max() > 0 > d.min()


def test_truth_friction_adds_yaw_and_contact_holds_pitch() -> None:
    flick = TruthFlick(5.0, (0.0895, 0.0425, 0.0), 0.1, 0.03)
    t = np.arange(0.0, 0.3, 0.001)
    free = simulate_truth(BOARD, flick, t)
    fric = simulate_truth(TruthBoard(0.30372, 0.12, 0.3, TruthEffects(friction_mu=0.3)), flick, t)
    held = simulate_truth(TruthBoard(0.30372, 0.12, 0.3, TruthEffects(table_release_s=0.2)), flick, t)
    k = np.searchsorted(t, flick.end_s + 0.002)
    # friction mu F |r| about z over the flick: dw_z ~ 0.3 * impulse * |r| / Iz, tens of deg/s
    assert abs(np.degrees(fric.omega_rps[k, 2] - free.omega_rps[k, 2])) > 10
    # pitch rate stays zero while the table holds it (to the integrator's tolerance)
    assert np.abs(np.degrees(held.omega_rps[t < 0.199, 1])).max() < 1e-6
    assert np.abs(np.degrees(free.omega_rps[k, 1])) > 50


@pytest.mark.slow
@pytest.mark.parametrize("effect", HIDEABLE)
def test_sizes_are_in_range_and_plausible(effect: str) -> None:
    case = draw_case(7, (effect,), record=False)
    size = case.signature_x_noise[effect]
    if effect == "force_lag":
        # any lag beyond a sample period is far above the noise: drawn, not sized (documented)
        assert size > SIZE_RANGE_X_NOISE[0]
        assert abs(case.sensor_truth.force_lag_s) > 1.0 / case.fs_hz
    else:
        assert SIZE_RANGE_X_NOISE[0] * 0.9 <= size <= SIZE_RANGE_X_NOISE[1] * 1.1
    # MPU6050 scale tolerance +-3 % (5 % with drift), mounting errors a few degrees
    if effect == "gyro_scale":
        assert np.abs(case.sensor_truth.gyro_scale).max() <= 0.05
    if effect == "gyro_misalignment":
        assert np.abs(case.sensor_truth.misalignment_zyx_rad).max() <= np.radians(4.0)


@pytest.mark.slow
def test_cases_are_reproducible_and_start_at_rest() -> None:
    a = draw_case(3, ("toe_friction",))
    b = draw_case(3, ("toe_friction",))
    assert np.array_equal(a.recording.gyro_dps, b.recording.gyro_dps)
    assert a.effects == ("toe_friction",)
    rec = a.recording
    rest = rec.time_s < a.flick.start_s - 0.01
    assert rec.time_s[rest][-1] > 0.2  # at least 0.2 s of rest before the flick
    # at rest the gyro reads bias + noise: its spread is the drawn noise (quantised at 1/16.4 deg/s)
    spread = rec.gyro_dps[rest].std(axis=0)
    assert np.allclose(spread, a.gyro_noise_dps, rtol=0.35, atol=0.03)
    assert rec.force_N is not None and rec.force_N.max() > 1.0
