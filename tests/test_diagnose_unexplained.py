"""Diagnoses of a ringing deck and of an effect the library lacks.

Hidden cases from `kickflip.testing.hidden_effects.draw_case` (seeded): a ringing deck
(``variant="ringing_rebound"``: a stretched-exponential damping law and a random phase, not the
tool's form) must be named ``rebound`` in its ringing form; an effect whose candidate is taken
out of the library must be reported as unexplained on the axis and at the frequency of its
truth; a null recording stays "fits to within the noise".
"""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.planner.diagnosis import candidates_for, diagnose
from kickflip.planner.diagnosis.unexplained import describe_unexplained
from kickflip.testing.hidden_effects import draw_case


@pytest.mark.study
def test_a_ringing_deck_is_named_rebound_in_its_ringing_form() -> None:
    case = draw_case(3, ("rebound",), variant="ringing_rebound")
    d = diagnose(case.recording, case.experiment, "rigid")
    assert d.causes == ("rebound",), case.describe()
    assert d.not_identifiable == ()
    assert d.forms["rebound"].startswith("ringing")
    assert d.extended_params["rebound.freq_hz"] == pytest.approx(case.truth.rebound_freq_hz, rel=0.03)
    assert d.named_causes()[0].startswith("rebound (ringing, ")
    assert d.to_json()["forms"] == {"rebound": d.forms["rebound"]}


@pytest.mark.study
def test_a_ringing_deck_outside_the_library_is_described_as_unexplained() -> None:
    case = draw_case(1, ("rebound",), variant="ringing_rebound")
    others = tuple(c for c in candidates_for("rigid") if c != "rebound")
    d = diagnose(case.recording, case.experiment, "rigid", candidates=others)
    left = d.unexplained
    assert left.above_noise
    worst = left.axes[0]
    # the roll axis rings at the truth's frequency after the flick, and the report says the
    # library lacks it
    assert worst.axis == "x"
    assert worst.phase in ("contact", "free_flight")
    assert worst.freq_hz == pytest.approx(case.truth.rebound_freq_hz, rel=0.05)
    assert worst.torque_form is not None and worst.torque_form.name == "damped_sine"
    assert "no candidate in the library explains the misfit" in left.summary()
    js = d.to_json()["unexplained"]
    assert js["axes"][0]["axis"] == "x" and js["above_noise"] is True


@pytest.mark.study
def test_a_null_recording_fits_to_within_the_noise() -> None:
    case = draw_case(24, ())
    d = diagnose(case.recording, case.experiment, "rigid")
    assert d.causes == ()
    assert not d.unexplained.above_noise and d.unexplained.axes == ()
    assert d.unexplained.summary() == "fits to within the noise"
    assert all(w.white for w in d.unexplained.whiteness.values())


def _drag_left(seed: int):
    """`describe_unexplained` of a rate residual made by a missing torque -c sign(w)|w|^1.85 on a
    spinning roll axis, with noise (flick, rates, sample rate and size drawn at random)."""
    rng = np.random.default_rng(seed)
    fs = float(rng.choice([200.0, 400.0]))
    t = np.arange(0.0, 0.45, 1 / fs)
    end = float(rng.uniform(0.03, 0.045))
    peak = float(rng.uniform(15.0, 40.0))  # rad/s
    w = peak * np.clip(t / end, 0, 1) * np.exp(-np.clip(t - end, 0, None) / 0.8)
    inertia, c = 3.6e-4, float(rng.uniform(1e-6, 3e-6))
    tau = -c * np.sign(w) * np.abs(w) ** 1.85
    resid = np.concatenate([[0.0], np.cumsum(0.5 * (tau[1:] + tau[:-1]) * np.diff(t))]) / inertia
    noise = np.radians(0.2)
    z = np.zeros((len(t), 3))
    z[:, 0] = np.degrees(resid + rng.normal(0, noise, len(t)))
    z[:, 1:] = np.degrees(rng.normal(0, noise, (len(t), 2)))
    meas = np.zeros_like(z)
    meas[:, 0] = np.degrees(w)
    sig = np.full_like(z, np.degrees(noise))
    inertias = {"x": inertia, "y": 1.0, "z": 1.0}
    left = describe_unexplained(
        t, z, sig, meas, np.full(3, np.degrees(noise)), (0.0, end, end), 2.0, inertias
    )
    return left, t, z, meas


@pytest.mark.parametrize("seed", [5, 6])
def test_a_power_law_drag_left_in_a_residual_comes_out_with_its_exponent(seed: int) -> None:
    left, *_ = _drag_left(seed)
    assert left.above_noise and [a.axis for a in left.axes] == ["x"]
    form = left.axes[0].torque_form
    assert form.name == "power_law"
    assert form.params["p"] == pytest.approx(1.85, abs=0.1)


def test_the_diagnosis_figure_says_what_remains_unexplained() -> None:
    from types import SimpleNamespace

    from kickflip.planner.diagnosis.scoring import SelectionRule
    from kickflip.planner.plots.diagnose import diagnosis_figure

    left, t, z, meas = _drag_left(5)
    d = SimpleNamespace(
        source="<drag>",
        baseline="rigid",
        causes=(),
        baseline_rms_dps=1.0,
        extended_rms_dps=1.0,
        gain=0.0,
        noise_dps=0.2,
        noise_per_axis_dps=(0.2, 0.2, 0.2),
        candidates=(SimpleNamespace(effect="rebound", rms_dps=1.0, score=-3.0, round_scores=(-3.0,)),),
        not_identifiable=(),
        rounds=[],
        rule=SelectionRule(),
        time_s=t,
        measured_dps=meas,
        base_dps=meas + z,
        extended_dps=meas + z,
        phases_s=(0.0, 0.03, 0.03),
        unexplained=left,
    )
    texts = " ".join(x.get_text() for x in diagnosis_figure(d).texts)
    assert "no candidate in the library explains the misfit" in texts
    assert "axis x:" in texts and "power law" in texts
