"""The explicit constraint Jacobian of the fit NLP (`planner.fit.shooting`) equals CasADi's own.

The candidate search of `kickflip diagnose` runs dozens of fits per recording; their constraint
Jacobian is assembled from one compiled shooting-interval function instead of CasADi's automatic
differentiation of the mapped integrator (and its gaps, objective gradient and Gauss-Newton Hessian
from compiled interval and gyro functions; each fit's residual Jacobian from the same compiled
functions).  A wrong block (a missed chain-rule term through the
force nuisances or the moving knots of the flick end) would silently change every fit, so it is
compared entry by entry with CasADi's Jacobian of the same NLP at random points.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import kickflip.planner.fit.problem as problem
from kickflip.planner.fit import FitSession
from kickflip.sensing.data import load_lab
from kickflip.testing.hidden_effects import draw_case


def _sessions(rec, exp, model: str):
    fast = FitSession(rec, exp, model)
    if fast._interval_jac is None:
        pytest.skip("no C compiler: the NLP uses CasADi's own Jacobian (nothing to compare)")
    orig = problem.compiled_interval_jacobian
    problem.compiled_interval_jacobian = lambda *_a: None
    try:
        ref = FitSession(rec, exp, model)
    finally:
        problem.compiled_interval_jacobian = orig
    return fast, ref


def _compare(fast: FitSession, ref: FitSession, free_names: list[str], seed: int) -> None:
    free = [fast.z_layout.index(n) for n in free_names]
    nz, n_free = fast.z_layout.size, len(free)
    nlp = fast._solver_for(n_free)
    jac_fast = nlp.solver.get_function("nlp_jac_g")
    jac_ref = ref._solver_for(n_free).solver.get_function("nlp_jac_g")
    rng = np.random.default_rng(seed)
    z0, lo, hi = fast._z_bounds(set(free_names), {})
    # a point away from the data: perturbed measured-rate nodes, parameters inside their bounds
    nodes = fast._initial_nodes(z0) + 0.02 * rng.normal(size=fast._n_x)
    zf = np.array([rng.uniform(lo[i], hi[i]) if np.isfinite(hi[i] - lo[i]) else z0[i] for i in free])
    select = np.zeros((nz, n_free))
    select[free, np.arange(n_free)] = 1.0
    z_fixed = z0.copy()
    z_fixed[free] = 0.0
    w = nlp.variables.pack(nodes=nodes, free=zf)
    p = nlp.params.pack(objective_scale=1.0, z_fixed=z_fixed, select=select)
    g_f, j_f = (np.asarray(ca.densify(v)) for v in jac_fast(w, p))
    g_r, j_r = (np.asarray(ca.densify(v)) for v in jac_ref(w, p))
    assert np.all(np.isfinite(j_r)) and np.abs(j_r).max() > 0
    # the same derivative formulas in double precision, summed in another order: the entries
    # agree to rounding (~1e-13 relative to the largest); 1e-9 leaves room, a wrong term does not
    scale = np.abs(j_r).max()
    assert np.abs(j_f - j_r).max() <= 1e-9 * scale
    assert np.abs(g_f - g_r).max() <= 1e-9 * max(1.0, np.abs(g_r).max())
    # the compiled gaps, objective gradient and Gauss-Newton Hessian equal CasADi's own too
    ref_nlp = ref._solver_for(n_free).solver
    assert fast.has_native_terms and not ref.has_native_terms
    for name, args in (("nlp_g", (w, p)), ("nlp_grad_f", (w, p)), ("nlp_hess_l", (w, p, 1.0, 0.0 * g_r))):
        out_f = nlp.solver.get_function(name).call(list(args))
        out_r = ref_nlp.get_function(name).call(list(args))
        for a, b in zip(out_f, out_r, strict=True):
            a, b = np.asarray(ca.densify(a)), np.asarray(ca.densify(b))
            assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(b).max()), name
    # the single-shooting residual Jacobian of every fit's result (its standard errors), by the
    # chain rule along the compiled intervals, equals CasADi's AD through every substep
    z = z_fixed + select @ zf
    _, states = fast._simulate(*fast._split(z))
    j_chain = fast._shooting_jacobian(z, np.asarray(states))
    j_ad = np.asarray(ref._jacobian(*ref._split(z))[0])
    assert np.abs(j_ad).max() > 0 and np.abs(j_chain - j_ad).max() <= 1e-9 * np.abs(j_ad).max()


@pytest.mark.slow
def test_pulse_force_recording_paper_model() -> None:
    # without a force column the flick is the experiment's pulse, its magnitude a nuisance
    case = draw_case(22, ("toe_friction",))
    rec = replace(case.recording, force_N=None)
    # the pulse's chain rule is the same for both models: the paper model here (one parameter more,
    # the gyroscopic coupling's gain), the rigid model's interval on a force record below
    for model in ("paper",):
        fast, ref = _sessions(rec, case.experiment, model)
        free = ["toe_friction.mu", "rebound.torque_Nm", "rebound.decay_s", "force_lag.lag_s", "pulse.force_N"]
        free += ["gyro_scale.kx", "inertia.scale_x"]
        if model == "paper":
            free.append("gyroscopic_coupling.gain")
        _compare(fast, ref, free, seed=1)


def test_force_record_with_the_flick_end_free() -> None:
    # the flick end moves integration knots (t0, h of one interval depend on it): every chain-rule
    # path of the interval inputs is exercised
    rec, exp = load_lab("flip-5N")
    fast, ref = _sessions(rec, exp, "rigid")
    free = ["force.scale", "force.shift_s", "force.end_s", "rebound.torque_Nm", "rebound.decay_s"]
    free += ["force_lag.lag_s", "table_contact.release_s", "air_drag.cx_Nms2", "gyro_misalignment.rx_rad"]
    _compare(fast, ref, free, seed=2)
