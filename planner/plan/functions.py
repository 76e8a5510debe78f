"""The planning problem's CasADi functions: built once per problem *structure*, compiled, cached.

Every number of a `PlanProblem` (board mass and inertia, initial attitude,
effect values, flick start, target time and roll, the fixed decision values,
the cone) enters these functions as a parameter vector ``p``, so a function
depends only on the problem's `Structure`: the model, the step counts
(before, inside and after the flick) and whether every effect is neutral; the
NLP also on the free variables and the objective.  A new problem with the same
structure (another board, another target roll, another calibration of the same
effects, ...) reuses the functions already built in this process, and the
compiled library on disk (`dynamics.compiled`) in a new process.

Compiled (default, when a C compiler works; ``KICKFLIP_COMPILE=0`` turns it
off): the flight and the batch summary, and the NLP's objective/constraints,
objective gradient and constraint Jacobian handed to the SQP and IPOPT (IPOPT: L-BFGS Hessian;
the exact one's C is ~1.5 MB and takes ~20 s to compile, and with it IPOPT took
fewer iterations but longer, 1.5-3x, each Hessian costing 1.8 ms: measured).  The constraint
Jacobian comes from `sensitivity_function`: the flight with its forward
sensitivities to the free plan values carried step by step (the RK4 step's
variational equations in SX, force-free on the steps without flick force), one
sweep that shares the nominal work among the directions: 0.1 ms per Jacobian
against 0.46 ms for CasADi's directional derivatives of the flight (one sweep
per direction).  The trajectory is a ``mapaccum`` of the one model's step, so
the C is a loop the size of one step and its derivative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import cache_dir, cached_compile_all, cached_compile_groups, compiling_enabled
from kickflip.dynamics.effects import LAYOUT, registry_cache
from kickflip.dynamics.integrators import neutral_step, trajectory_function
from kickflip.dynamics.model import get_model

#: typical sizes of the decision variables (N, m, m, 1, 1, s), for scaling inside IPOPT
VAR_SCALE = np.array([5.0, 0.05, 0.05, 0.3, 0.3, 0.02])
#: roll constraint tolerance handed to IPOPT, rad (1e-6 rad = 6e-5 deg)
ROLL_TOL_RAD = 1e-6
#: IPOPT settings shared by the compiled and the interpreted solver
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-8,
    "ipopt.constr_viol_tol": ROLL_TOL_RAD,
    "ipopt.mu_strategy": "monotone",
    # a tiny KKT system: skip the residual checks of the step (well conditioned: same iterates),
    # and 3 L-BFGS pairs (fewer back-solves per iteration, the same iteration counts: measured)
    "ipopt.fast_step_computation": "yes",
    "ipopt.limited_memory_max_history": 3,
    # L-BFGS initial Hessian 0.03 I on the scaled variables instead of the secant scalar: longer
    # first steps; 20 % fewer iterations from the screened starts, same optima (measured)
    "ipopt.limited_memory_initialization": "constant",
    "ipopt.limited_memory_init_val": 0.03,
}
#: a restart from a point near the solution (a re-selection of the active knots): start the
#: barrier parameter small and keep the start inside its bounds, so IPOPT does not first walk away
WARM_OPTIONS = {"ipopt.mu_init": 1e-6, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}


@dataclass(frozen=True)
class Structure:
    """What a planning function depends on besides its parameters."""

    model: str
    steps: tuple[int, int, int]
    neutral: bool

    @property
    def n_steps(self) -> int:
        return sum(self.steps)

    @property
    def n_params(self) -> int:
        return LAYOUT.size + get_model(self.model).nx + 2


def flight_params(theta_base: np.ndarray, x0: np.ndarray, start_s: float, target_s: float) -> np.ndarray:
    """The flight's parameter vector: nominal theta, initial state, flick start (s), target time (s)."""
    return np.concatenate([np.asarray(theta_base, float), np.asarray(x0, float), [start_s, target_s]])


@registry_cache(maxsize=32)
def flight_function(st: Structure) -> ca.Function:
    """``flight(z (6), p) -> (roll (1 x N+1) rad unwrapped, pitch_sin (1 x N+1), pitch (1 x N+1) rad)``.

    Knots: ``n_pre`` equal steps from 0 to the flick start, ``n_flick`` over
    the flick (their size is the duration ``z[5]``), ``n_post`` from the flick
    end to the target time.  ``pitch_sin`` is sin(pitch) for the rigid model
    and the pitch itself for the paper model (see `planner.plan.problem` for
    the smooth unwrapped roll).  MX: symbolic-callable inside the NLP.
    """
    model = get_model(st.model)
    nx = model.nx
    z = ca.MX.sym("z", 6)
    p = ca.MX.sym("p", st.n_params)
    th, x0 = p[: LAYOUT.size], p[LAYOUT.size : LAYOUT.size + nx]
    start, target = p[st.n_params - 2], p[st.n_params - 1]
    force, dur = z[0], z[5]
    theta = _theta_of(z, th, start)
    n_pre, n_flick, n_post = st.steps
    end = start + dur
    t0_parts, h_parts = [], []
    if n_pre:
        t0_parts.append(start * ca.DM(np.arange(n_pre) / n_pre).T)
        h_parts.append(ca.repmat(start / n_pre, 1, n_pre))
    t0_parts.append(start + dur * ca.DM(np.arange(n_flick) / n_flick).T)
    h_parts.append(ca.repmat(dur / n_flick, 1, n_flick))
    t0_parts.append(end + (target - end) * ca.DM(np.arange(n_post) / n_post).T)
    h_parts.append(ca.repmat((target - end) / n_post, 1, n_post))
    t0, h = ca.horzcat(*t0_parts), ca.horzcat(*h_parts)
    pattern = np.zeros((3, st.n_steps))
    pattern[:, n_pre : n_pre + n_flick] = 1.0
    traj = trajectory_function(st.model, st.n_steps, neutral_effects=st.neutral)
    xs = ca.horzcat(x0, traj(x0, ca.DM(pattern), t0, h, theta, force))
    if st.model == "paper":
        roll, measure = xs[0, :], xs[1, :]
        pitch = measure
    else:
        w, qx, qy, qz = xs[0, :], xs[1, :], xs[2, :], xs[3, :]
        s = 2 * (w * qx + qy * qz)
        c = 1 - 2 * (qx**2 + qy**2)
        s0, c0, s1, c1 = s[:, :-1], c[:, :-1], s[:, 1:], c[:, 1:]
        ds = ca.atan2(s1 * c0 - c1 * s0, c1 * c0 + s1 * s0)
        roll0 = ca.atan2(s[0, 0], c[0, 0])
        roll = ca.horzcat(roll0, roll0 + ca.cumsum(ds, 1))
        measure = ca.fmin(1.0, ca.fmax(-1.0, 2 * (w * qy - qx * qz)))
        pitch = ca.asin(measure)
    return ca.Function(
        "plan_flight", [z, p], [roll, measure, pitch], ["z", "p"], ["roll", "pitch_sin", "pitch"]
    )


@registry_cache(maxsize=32)
def _summary_function_cached(st: Structure) -> ca.Function:
    """``summary(z, p) -> (roll at target rad, peak |measure| from the flick start, measure at target)``."""
    z = ca.MX.sym("z", 6)
    p = ca.MX.sym("p", st.n_params)
    roll, measure, _ = flight_function(st)(z, p)
    k0 = st.steps[0]
    out = ca.vertcat(roll[0, -1], ca.mmax(ca.fabs(measure[0, k0:])), measure[0, -1])
    return ca.Function("plan_summary", [z, p], [out], ["z", "p"], ["s"])


def simulation_functions(st: Structure, compiled: bool) -> tuple[ca.Function, ca.Function]:
    """(flight, summary) of `flight_function` / the summary, compiled through the disk cache or not."""
    fns = [flight_function(st), _summary_function_cached(st)]
    if compiled:
        fns = cached_compile_all(fns, prefix=f"kickflip_sim_{st.model}")
    return fns[0], fns[1]


def batch_summary(st: Structure, batch: int, compiled: bool) -> ca.Function:
    """``f(Z (6 x batch), P (n_p x batch)) -> S (3 x batch)`` on two threads."""
    return _thread_map(simulation_functions(st, compiled)[1], batch)


@lru_cache(maxsize=64)
def _thread_map(summary: ca.Function, batch: int) -> ca.Function:
    """``summary`` over ``batch`` columns on two threads, made once per (compiled or not) Function."""
    return summary.map(batch, "thread", 2)


def use_compiled(requested: bool = True) -> bool:
    """Compile when asked and enabled (``KICKFLIP_COMPILE``)."""
    return bool(requested) and compiling_enabled()


# ---------------------------------------------------------------------------------------------- NLP
@dataclass(frozen=True)
class NlpStructure:
    """``n_active`` > 0: the peak epigraph on that many selected knots (a 0/1 selection matrix in
    the parameters) instead of every knot; see `planner.plan.nlp`."""

    structure: Structure
    free: tuple[int, ...]
    objective: str
    cone: bool
    n_active: int = 0

    @property
    def n_knots(self) -> int:
        """Knots of the peak epigraph: flick start to target time."""
        return self.structure.n_steps + 1 - self.structure.steps[0]

    @property
    def n_measure(self) -> int:
        """Epigraph constraints per side."""
        if self.objective == "pitch-at-target":
            return 1
        return self.n_active if self.n_active else self.n_knots


def nlp_params(
    flight_p: np.ndarray,
    nominal: np.ndarray,
    target_roll_deg: float,
    tan_cone: float,
    select: np.ndarray | None = None,
) -> np.ndarray:
    """The NLP's parameter vector: flight parameters, fixed decision values, target roll (rad), cone,
    and for an ``n_active`` structure the 0/1 knot selection (n_active x n_knots)."""
    cone_c = 1.0 / tan_cone**2 if tan_cone > 0 else 1.0
    parts = [flight_p, nominal, [math.radians(target_roll_deg), cone_c]]
    if select is not None:
        parts.append(np.asarray(select, float).ravel(order="F"))
    return np.concatenate(parts)


def _nlp_symbols(ns: NlpStructure) -> tuple[ca.MX, ...]:
    """The NLP's symbols, shared by `_nlp` and `_jac_g_function`: ``x = (w, zeta)`` (the scaled
    free values and the epigraph variable), its ``zeta``, the parameter vector ``p`` (`nlp_params`)
    and its flight part, target roll (rad) and cone coefficient, the full plan ``z`` (6) and, for an
    ``n_active`` peak structure, the 0/1 knot selection (n_active x n_knots; else None)."""
    st = ns.structure
    nf = len(ns.free)
    scale = VAR_SCALE[list(ns.free)]
    x = ca.MX.sym("x", nf + 1)
    ws, zeta = x[:nf], x[nf]
    npf = st.n_params
    active = ns.n_active if ns.objective == "peak-pitch" else 0
    p = ca.MX.sym("p", npf + 6 + 2 + active * ns.n_knots)
    pf, nominal, target, cone_c = p[:npf], p[npf : npf + 6], p[npf + 6], p[npf + 7]
    parts = [nominal[k] for k in range(6)]
    for j, k in enumerate(ns.free):
        parts[k] = ws[j] * float(scale[j])
    select = ca.reshape(p[npf + 8 :], active, ns.n_knots) if active else None
    return x, zeta, p, pf, target, cone_c, ca.vertcat(*parts), select


def _nlp(ns: NlpStructure) -> tuple[dict, np.ndarray, np.ndarray]:
    """Variables ``(w scaled free values, zeta)``, objective ``zeta``, constraints: roll at the
    target equals the target; ``-zeta <= m_k <= zeta`` (epigraph of the peak measure); the cone."""
    st = ns.structure
    x, zeta, p, pf, target, cone_c, z, select = _nlp_symbols(ns)
    roll, measure, _ = flight_function(st)(z, pf)
    m = measure[0, -1] if ns.objective == "pitch-at-target" else measure[0, st.steps[0] :]
    if select is not None:  # the selected knots only
        m = ca.mtimes(select, m.T).T
    g = [roll[0, -1] - target, (m + zeta).T, (zeta - m).T]
    mm = ns.n_measure
    lbg = [np.zeros(1), np.zeros(mm), np.zeros(mm)]
    ubg = [np.zeros(1), np.full(mm, np.inf), np.full(mm, np.inf)]
    if ns.cone:
        g.append((z[3] ** 2 + z[4] ** 2) * cone_c)
        lbg.append(np.array([-np.inf]))
        ubg.append(np.ones(1))
    nlp = {"x": x, "p": p, "f": zeta, "g": ca.vertcat(*g)}
    return nlp, np.concatenate(lbg), np.concatenate(ubg)


def _ipopt_options(max_iter: int, warm: bool = False) -> dict:
    return {
        **IPOPT_OPTIONS,
        **(WARM_OPTIONS if warm else {}),
        "ipopt.max_iter": max_iter,
        "ipopt.hessian_approximation": "limited-memory",
        "oracle_options": {"max_num_dir": 1},
    }


@registry_cache(maxsize=32)
def _nlp_parts(
    ns: NlpStructure, max_iter: int
) -> tuple[ca.Function, list[ca.Function], np.ndarray, np.ndarray]:
    """The interpreted solver, the functions to compile (oracle, gradient, Jacobian), ``lbg``, ``ubg``."""
    nlp, lbg, ubg = _nlp(ns)
    opts = _ipopt_options(max_iter)
    plain = ca.nlpsol("plan", "ipopt", nlp, opts)
    jac_g = _jac_g_function(ns, plain.get_function("nlp_jac_g").sparsity_out(1))
    solver = ca.nlpsol("plan", "ipopt", nlp, {**opts, "jac_g": jac_g})
    oracle = ca.Function("plan_nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])
    return solver, [oracle, plain.get_function("nlp_grad_f"), jac_g], lbg, ubg


def _nlp_prefix(ns: NlpStructure) -> str:
    return f"kickflip_nlp_{ns.structure.model}"


_prepared: set = set()


def prepare(st: Structure, ns: NlpStructure | None = None, max_iter: int = 80) -> None:
    """Make sure the compiled libraries of the simulation functions and the NLP exist, compiling the
    missing ones concurrently (a cold start then waits for the slower compile only)."""
    key = (st, ns, max_iter, str(cache_dir()))
    if not use_compiled() or key in _prepared:
        return
    _prepared.add(key)
    groups = [[flight_function(st), _summary_function_cached(st)]]
    prefixes = [f"kickflip_sim_{st.model}"]
    if ns is not None:
        groups.append(_nlp_parts(ns, max_iter)[1])
        prefixes.append(_nlp_prefix(ns))
    cached_compile_groups(groups, prefixes=prefixes)


def nlp_solver(
    ns: NlpStructure, compiled: bool, max_iter: int = 80, warm: bool = False
) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    """IPOPT on the structure's NLP, its ``lbg`` and ``ubg``; ``warm``: with `WARM_OPTIONS`.
    ``compiled``: on the functions compiled through the disk cache, when that works (asked on every
    call: a solver is kept per library, never the interpreted one in place of a compiled one)."""
    fns = _nlp_parts(ns, max_iter)[1]
    out = cached_compile_all(fns, prefix=_nlp_prefix(ns)) if compiled else fns
    if out[0] is fns[0]:  # not asked, compiling off or no compiler: the interpreted solver
        return _interpreted_nlp_solver(ns, max_iter, warm)
    return _compiled_nlp_solver(ns, tuple(out), max_iter, warm)


@registry_cache(maxsize=32)
def _interpreted_nlp_solver(
    ns: NlpStructure, max_iter: int, warm: bool
) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    solver, fns, lbg, ubg = _nlp_parts(ns, max_iter)
    if warm:
        opts = {**_ipopt_options(max_iter, True), "jac_g": fns[2]}
        solver = ca.nlpsol("plan", "ipopt", _nlp(ns)[0], opts)
    return solver, lbg, ubg


@lru_cache(maxsize=32)
def _compiled_nlp_solver(
    ns: NlpStructure, out: tuple[ca.Function, ...], max_iter: int, warm: bool
) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    _, _, lbg, ubg = _nlp_parts(ns, max_iter)
    copts = {
        **_ipopt_options(max_iter, warm),
        "grad_f": out[1],
        "jac_g": out[2],
        # the compiled oracle has no derivatives of its own: no multiplier post-processing
        "no_nlp_grad": True,
        "calc_lam_p": False,
        "calc_lam_x": False,
        "calc_f": False,
        "calc_g": False,
    }
    copts.pop("oracle_options")
    return ca.nlpsol("plan", "ipopt", out[0], copts), lbg, ubg


#: the QP solver of the active-set SQP (CasADi ``sqpmethod``): DAQP, part of CasADi (0.02 ms per QP
#: here, qpOASES 0.1 ms, measured; qpOASES also prints a licence banner on stdout when it loads, where
#: ``kickflip plan`` writes its JSON).  Without it the planner uses IPOPT
SQP_QPSOLVER = "daqp"
#: SQP stopping tolerance, primal (roll in rad, epigraph in sin pitch: 1e-7 ~ 6e-6 deg) and dual (the
#: Lagrangian's gradient in the scaled variables); the optima agree with 1e-9's to 1e-7 deg, with
#: fewer SQP failures (IPOPT fallbacks) on the double kickflip (measured over 16 seeds)
SQP_TOL = 1e-7
#: the SQP works on the scaled decision variables divided by this: its BFGS Hessian starts as the
#: identity, and in these variables that is about the curvature the iterations find (longer first
#: steps).  Median SQP iterations over 16 seeds, paper experiment / double kickflip at 0.45 s:
#: 13 / 20.5 at 1, 10.5 / 18.5 at 2, 8 / 13 at 4, 9 / 14-15.5 at 6-8 (measured; same optima)
SQP_STRETCH = 4.0


def sqp_stretch(n_free: int) -> np.ndarray:
    """The SQP's variables are the NLP's (`VAR_SCALE`d) decision variables divided by `SQP_STRETCH`
    (the epigraph variable as it is): ``x = sqp_stretch(n_free) * u``."""
    return np.append(np.full(n_free, SQP_STRETCH), 1.0)


def sqp_available() -> bool:
    """Whether this CasADi has `SQP_QPSOLVER`."""
    return bool(ca.has_conic(SQP_QPSOLVER))


def sqp_solver(
    ns: NlpStructure, compiled: bool, max_iter: int = 80
) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    """CasADi's SQP (``sqpmethod``: quasi-Newton BFGS Hessian, line search on an l1 merit) on
    the structure's NLP, with the same oracle and sensitivity Jacobian as `nlp_solver` (compiled
    through the same disk cache), its ``lbg`` and ``ubg``.  Its variables are ``u = x /
    sqp_stretch(n_free)`` (start, bounds and solution divided and multiplied by the caller).

    Why an active-set SQP by default (`planner.plan.nlp`): the planning NLP is tiny (six variables),
    so the solver's own work per iteration dominates.  IPOPT spends 0.26 ms per iteration on a
    problem of this size whatever the functions cost (malloc, MUMPS: measured on a trivial NLP of
    the same dimensions), the SQP 0.02 ms; and at the optimum most constraints are active (roll,
    point bounds, cone, a pitch knot), which an active-set method identifies without a barrier
    path."""
    fns = _nlp_parts(ns, max_iter)[1]
    out = cached_compile_all(fns, prefix=_nlp_prefix(ns)) if compiled else fns
    return _sqp_solver(ns, out[0], out[2], max_iter)


@lru_cache(maxsize=32)
def _sqp_solver(
    ns: NlpStructure, oracle: ca.Function, jac_g: ca.Function, max_iter: int
) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    """`sqp_solver` on the given (compiled or interpreted) oracle and constraint Jacobian."""
    _, _, lbg, ubg = _nlp_parts(ns, max_iter)
    nx = len(ns.free) + 1
    u = ca.MX.sym("u", nx)  # the SQP's variables: x = SQP_STRETCH * u (decision variables), zeta
    p = ca.MX.sym("p", oracle.sparsity_in(1).size1())
    k = ca.DM(sqp_stretch(len(ns.free)))
    x = k * u
    g, jg = jac_g(x, p)
    grad = np.zeros(nx)
    grad[-1] = 1.0  # the objective is the epigraph variable
    jac_fg = ca.Function(
        "nlp_jac_fg",
        [u, p],
        [x[nx - 1], ca.MX(ca.DM(grad)), g, ca.mtimes(jg, ca.diag(k))],
        ["x", "p"],
        ["f", "grad_f", "g", "jac_g"],
    )
    f, g2 = oracle(x, p)
    oracle = ca.Function("plan_sqp_nlp", [u, p], [f, g2], ["x", "p"], ["f", "g"])
    opts = {
        "jac_fg": jac_fg,
        "hessian_approximation": "limited-memory",
        "qpsol": SQP_QPSOLVER,
        "qpsol_options": {"error_on_fail": False},
        "max_iter": max_iter,
        "tol_pr": SQP_TOL,
        "tol_du": SQP_TOL,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        # a QP that fails far from the optimum (DAQP on a degenerate start) hands the line search a
        # NaN step: the SQP then stops unsuccessfully and `planner.plan.nlp` runs IPOPT; no warnings
        "show_eval_warnings": False,
        # the oracle has no derivatives of its own (compiled): no multiplier post-processing
        "no_nlp_grad": True,
        "calc_lam_p": False,
        "calc_lam_x": False,
        "calc_f": False,
        "calc_g": False,
    }
    return ca.nlpsol("plan_sqp", "sqpmethod", oracle, opts), lbg, ubg


# ------------------------------------------------------------------------------- sensitivities
def _theta_of(z, th, start):
    """The model parameters of plan ``z`` (6) on the nominal ``th`` (SX or MX)."""
    force, px, py, tx, ty, dur = (z[i] for i in range(6))
    nrm = ca.sqrt(tx**2 + ty**2 + 1)
    parts = [th[k] for k in range(LAYOUT.size)]
    updates = {
        "point_x_m": px,
        "point_y_m": py,
        "dir_x": tx / nrm,
        "dir_y": ty / nrm,
        "dir_z": -1 / nrm,
        "flick_end_s": start + dur,
    }
    for name, expr in updates.items():
        parts[LAYOUT.index[name]] = expr
    return ca.vertcat(*parts)


@registry_cache(maxsize=64)
def _sens_step(
    model_name: str, neutral: bool, forced: bool, dirs: tuple[int, ...] = tuple(range(6))
) -> ca.Function:
    """One RK4 step with its forward sensitivities to the plan values ``z[dirs]``, in SX:
    ``(xa (nx (1 + d)), z (6), th, start, target, c (7)) -> (xa_next, knot (3 (1 + d)))``, ``d = len(dirs)``.

    ``xa`` is the state and its Jacobian ``dx/dz[dirs]`` (column-major); ``c`` the step's force
    pattern (0/1) and the coefficients of its start time and size in (flick start, duration, target
    time): ``t0 = c[1:4] . (start, dur, target)``, ``h = c[4:7] . (start, dur, target)``.
    ``forced=False`` is the force-free step (zero flick force: its terms fold away).  ``knot`` at the
    step's end: the pitch measure ``m`` and, rigid model, the roll's ``s = 2(w x + y z)``,
    ``c = 1 - 2(x^2 + y^2)`` (paper model: the roll state and 0), then the gradients of these three
    (``d`` each).  ``dirs=()``: the plain step and its knot values."""
    model = get_model(model_name)
    step = neutral_step(model_name) if neutral else model.step
    nx, nd = model.nx, len(dirs)
    xa = ca.SX.sym("xa", nx * (1 + nd))
    z = ca.SX.sym("z", 6)
    th = ca.SX.sym("th", LAYOUT.size)
    start, target = ca.SX.sym("start"), ca.SX.sym("target")
    c = ca.SX.sym("c", 7)
    x = xa[:nx]
    v = ca.vertcat(start, z[5], target)
    t0, h = ca.dot(c[1:4], v), ca.dot(c[4:7], v)
    force = z[0] * c[0] if forced else 0.0
    xn = step(x, force, force, force, t0, h, _theta_of(z, th, start))
    xs = ca.SX.sym("x", nx)
    if model_name == "paper":
        outs = ca.vertcat(xs[1], xs[0], 0)
    else:
        w, qx, qy, qz = xs[0], xs[1], xs[2], xs[3]
        outs = ca.vertcat(2 * (w * qy - qx * qz), 2 * (w * qx + qy * qz), 1 - 2 * (qx**2 + qy**2))
    out_fn = ca.Function("knot", [xs], [outs, ca.jacobian(outs, xs)])
    val, jac = out_fn(xn)
    xan, knot = xn, val
    if nd:
        s = ca.reshape(xa[nx:], nx, nd)
        seed = ca.SX(ca.DM(np.eye(6)[:, list(dirs)]))
        sn = ca.jtimes(xn, ca.vertcat(x, z), ca.vertcat(s, seed))
        grads = ca.mtimes(jac, sn)  # (3, d)
        knot = ca.vertcat(val, grads[0, :].T, grads[1, :].T, grads[2, :].T)
        xan = ca.vertcat(xn, ca.reshape(sn, -1, 1))
    names = ["xa", "z", "th", "start", "target", "c"]
    args = [xa, z, th, start, target, c]
    try:
        return ca.Function("plan_sens_step", args, [xan, knot], names, ["xa_next", "knot"], {"cse": True})
    except RuntimeError:  # older CasADi without the option
        return ca.Function("plan_sens_step", args, [xan, knot], names, ["xa_next", "knot"])


@registry_cache(maxsize=8)
def _free_step_depends_on_plan(model_name: str, neutral: bool) -> bool:
    """Whether a step before the flick depends on the plan ``z`` at all (structurally, in SX): the
    force-free step on the grid before the flick, whose times do not involve the duration (the
    coefficients ``c[2]``, ``c[5]`` of `_step_coefficients` are zero there).  Neutral effects: it
    does not (no force, no torque), so before the flick the sensitivities stay zero."""
    fn = _sens_step(model_name, neutral, False, ())
    args = fn.sx_in()
    c = args[5]
    args[5] = ca.vertcat(c[0], c[1], 0, c[3], c[4], 0, c[6])
    x_next = fn(*args)[0]
    return bool(ca.depends_on(x_next, args[1]))


def _step_coefficients(st: Structure) -> np.ndarray:
    """(7, N): per step the force pattern and the coefficients of t0 and h in (start, dur, target),
    the grid of `flight_function`."""
    n_pre, n_flick, n_post = st.steps
    cols = [[0, k / n_pre, 0, 0, 1 / n_pre, 0, 0] for k in range(n_pre)]
    cols += [[1, 1, k / n_flick, 0, 0, 1 / n_flick, 0] for k in range(n_flick)]
    for k in range(n_post):  # t0 = end + (target - end) k / n_post with end = start + dur
        a = k / n_post
        cols.append([0, 1 - a, 1 - a, a, -1 / n_post, -1 / n_post, 1 / n_post])
    return np.array(cols, float).T


@registry_cache(maxsize=32)
def sensitivity_function(st: Structure, dirs: tuple[int, ...] = tuple(range(6))) -> ca.Function:
    """``sens(z (6), p) -> (roll (1 x N+1), measure (1 x N+1), droll (d x N+1), dmeasure (d x N+1))``.

    The flight of `flight_function` (same grid and step, same numbers) with its forward
    sensitivities to the plan values ``z[dirs]`` (``d = len(dirs)``; the NLP's free variables)
    carried along, step by step (the RK4 step's variational equations in SX: the directions share
    the nominal work, one sweep in all), the steps without flick force specialised to the
    force-free step, and before the flick no sensitivities at all where that step does not depend
    on the plan.  ``droll`` and ``dmeasure`` are the gradients of the unwrapped roll (rad) and of
    the pitch measure at every knot (zero at knot 0: the initial state does not depend on the
    plan)."""
    model = get_model(st.model)
    nx, nd = model.nx, len(dirs)
    z = ca.MX.sym("z", 6)
    p = ca.MX.sym("p", st.n_params)
    th, x0 = p[: LAYOUT.size], p[LAYOUT.size : LAYOUT.size + nx]
    start, target = p[st.n_params - 2], p[st.n_params - 1]
    coef = _step_coefficients(st)
    xa = ca.vertcat(x0, ca.MX.zeros(nx * nd))
    knots, k0 = [], 0
    for seg, (forced, n) in enumerate(((False, st.steps[0]), (True, st.steps[1]), (False, st.steps[2]))):
        if n == 0:
            continue
        plain = seg == 0 and not _free_step_depends_on_plan(st.model, st.neutral)
        acc = _sens_step(st.model, st.neutral, forced, () if plain else dirs).mapaccum("acc", n)
        rep = [ca.repmat(a, 1, n) for a in (z, th, start, target)]
        xas, kn = acc(xa[:nx] if plain else xa, *rep, ca.DM(coef[:, k0 : k0 + n]))
        if plain:  # the state before the flick does not depend on the plan: zero sensitivities
            xas = ca.vertcat(xas, ca.MX.zeros(nx * nd, n))
            kn = ca.vertcat(kn, ca.MX.zeros(3 * nd, n))
        xa = xas[:, -1]
        knots.append(kn)
        k0 += n
    kn = ca.horzcat(*knots)  # knots 1..N
    m1, s1, c1 = kn[0, :], kn[1, :], kn[2, :]
    dm1, ds1, dc1 = kn[3 : 3 + nd, :], kn[3 + nd : 3 + 2 * nd, :], kn[3 + 2 * nd : 3 + 3 * nd, :]
    zero = ca.MX.zeros(nd, 1)
    if st.model == "paper":
        roll = ca.horzcat(x0[0], s1)
        droll = ca.horzcat(zero, ds1)
        measure = ca.horzcat(x0[1], m1)
    else:
        w, qx, qy, qz = x0[0], x0[1], x0[2], x0[3]
        sa = ca.horzcat(2 * (w * qx + qy * qz), s1)
        ca_ = ca.horzcat(1 - 2 * (qx**2 + qy**2), c1)
        s0, c0, s1_, c1_ = sa[:, :-1], ca_[:, :-1], sa[:, 1:], ca_[:, 1:]
        ds = ca.atan2(s1_ * c0 - c1_ * s0, c1_ * c0 + s1_ * s0)
        roll0 = ca.atan2(sa[0, 0], ca_[0, 0])
        roll = ca.horzcat(roll0, roll0 + ca.cumsum(ds, 1))
        r2 = s1**2 + c1**2
        cd, sd, rd = (ca.repmat(a, nd, 1) for a in (c1, s1, r2))
        droll = ca.horzcat(zero, (ds1 * cd - dc1 * sd) / rd)
        raw = ca.horzcat(2 * (w * qy - qx * qz), m1)
        measure = ca.fmin(1.0, ca.fmax(-1.0, raw))
    dmeasure = ca.horzcat(zero, dm1)
    return ca.Function(
        "plan_sens",
        [z, p],
        [roll, measure, droll, dmeasure],
        ["z", "p"],
        ["roll", "measure", "droll", "dmeasure"],
    )


def _jac_g_function(ns: NlpStructure, sparsity: ca.Sparsity) -> ca.Function:
    """``nlp_jac_g(x, p) -> (g, jac_g_x)`` of `_nlp` from `sensitivity_function`: the constraint
    Jacobian assembled from the flight's forward sensitivities (one sweep) instead of CasADi's
    directional derivatives of the whole flight (one sweep per direction), projected onto the
    Jacobian's structural sparsity ``sparsity``."""
    st = ns.structure
    x, zeta, p, pf, target, cone_c, z, select = _nlp_symbols(ns)
    scale = VAR_SCALE[list(ns.free)]
    # sensitivities to the free variables only, in their order: dz[free] / dws = diag(scale)
    roll, measure, droll, dmeasure = sensitivity_function(st, tuple(ns.free))(z, pf)
    dz = ca.DM(np.diag(scale))
    k0 = st.steps[0]
    if ns.objective == "pitch-at-target":
        m, jm = measure[0, -1], ca.mtimes(dmeasure[:, -1].T, dz)
    else:
        m, jm = measure[0, k0:].T, ca.mtimes(dmeasure[:, k0:].T, dz)
        if select is not None:
            m, jm = ca.mtimes(select, m), ca.mtimes(select, jm)
    mm = ns.n_measure
    ones = ca.DM.ones(mm, 1)
    g = [roll[0, -1] - target, m + zeta, zeta - m]
    rows = [ca.horzcat(ca.mtimes(droll[:, -1].T, dz), 0), ca.horzcat(jm, ones), ca.horzcat(-jm, ones)]
    if ns.cone:
        g.append((z[3] ** 2 + z[4] ** 2) * cone_c)
        dcone = ca.horzcat(0, 0, 0, 2 * z[3] * cone_c, 2 * z[4] * cone_c, 0)[:, list(ns.free)]
        rows.append(ca.horzcat(ca.mtimes(dcone, dz), 0))
    jac = ca.project(ca.vertcat(*rows), sparsity)
    return ca.Function("nlp_jac_g", [x, p], [ca.vertcat(*g), jac], ["x", "p"], ["g", "jac_g_x"])
