"""The planner's forward-sensitivity flight against CasADi's own derivatives of the flight."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from kickflip.dynamics.effects import typical_values
from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.plan import functions as plan_functions
from kickflip.planner.plan.nlp import PlanNLP
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.variables import PLAN, with_values


@pytest.mark.parametrize(
    ("model", "effects", "dirs"),
    [
        ("rigid", (), PLAN.names),
        ("paper", (), PLAN.names),
        # some directions only (the NLP's free variables), and effects that act before the flick
        # ends (the pre-flick steps then keep their sensitivities)
        ("rigid", ("rebound", "table_contact", "air_drag"), ("force_N", "tilt_x", "tilt_y", "duration_s")),
    ],
)
def test_sensitivities_are_the_derivatives_of_the_flight(model, effects, dirs):
    # both are exact derivatives of the same RK4 recursion: they agree to rounding (1e-9 relative
    # leaves room for the different summation order over ~130 steps)
    exp = default_experiment()
    values = {}
    for e in effects:
        values.update(typical_values(e, exp.flick.end_s))
    pr = PlanProblem(exp, model, vary=("force", "point", "direction", "duration"), values=values)
    st = pr.structure
    assert st.neutral == (not effects)
    z = with_values(pr.nominal(), {"force_N": 5.3, "tilt_x": 0.25, "tilt_y": -0.3, "duration_s": 0.031})
    roll, measure, droll, dmeasure = plan_functions.sensitivity_function(st, dirs)(z, pr.flight_p)
    zs = PLAN.symbol("z")
    r, m, _ = plan_functions.flight_function(st)(zs, pr.flight_p)
    cols = [PLAN.index(n) for n in dirs]
    ref_fn = ca.Function("ref", [zs], [r, m, ca.jacobian(r, zs)[:, cols], ca.jacobian(m, zs)[:, cols]])
    ref = ref_fn(z)
    mine = (roll, measure, droll.T, dmeasure.T)
    for a, b in zip(mine, ref, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.max(np.abs(b)))


@pytest.mark.parametrize("objective", ["peak-pitch", "pitch-at-target"])
def test_constraint_jacobian_from_sensitivities_matches_casadis(objective):
    pr = PlanProblem(default_experiment(), "rigid", objective=objective)
    nlp = PlanNLP(pr)
    z = pr.nominal()
    for n_active in (0, nlp.n_active):
        ns = nlp._structure(n_active if objective == "peak-pitch" else 0)
        nlp_dict, _, _ = plan_functions._nlp(ns)
        x, p = nlp_dict["x"], nlp_dict["p"]
        ref = ca.Function("ref", [x, p], [nlp_dict["g"], ca.jacobian(nlp_dict["g"], x)])
        mine = plan_functions._jac_g_function(ns, ref.sparsity_out(1))
        free = pr.free_index
        xv = ns.variables.pack(free=z[free] / plan_functions.VAR_SCALE[free], zeta=0.4)
        pitch = np.abs(pr.evaluate(z)["pitch_deg"][pr.flight_start_knot :])
        pv = nlp._params(nlp._select(pitch) if ns.n_active else None)
        for a, b in zip(mine(xv, pv), ref(xv, pv), strict=True):
            a, b = np.asarray(ca.densify(a)), np.asarray(ca.densify(b))
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.max(np.abs(b)))
