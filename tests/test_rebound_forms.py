"""The ringing rebound: its form in the model, the residual analysis that starts and reports it,
the ringing-deck truth of the hidden-effect generator, and fits / diagnoses of ringing decks.

Hidden cases come from `kickflip.testing.hidden_effects.draw_case(..., variant="ringing_rebound")`:
the truth rings with a stretched-exponential damping law and a random phase at the flick end
(not the tool's exponential envelope); frequencies, sizes and flicks are drawn at random (seeded).
"""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.dynamics.effects import EFFECTS, LAYOUT
from kickflip.planner.signals import damped_sine_fit, ljung_box
from kickflip.testing.hidden_effects import RINGING_FREQ_HZ, _rebound_form, draw_case
from kickflip.testing.hidden_truth import TruthBoard, TruthEffects, TruthFlick
from kickflip.testing.hidden_truth import _Dynamics as TruthDynamics


def test_rebound_has_a_decaying_and_a_ringing_form_under_one_name() -> None:
    reb = EFFECTS["rebound"]
    plain = {"rebound.torque_Nm": -0.01, "rebound.decay_s": 0.04}
    ringing = {**plain, "rebound.freq_hz": 38.0, "rebound.sine_Nm": 0.002, "rebound.decay_s": 1 / 12}
    assert reb.form_of(plain) == "decaying"
    assert reb.form_of(ringing) == "ringing"
    assert reb.describe_form(ringing) == "ringing, 38 Hz, decay 12 1/s"
    assert reb.describe_form(plain) == "decaying, decay 40 ms"
    # neutral values of the ringing parameters: the plain form is the simulate default
    assert LAYOUT.default[LAYOUT.index["rebound.freq_hz"]] == 0.0
    assert LAYOUT.default[LAYOUT.index["rebound.sine_Nm"]] == 0.0


def test_the_ringing_torque_is_the_free_response_of_a_deck_mode() -> None:
    import casadi as ca

    from kickflip.dynamics.effect import DynamicsContext

    values = {"flick_end_s": 0.1, "rebound.torque_Nm": 0.01, "rebound.decay_s": 0.05}
    values |= {"rebound.freq_hz": 30.0, "rebound.sine_Nm": -0.004}
    theta = LAYOUT.vector(values)
    t = ca.SX.sym("t")
    z3 = ca.SX.zeros(3)
    ctx = DynamicsContext(t, ca.SX(0), z3, ca.SX.eye(3), z3, z3, z3, LAYOUT.view(ca.DM(theta)))
    tau = ca.Function("tau", [t], [EFFECTS["rebound"].torque_Nm(ctx)])
    for ti in (0.05, 0.1, 0.117, 0.2):
        s = ti - 0.1
        expect = (
            0.0
            if s < 0
            else np.exp(-s / 0.05) * (0.01 * np.cos(60 * np.pi * s) - 0.004 * np.sin(60 * np.pi * s))
        )
        assert float(tau(ti)[0]) == pytest.approx(expect, abs=1e-12)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_damped_sine_fit_recovers_frequency_and_decay_from_noisy_samples(seed: int) -> None:
    rng = np.random.default_rng(seed)
    fs = float(rng.choice([200.0, 250.0, 400.0]))
    f, tau = rng.uniform(10, 50), rng.uniform(0.03, 0.15)
    t = np.arange(0, 0.4, 1 / fs) + rng.uniform(-2e-4, 2e-4, int(0.4 * fs))
    y = 3.0 * np.exp(-t / tau) * np.cos(2 * np.pi * f * t + rng.uniform(-1.5, 1.5)) + 0.5
    noise = 0.1
    fit = damped_sine_fit(t, y + rng.normal(0, noise, len(t)), np.full(len(t), 1 / noise))
    assert fit.freq_hz == pytest.approx(f, rel=0.01)
    assert fit.decay_s == pytest.approx(tau, rel=0.1)
    assert fit.cost / len(t) == pytest.approx(1.0, abs=0.3)  # the noise is what is left


def test_ljung_box_passes_white_noise_and_fails_a_smooth_residual() -> None:
    rng = np.random.default_rng(7)
    white = [ljung_box(rng.normal(size=200)).white for _ in range(200)]
    assert 0.95 <= np.mean(white) <= 1.0  # 1 % level: about 2 of 200 fail
    ar = np.zeros(200)
    e = rng.normal(size=200)
    for k in range(1, 200):
        ar[k] = 0.6 * ar[k - 1] + e[k]
    assert not ljung_box(ar).white


@pytest.mark.parametrize("seed", [1, 2])
def test_the_ringing_truth_is_not_the_tools_exponential_envelope(seed: int) -> None:
    ring = _rebound_form(np.random.default_rng(seed), ringing=True)  # the generator's draw of a ring
    tr = TruthEffects(
        rebound_torque_Nm=0.004,
        rebound_decay_s=ring["decay_s"],
        rebound_freq_hz=ring["freq_hz"],
        rebound_phase_rad=ring["phase_rad"],
        rebound_damping_power=ring["damping_power"],
    )
    assert RINGING_FREQ_HZ[0] <= tr.rebound_freq_hz <= RINGING_FREQ_HZ[1]
    assert tr.rebound_damping_power != 1.0
    flick = TruthFlick(5.0, (0.09, 0.04, 0.0), 0.2, 0.03)
    dyn = TruthDynamics(TruthBoard(0.3, 0.12, 0.3, tr), flick)
    s = np.linspace(0.0, 3 * tr.rebound_decay_s, 150)
    y = np.zeros(7)
    y[0] = 1.0
    tau = np.array([dyn.accel(flick.end_s + si, y)[0][0] for si in s]) * dyn.inertia[0, 0]
    # the truth's torque rings (many sign changes), and no exponential envelope reproduces it to
    # 0.1 % of its peak (RMS)
    assert np.sum(np.diff(np.sign(tau)) != 0) >= 3
    fit = damped_sine_fit(s, tau / np.max(np.abs(tau)), max_hz=80.0)
    assert fit.cost > (1e-3) ** 2 * len(s)


@pytest.mark.study
def test_a_fit_of_a_ringing_deck_chooses_the_ringing_form_and_its_frequency() -> None:
    from kickflip.planner.fit import FitSession

    case = draw_case(2, ("rebound",), variant="ringing_rebound")
    s = FitSession(case.recording, case.experiment, "rigid", ipopt={"max_iter": 60})
    r = s.fit(("rebound",), strict=False)
    assert r.forms["rebound"].startswith("ringing")
    assert r.params["rebound.freq_hz"] == pytest.approx(case.truth.rebound_freq_hz, rel=0.03)
    assert r.chi2 < 1.5 < s.base().chi2


def test_a_heavily_damped_deck_mode_is_the_ringing_form_when_it_swings_back_in_the_recording() -> None:
    from kickflip.dynamics.effect_library import RING_MIN_PHASE_PER_DECAY

    reb = EFFECTS["rebound"]
    # a deck mode of damping ratio near 1: 2 pi f decay well below RING_MIN_PHASE_PER_DECAY
    damped = {"rebound.torque_Nm": -0.003, "rebound.decay_s": 0.05, "rebound.freq_hz": 1.8}
    damped |= {"rebound.sine_Nm": 0.0005}
    assert 2 * np.pi * 1.8 * 0.05 < RING_MIN_PHASE_PER_DECAY
    assert reb.form_of(damped) == "ringing"
    assert reb.describe_form(damped) == "ringing, heavily damped, 1.8 Hz, decay 50 ms"
    # half a cycle (0.28 s at 1.8 Hz) must fall within the recording after the flick end
    assert reb.form_admissible("ringing", damped, 0.3)
    assert not reb.form_admissible("ringing", damped, 0.2)
    lively = {**damped, "rebound.freq_hz": 38.0}
    assert reb.describe_form(lively) == "ringing, 38 Hz, decay 20 1/s"


def test_a_ringing_rebound_frees_the_flick_end_and_its_plain_decay_holds_it() -> None:
    from kickflip.planner.fit.forms import rings_from_flick_end

    held = {n: 0.0 for n in EFFECTS["rebound"].forms["decaying"]}
    # the ring's onset impulse identifies the onset time: freed in the ringing form only
    assert rings_from_flick_end(("rebound",), {})
    assert rings_from_flick_end(("rebound", "gyro_scale"), {"gyro_scale.kx": 0.0})
    assert not rings_from_flick_end(("rebound",), held)
    assert not rings_from_flick_end(("gyro_scale", "inertia"), {})
