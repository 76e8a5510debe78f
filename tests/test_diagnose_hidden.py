"""Hide an effect in a synthetic recording, require `diagnose` to find exactly it.

Every case comes from `kickflip.testing.hidden_effects.draw_case` (seeded, so CI is
deterministic): an independent SciPy truth with effect shapes that are not the
fitted candidates' (rebound as a damped ring, friction falling from static to
kinetic, drag with exponent 1.85, inertia from two point masses, flick as a
smooth pulse), recorded through the MPU6050 model, sized 3-10x the per-sample
noise in the effect's own signature.  Each test asserts the EXACT set of
causes: a missing cause and a false one both fail.  The benchmark
(`benchmarks/diagnosis.py`) runs 108 fresh cases, 9 seeds per effect; here,
within the test budget: a null, every effect once, a pair and a confounded pair
(a recording that ends 30 ms after the flick); a second null, a second confounded pair and the
paper baseline are `study` tests (``python -m pytest -m study``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from kickflip.planner.diagnosis import diagnose
from kickflip.testing.hidden_effects import draw_case


def _diagnose(case, baseline: str = "rigid"):
    return diagnose(case.recording, case.experiment, baseline)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [21, pytest.param(22, marks=pytest.mark.study)])
def test_null_recording_names_no_cause(seed: int) -> None:
    case = draw_case(seed, ())
    d = _diagnose(case)
    assert d.causes == ()
    assert d.not_identifiable == ()
    # the base model fits to within the noise: the reduced chi-square is at the floor
    assert d.base_chi2 <= d.rule.floor_chi2
    assert d.gain == 0.0


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed, effect",
    [
        (22, "air_drag"),
        (22, "inertia"),
        (22, "force_lag"),
        (21, "table_contact"),
        (21, "rebound"),
        (21, "toe_friction"),
        (22, "gyro_scale"),
        (21, "gyro_misalignment"),
    ],
)
def test_single_hidden_effect_is_found_exactly(seed: int, effect: str) -> None:
    case = draw_case(seed, (effect,))
    d = _diagnose(case)
    assert d.causes == (effect,), case.describe()
    assert d.not_identifiable == ()
    # the extended model explains the misfit: its reduced chi-square is near the floor (the effect
    # shapes differ from the candidates', so not exactly 1) and far below the base model's
    assert d.extended_chi2 < 3.0 < d.base_chi2
    assert d.gain > 0.3


@pytest.mark.slow
def test_a_pair_of_hidden_effects_is_found_exactly() -> None:
    case = draw_case(23, ("table_contact", "toe_friction"))
    d = _diagnose(case)
    assert set(d.causes) == {"table_contact", "toe_friction"}, case.describe()
    assert d.not_identifiable == ()


@pytest.mark.slow
def test_a_force_lag_beside_a_sensor_error_is_found() -> None:
    # the lag is a shift of the force record, as the base model's force.shift_s is: every fit with
    # it has an infinite marginal standard error, which must not stop the pair from being named
    case = draw_case(200401, ("force_lag", "gyro_scale"))
    d = _diagnose(case)
    assert set(d.causes) == {"force_lag", "gyro_scale"}, case.describe()
    assert d.extended_chi2 < d.rule.floor_chi2


def _ends_after_flick(case, flight_s: float):
    """The case's recording cut ``flight_s`` after the flick (the logger stopped in flight)."""
    rec = case.recording
    k = int(np.searchsorted(rec.time_s, case.flick.start_s + case.flick.duration_s + flight_s))
    cut = {f: getattr(rec, f)[:k] for f in ("time_s", "acc_g", "gyro_dps", "gyro_saturated", "acc_saturated")}
    return replace(rec, **cut, force_N=None if rec.force_N is None else rec.force_N[:k])


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed, effect, variant, mimic, words",
    [
        # toe friction (yaw torque during the flick, proportional to the force) against a gyro
        # misalignment (the roll rate, which follows the same impulse, leaking into yaw)
        (31, "toe_friction", None, "gyro_misalignment", ("different point", "turntable")),
        # roll-only drag against a slowly decaying rebound: a near-constant roll deceleration
        pytest.param(33, "air_drag", "roll_drag", "rebound", ("strength", "flight"), marks=pytest.mark.study),
    ],
)
def test_confounded_pair_is_reported_not_identifiable_with_what_to_collect(
    seed: int, effect: str, variant: str | None, mimic: str, words: tuple[str, ...]
) -> None:
    # a recording that ends 30 ms after the flick: the two effects' signatures are collinear there
    # (cosine > 0.99, benchmarks/diagnosis.py), so the data cannot tell which one acts
    case = draw_case(seed, (effect,), variant=variant, size_x_noise=(3.0, 5.0))
    d = diagnose(_ends_after_flick(case, 0.03), case.experiment, "rigid")
    assert d.causes == ()  # not picked at random
    assert len(d.not_identifiable) == 1
    c = d.not_identifiable[0]
    assert set(c.effects) == {effect, mimic}
    assert abs(c.score_difference) < d.rule.confound_margin
    assert all(w in c.collect for w in words)
    js = d.to_json()["not_identifiable"][0]
    assert set(js["effects"]) == {effect, mimic} and js["collect"] == c.collect


@pytest.mark.study
def test_paper_baseline_names_the_gyroscopic_coupling_on_rigid_body_data() -> None:
    case = draw_case(42, ())  # rigid-body truth, no effect: the paper model lacks only w x Iw
    d = _diagnose(case, "paper")
    assert d.causes == ("gyroscopic_coupling",)
    # its errors are in pitch and yaw (roll is nearly decoupled during the flick)
    fl = d.base_misfit.x_noise["free_flight"]
    assert max(fl["y"], fl["z"]) > 10 * max(1.0, fl["x"] / 10)
    assert d.extended_params["gyroscopic_coupling.gain"] == pytest.approx(1.0, abs=0.1)
