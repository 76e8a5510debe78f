"""Effects are objects in a registry: a new effect, defined in this file only, is simulated and
fitted back through the normal fit, and leaves nothing behind once its registry block ends."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from kickflip.dynamics.effect import DynamicsContext, Effect, Param
from kickflip.dynamics.effects import (
    EFFECT_NAMES,
    EFFECTS,
    LAYOUT,
    EffectRegistry,
    extra_effects,
    parse_effects,
    registry,
)
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.model import get_model
from kickflip.dynamics.simulate import simulate
from kickflip.planner.diagnosis.confounding import separating_measurement
from kickflip.planner.fit import fit_recording
from kickflip.testing.synthetic import synthetic_case

ISOLATED_BY = "a spin of the board on a low-friction bearing, its roll rate decaying untouched"


class RollDamping(Effect):
    """A test effect: viscous damping of the roll rate, ``tau_x = -c w_x``."""

    name = "roll_damping"
    channel = "torque"
    summary = "viscous damping of the roll rate"
    description = "a roll torque proportional to the roll rate: tau_x = -c_Nms * w_x"
    params = (
        Param("roll_damping.c_Nms", "N m s", 0.0, 0.0, 1e-3, 1e-5, "damping coefficient", typical=3e-5),
    )
    isolated_by = ISOLATED_BY

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        return ca.vertcat(-ctx.theta["roll_damping.c_Nms"] * ctx.omega_rps[0], 0, 0)


@pytest.fixture
def damping():
    """The registry with RollDamping, for one test only."""
    with extra_effects(RollDamping()) as reg:
        yield reg


def test_registry_lists_the_library_with_one_line_descriptions():
    described = dict(registry().describe())
    assert tuple(described) == EFFECT_NAMES == tuple(EFFECTS)
    assert all(0 < len(line) <= 80 and "\n" not in line for line in described.values())
    # the layout: base parameters, then every effect's, in registry order
    names = [n for e in registry().effects() for n in e.param_names]
    assert list(LAYOUT.names[-len(names) :]) == names


def test_a_registered_effect_extends_theta_and_leaves_no_trace():
    size, model = LAYOUT.size, get_model("rigid")
    with extra_effects(RollDamping()):
        assert LAYOUT.size == size + 1 and LAYOUT.names[-1] == "roll_damping.c_Nms"
        assert parse_effects("rebound,roll_damping") == ("rebound", "roll_damping")
        inner = get_model("rigid")
        assert inner is not model and inner.ode.size1_in(3) == size + 1
        assert get_model("rigid") is inner  # built once per registry
    assert LAYOUT.size == size and "roll_damping" not in EFFECTS
    assert get_model("rigid") is model and model.ode.size1_in(3) == size
    with pytest.raises(InputError, match="unknown effect 'roll_damping'"):
        parse_effects("roll_damping")


def test_registry_rejects_malformed_effects():
    class Misnamed(RollDamping):
        name = "damping"  # its parameter is still named roll_damping.*

    with pytest.raises(ValueError, match="must be named 'damping"):
        EffectRegistry([Misnamed()])
    with pytest.raises(ValueError, match="registered twice"):
        registry().with_effects(RollDamping(), RollDamping())

    class NoChannel(RollDamping):
        channel = "magic"

    with pytest.raises(ValueError, match="channel 'magic'"):
        registry().with_effects(NoChannel())

    class Bare(Effect):
        name = "bare"

    with pytest.raises(ValueError, match="does not set channel, summary, description, params"):
        registry().with_effects(Bare())


@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_the_term_enters_eulers_equations(damping, model):
    m = get_model(model)
    nx, roll_rate = m.nx, m.state_names.index("p")
    rng = np.random.default_rng(3)
    x = rng.normal(size=nx)
    if model == "rigid":
        x[:4] /= np.linalg.norm(x[:4])
    wx = 12.0
    x[roll_rate] = wx
    theta0 = LAYOUT.vector()
    c = 4e-5
    theta1 = LAYOUT.vector({"roll_damping.c_Nms": c})
    d0 = np.asarray(m.ode(x, 2.0, 0.01, theta0)).ravel()
    d1 = np.asarray(m.ode(x, 2.0, 0.01, theta1)).ravel()
    ix = theta0[LAYOUT.index["inertia_x_kgm2"]]
    expected = np.zeros(nx)
    expected[roll_rate] = -c * wx / ix
    np.testing.assert_allclose(d1 - d0, expected, rtol=1e-12, atol=1e-12)


def test_neutral_effect_changes_nothing(damping):
    """At its neutral value the new term vanishes: the library's trajectory, to the last bit."""
    exp = default_experiment()
    inside = simulate(exp, effects=("rebound",))
    with extra_effects():  # the library alone
        outside = simulate(exp, effects=("rebound",))
    np.testing.assert_array_equal(inside.rates_dps, outside.rates_dps)
    damped = simulate(exp, effects=("rebound", "roll_damping"))  # its typical size
    assert damped.rates_dps[-1, 0] - inside.rates_dps[-1, 0] > 1.0  # less roll rate (negative), deg/s


def test_confounding_report_uses_the_effects_own_measurement(damping):
    assert separating_measurement("roll_damping", "rebound") == ISOLATED_BY
    assert separating_measurement("air_drag", "roll_damping") == ISOLATED_BY
    # a sensor effect's isolating measurement ranks before an effect that sets no rank
    assert separating_measurement("roll_damping", "gyro_scale") == EFFECTS["gyro_scale"].isolated_by


@pytest.mark.slow
def test_new_effect_is_simulated_and_fitted_back(damping, monkeypatch):
    """Simulated through the recorder with a drawn damping, the normal fit finds it within 3 SE."""
    monkeypatch.setenv("KICKFLIP_COMPILE", "0")  # CasADi's own Jacobian: same numbers, no C compile
    rng = np.random.default_rng(20261217)
    truth = float(rng.uniform(1.5e-5, 6e-5))
    case = synthetic_case(31, ("roll_damping",), values={"roll_damping.c_Nms": truth})
    r = fit_recording(case.recording, case.experiment, ("roll_damping",))
    est, se = r.params["roll_damping.c_Nms"], r.stderr["roll_damping.c_Nms"]
    assert np.isfinite(se) and 0 < se < 0.2 * truth, (truth, est, se)
    assert abs(est - truth) <= 3 * se, (truth, est, se)
    # the right effect explains the recording down to the noise (the base model's force scale takes
    # up part of a damping, so its residual is only a few times the noise)
    assert r.chi2 < 3.0 and r.rms_dps < 0.75 * r.baseline_rms_dps, (r.rms_dps, r.baseline_rms_dps, r.chi2)
