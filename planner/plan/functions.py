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
the exact one's C is large and slow to compile, and with it IPOPT took fewer iterations but
longer: measured by hand, not recorded in benchmarks/RESULTS.md).  The constraint
Jacobian comes from `sensitivity_function`: the flight with its forward
sensitivities to the free plan values carried step by step (the RK4 step's
variational equations in SX, force-free on the steps without flick force), one
sweep that shares the nominal work among the directions, cheaper per Jacobian
than CasADi's directional derivatives of the flight (one sweep per direction;
the two times are not recorded in benchmarks/RESULTS.md).  The trajectory is a
``mapaccum`` of the one model's step, so the C is a loop the size of one step and
its derivative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache, cached_property, lru_cache
from typing import NamedTuple

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import cache_dir, cached_compile_all, cached_compile_groups, compiling_enabled
from kickflip.dynamics.effects import LAYOUT, registry_cache
from kickflip.dynamics.integrators import neutral_step, trajectory_function
from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.model import get_model
from kickflip.planner.plan.variables import PLAN, SCOOP_TILTS, TILTS, VAR_SCALE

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
    # first steps; fewer iterations from the screened starts, same optima (measured by hand; the
    # IPOPT plan's iterations: benchmarks/RESULTS.md, "Planning")
    "ipopt.limited_memory_initialization": "constant",
    "ipopt.limited_memory_init_val": 0.03,
}
#: a restart from a point near the solution (a re-selection of the active knots): start the
#: barrier parameter small and keep the start inside its bounds, so IPOPT does not first walk away
WARM_OPTIONS = {"ipopt.mu_init": 1e-6, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}


@cache
def _flight_layout(n_theta: int, nx: int) -> VariableLayout:
    return VariableLayout.of(("theta", n_theta), ("x0", nx), ("start_s", ()), ("target_s", ()))


@dataclass(frozen=True)
class Structure:
    """What a planning function depends on besides its parameters."""

    model: str
    steps: tuple[int, int, int]
    neutral: bool
    #: the heading at the target is a constraint (a kind with a shove): the sensitivities carry it
    heading: bool = False
    #: the scoop (`dynamics.effect_library.Scoop`) acts: its terms stay in a neutral step
    scoop: bool = False

    @property
    def keep(self) -> tuple[str, ...]:
        """The effects a neutral step keeps (`dynamics.integrators.neutral_step`)."""
        return ("scoop",) if self.scoop else ()

    @property
    def n_steps(self) -> int:
        return sum(self.steps)

    @property
    def params(self) -> VariableLayout:
        """The flight's parameters: nominal ``theta``, initial state ``x0``, flick start and target
        time (s)."""
        return _flight_layout(LAYOUT.size, get_model(self.model).nx)

    @property
    def n_params(self) -> int:
        return self.params.size


def flight_params(
    st: Structure, theta_base: np.ndarray, x0: np.ndarray, start_s: float, target_s: float
) -> np.ndarray:
    """The flight's parameter vector (`Structure.params`) of a problem."""
    return st.params.pack(theta=theta_base, x0=x0, start_s=start_s, target_s=target_s)


@registry_cache(maxsize=32)
def flight_function(st: Structure) -> ca.Function:
    """``flight(z (PLAN), p) -> (roll (1 x N+1) rad unwrapped, pitch_sin (1 x N+1), pitch (1 x N+1) rad[,
    heading (1 x N+1) rad unwrapped])``, the heading for a structure with a heading target.

    Knots: ``n_pre`` equal steps from 0 to the flick start, ``n_flick`` over
    the flick (their size is the duration ``duration_s``), ``n_post`` from the flick
    end to the target time.  ``pitch_sin`` is the attitude's pitch measure
    (`dynamics.state.AttitudeForm`: sin(pitch) for a quaternion, the pitch itself
    for Euler angles; see `planner.plan.problem` for the smooth unwrapped roll).
    MX: symbolic-callable inside the NLP.
    """
    layout = get_model(st.model).layout
    form = layout.form
    z = PLAN.symbol("z")
    p = st.params.symbol("p")
    pv, zv = st.params.unpack(p), PLAN.unpack(z)
    x0, start, target = pv["x0"], pv["start_s"], pv["target_s"]
    force, dur = zv["force_N"], zv["duration_s"]
    theta = _theta_of(zv, pv["theta"], start)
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
    traj = trajectory_function(st.model, st.n_steps, neutral_effects=st.neutral, keep=st.keep)
    xs = ca.horzcat(x0, traj(x0, ca.DM(pattern), t0, h, theta, force))
    att = xs[layout.attitude, :]
    roll = form.unwrap_roll(*form.roll_parts(att))
    measure = form.clip_measure(form.pitch_measure(att))
    pitch = form.measure_to_pitch(measure)
    outs, names = [roll, measure, pitch], ["roll", "pitch_sin", "pitch"]
    if st.heading:
        outs.append(form.unwrap_roll(*form.heading_parts(att)))
        names.append("heading")
    return ca.Function("plan_flight", [z, p], outs, ["z", "p"], names)


@registry_cache(maxsize=32)
def _summary_function_cached(st: Structure) -> ca.Function:
    """``summary(z, p) -> (roll at target rad, peak |measure| from the flick start, measure at target[,
    heading at target rad])``, the heading for a structure with a heading target."""
    z = PLAN.symbol("z")
    p = st.params.symbol("p")
    roll, measure, *rest = flight_function(st)(z, p)
    k0 = st.steps[0]
    out = ca.vertcat(roll[0, -1], ca.mmax(ca.fabs(measure[0, k0:])), measure[0, -1])
    if st.heading:
        out = ca.vertcat(out, rest[1][0, -1])
    return ca.Function("plan_summary", [z, p], [out], ["z", "p"], ["s"])


def simulation_functions(st: Structure, compiled: bool) -> tuple[ca.Function, ca.Function]:
    """(flight, summary) of `flight_function` / the summary, compiled through the disk cache or not."""
    fns = [flight_function(st), _summary_function_cached(st)]
    if compiled:
        fns = cached_compile_all(fns, prefix=f"kickflip_sim_{st.model}")
    return fns[0], fns[1]


def batch_summary(st: Structure, batch: int, compiled: bool) -> ca.Function:
    """``f(Z (PLAN.size x batch), P (n_p x batch)) -> S (3 or 4 x batch)`` on two threads."""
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
    """The NLP of a `Structure` with the free plan variables ``free`` (`PLAN` names, in `PLAN`
    order).  ``n_active`` > 0: the peak epigraph on that many selected knots (a 0/1 selection
    matrix in the parameters) instead of every knot; see `planner.plan.nlp`."""

    structure: Structure
    free: tuple[str, ...]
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

    @property
    def n_selected(self) -> int:
        """Rows of the knot selection (0: none, every knot)."""
        return self.n_active if self.objective == "peak-pitch" else 0

    @cached_property
    def free_index(self) -> tuple[int, ...]:
        """Positions of the free variables in the plan vector."""
        return tuple(PLAN.index(n) for n in self.free)

    @cached_property
    def variables(self) -> VariableLayout:
        """The decision variables: ``free`` (the free plan values divided by `VAR_SCALE`, one element
        per free name) and the epigraph variable ``zeta``."""
        return VariableLayout.of(("free", self.free), ("zeta", ()))

    @cached_property
    def params(self) -> VariableLayout:
        """The parameters: the ``flight``'s (`Structure.params`), the ``nominal`` plan (the fixed
        values), ``target_roll_rad``, ``cone_c`` (1 / tan^2 of the cone) and, with ``n_active``, the
        0/1 knot ``select``ion (n_active x n_knots)."""
        fields = [
            ("flight", self.structure.n_params),
            ("nominal", PLAN.size),
            ("target_roll_rad", ()),
            ("cone_c", ()),
        ]
        if self.structure.heading:
            fields.append(("target_heading_rad", ()))
        if self.n_selected:
            fields.append(("select", (self.n_selected, self.n_knots)))
        return VariableLayout.of(*fields)

    @property
    def scale(self) -> np.ndarray:
        """`VAR_SCALE` of the free variables."""
        return VAR_SCALE[list(self.free_index)]


def nlp_params(
    ns: NlpStructure,
    flight_p: np.ndarray,
    nominal: np.ndarray,
    target_roll_deg: float,
    tan_cone: float,
    select: np.ndarray | None = None,
    target_heading_deg: float | None = None,
) -> np.ndarray:
    """The NLP's parameter vector (`NlpStructure.params`): flight parameters, fixed decision values,
    target roll (deg), cone, for an ``n_active`` structure the 0/1 knot selection, and for a
    structure with a heading target that target (deg)."""
    cone_c = 1.0 / tan_cone**2 if tan_cone > 0 else 1.0
    values = {
        "flight": flight_p,
        "nominal": nominal,
        "target_roll_rad": math.radians(target_roll_deg),
        "cone_c": cone_c,
    }
    if "target_heading_rad" in ns.params:
        values["target_heading_rad"] = math.radians(float(target_heading_deg))
    if "select" in ns.params:
        values["select"] = select
    return ns.params.pack(**values)


@dataclass(frozen=True)
class NlpSymbols:
    """The NLP's symbols, shared by `_nlp` and `_jac_g_function`: the decision variables ``x``
    (`NlpStructure.variables`) and their ``zeta``, the parameters ``p`` (`NlpStructure.params`) and
    their parts, and the full plan ``z`` (`PLAN`) and its named entries."""

    x: ca.MX
    zeta: ca.MX
    p: ca.MX
    flight_p: ca.MX
    target_roll: ca.MX
    cone_c: ca.MX
    select: ca.MX | None
    z: ca.MX
    named: dict[str, ca.MX]
    target_heading: ca.MX | None = None


def _nlp_symbols(ns: NlpStructure) -> NlpSymbols:
    x = ns.variables.symbol("x")
    p = ns.params.symbol("p")
    xv, pv = ns.variables.unpack(x), ns.params.unpack(p)
    ws = xv["free"]
    named = PLAN.unpack(pv["nominal"])
    for j, name in enumerate(ns.free):
        named[name] = ws[j] * float(ns.scale[j])
    z = ca.vertcat(*(named[n] for n in PLAN.names))
    return NlpSymbols(
        x,
        xv["zeta"],
        p,
        pv["flight"],
        pv["target_roll_rad"],
        pv["cone_c"],
        pv.get("select"),
        z,
        named,
        pv.get("target_heading_rad"),
    )


def _cone(sym: NlpSymbols) -> ca.MX:
    """The cone constraint's function: ``(tilt_x^2 + tilt_y^2) / tan^2(cone) <= 1``."""
    tx, ty = (sym.named[n] for n in TILTS)
    return (tx**2 + ty**2) * sym.cone_c


def _nlp(ns: NlpStructure) -> tuple[dict, np.ndarray, np.ndarray]:
    """Variables ``(w scaled free values, zeta)``, objective ``zeta``, constraints: roll at the
    target equals the target; ``-zeta <= m_k <= zeta`` (epigraph of the peak measure); the cone."""
    st = ns.structure
    sym = _nlp_symbols(ns)
    zeta = sym.zeta
    roll, measure, *rest = flight_function(st)(sym.z, sym.flight_p)
    m = measure[0, -1] if ns.objective == "pitch-at-target" else measure[0, st.steps[0] :]
    if sym.select is not None:  # the selected knots only
        m = ca.mtimes(sym.select, m.T).T
    g = [roll[0, -1] - sym.target_roll]
    if st.heading:
        g.append(rest[1][0, -1] - sym.target_heading)
    g += [(m + zeta).T, (zeta - m).T]
    mm = ns.n_measure
    n_eq = len(g) - 2
    lbg = [np.zeros(n_eq), np.zeros(mm), np.zeros(mm)]
    ubg = [np.zeros(n_eq), np.full(mm, np.inf), np.full(mm, np.inf)]
    if ns.cone:
        g.append(_cone(sym))
        lbg.append(np.array([-np.inf]))
        ubg.append(np.ones(1))
    nlp = {"x": sym.x, "p": sym.p, "f": zeta, "g": ca.vertcat(*g)}
    return nlp, np.concatenate(lbg), np.concatenate(ubg)


def _ipopt_options(max_iter: int, warm: bool = False) -> dict:
    return {
        **IPOPT_OPTIONS,
        **(WARM_OPTIONS if warm else {}),
        "ipopt.max_iter": max_iter,
        "ipopt.hessian_approximation": "limited-memory",
        "oracle_options": {"max_num_dir": 1},
    }


class NlpParts(NamedTuple):
    """The interpreted IPOPT ``solver``, the ``functions`` to compile (oracle, objective gradient,
    constraint Jacobian) and the constraint bounds ``lbg``, ``ubg``."""

    solver: ca.Function
    functions: list[ca.Function]
    lbg: np.ndarray
    ubg: np.ndarray


class BoundedSolver(NamedTuple):
    """A solver of the planning NLP and its constraint bounds."""

    solver: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray


@registry_cache(maxsize=32)
def _nlp_parts(ns: NlpStructure, max_iter: int) -> NlpParts:
    """The interpreted solver, the functions to compile (oracle, gradient, Jacobian), ``lbg``, ``ubg``."""
    nlp, lbg, ubg = _nlp(ns)
    opts = _ipopt_options(max_iter)
    plain = ca.nlpsol("plan", "ipopt", nlp, opts)
    jac_g = _jac_g_function(ns, plain.get_function("nlp_jac_g").sparsity_out(1))
    solver = ca.nlpsol("plan", "ipopt", nlp, {**opts, "jac_g": jac_g})
    oracle = ca.Function("plan_nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])
    return NlpParts(solver, [oracle, plain.get_function("nlp_grad_f"), jac_g], lbg, ubg)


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
        groups.append(_nlp_parts(ns, max_iter).functions)
        prefixes.append(_nlp_prefix(ns))
    cached_compile_groups(groups, prefixes=prefixes)


def nlp_solver(ns: NlpStructure, compiled: bool, max_iter: int = 80, warm: bool = False) -> BoundedSolver:
    """IPOPT on the structure's NLP, its ``lbg`` and ``ubg``; ``warm``: with `WARM_OPTIONS`.
    ``compiled``: on the functions compiled through the disk cache, when that works (asked on every
    call: a solver is kept per library, never the interpreted one in place of a compiled one)."""
    fns = _nlp_parts(ns, max_iter)[1]
    out = cached_compile_all(fns, prefix=_nlp_prefix(ns)) if compiled else fns
    if out[0] is fns[0]:  # not asked, compiling off or no compiler: the interpreted solver
        return _interpreted_nlp_solver(ns, max_iter, warm)
    return _compiled_nlp_solver(ns, tuple(out), max_iter, warm)


@registry_cache(maxsize=32)
def _interpreted_nlp_solver(ns: NlpStructure, max_iter: int, warm: bool) -> BoundedSolver:
    solver, fns, lbg, ubg = _nlp_parts(ns, max_iter)
    if warm:
        opts = {**_ipopt_options(max_iter, True), "jac_g": fns[2]}
        solver = ca.nlpsol("plan", "ipopt", _nlp(ns)[0], opts)
    return BoundedSolver(solver, lbg, ubg)


@lru_cache(maxsize=32)
def _compiled_nlp_solver(
    ns: NlpStructure, out: tuple[ca.Function, ...], max_iter: int, warm: bool
) -> BoundedSolver:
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
    return BoundedSolver(ca.nlpsol("plan", "ipopt", out[0], copts), lbg, ubg)


#: the QP solver of the active-set SQP (CasADi ``sqpmethod``): DAQP, part of CasADi (faster per QP
#: here than qpOASES: measured by hand, not recorded in benchmarks/RESULTS.md; qpOASES also prints a
#: licence banner on stdout when it loads, where ``kickflip plan`` writes its JSON).  Without it the
#: planner uses IPOPT
SQP_QPSOLVER = "daqp"
#: SQP stopping tolerance, primal (roll in rad, epigraph in sin pitch: 1e-7 ~ 6e-6 deg) and dual (the
#: Lagrangian's gradient in the scaled variables); the optima agree with a 1e-9 tolerance's, with
#: fewer SQP failures (IPOPT fallbacks) on the double kickflip (compared by hand over 16 seeds; not
#: recorded in benchmarks/RESULTS.md)
SQP_TOL = 1e-7
#: the SQP works on the scaled decision variables divided by this: its BFGS Hessian starts as the
#: identity, and in these variables that is about the curvature the iterations find (longer first
#: steps).  Of 1, 2, 4 and 6-8, 4 gave the fewest median SQP iterations over 16 seeds on the paper
#: experiment and on the double kickflip at 0.45 s, with the same optima (compared by hand; the
#: default plan's iterations: benchmarks/RESULTS.md, "Planning")
SQP_STRETCH = 4.0


def sqp_stretch(ns: NlpStructure) -> np.ndarray:
    """The SQP's variables are the NLP's (`VAR_SCALE`d) decision variables divided by `SQP_STRETCH`
    (the epigraph variable as it is): ``x = sqp_stretch(ns) * u``."""
    return ns.variables.pack(free=np.full(len(ns.free), SQP_STRETCH), zeta=1.0)


def sqp_available() -> bool:
    """Whether this CasADi has `SQP_QPSOLVER`."""
    return bool(ca.has_conic(SQP_QPSOLVER))


def sqp_solver(ns: NlpStructure, compiled: bool, max_iter: int = 80) -> BoundedSolver:
    """CasADi's SQP (``sqpmethod``: quasi-Newton BFGS Hessian, line search on an l1 merit) on
    the structure's NLP, with the same oracle and sensitivity Jacobian as `nlp_solver` (compiled
    through the same disk cache), its ``lbg`` and ``ubg``.  Its variables are ``u = x /
    sqp_stretch(ns)`` (start, bounds and solution divided and multiplied by the caller).

    Why an active-set SQP by default (`planner.plan.nlp`): the planning NLP is tiny (six variables),
    so the solver's own work per iteration dominates: IPOPT's on a problem of this size, whatever
    the functions cost (malloc, MUMPS: measured on a trivial NLP of the same dimensions), is many
    times the SQP's (the plan times and iterations of both: benchmarks/RESULTS.md, "Planning");
    and at the optimum most constraints are active (roll,
    point bounds, cone, a pitch knot), which an active-set method identifies without a barrier
    path."""
    fns = _nlp_parts(ns, max_iter)[1]
    out = cached_compile_all(fns, prefix=_nlp_prefix(ns)) if compiled else fns
    return _sqp_solver(ns, out[0], out[2], max_iter)


@lru_cache(maxsize=32)
def _sqp_solver(ns: NlpStructure, oracle: ca.Function, jac_g: ca.Function, max_iter: int) -> BoundedSolver:
    """`sqp_solver` on the given (compiled or interpreted) oracle and constraint Jacobian."""
    _, _, lbg, ubg = _nlp_parts(ns, max_iter)
    u = ns.variables.symbol("u")  # the SQP's variables: x = SQP_STRETCH * u (decision variables), zeta
    p = ns.params.symbol("p")
    k = ca.DM(sqp_stretch(ns))
    x = k * u
    g, jg = jac_g(x, p)
    zeta = ns.variables["zeta"]
    grad = np.zeros(ns.variables.size)
    grad[zeta] = 1.0  # the objective is the epigraph variable
    jac_fg = ca.Function(
        "nlp_jac_fg",
        [u, p],
        [x[zeta], ca.MX(ca.DM(grad)), g, ca.mtimes(jg, ca.diag(k))],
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
    return BoundedSolver(ca.nlpsol("plan_sqp", "sqpmethod", oracle, opts), lbg, ubg)


# ------------------------------------------------------------------------------- sensitivities
#: the times a planning step's start and size are linear in (s)
TIME_BASIS = ("start_s", "duration_s", "target_s")
#: per step of the planning grid: the force pattern (0/1) and the coefficients of its start time
#: ``t0`` and size ``h`` in `TIME_BASIS`
STEP_COEFFICIENTS = VariableLayout.of(
    ("force_on", ()), ("t0", tuple(f"t0.{n}" for n in TIME_BASIS)), ("h", tuple(f"h.{n}" for n in TIME_BASIS))
)


@cache
def _augmented_state(nx: int, nd: int) -> VariableLayout:
    """A state ``x`` and its Jacobian ``dx_dz`` (nx x nd) to ``nd`` plan values, column-major."""
    return VariableLayout.of(("x", nx), ("dx_dz", (nx, nd)))


@cache
def _knot_values(nd: int, heading: bool = False) -> VariableLayout:
    """What a sensitivity step reports at its end: the pitch measure, the attitude's two roll parts
    (`dynamics.state.AttitudeForm.roll_parts`), with ``heading`` its two heading parts, and their
    gradients (``nd`` each)."""
    names = ("measure", "roll_a", "roll_b", *(("heading_a", "heading_b") if heading else ()))
    return VariableLayout.of(*((n, ()) for n in names), *((f"d_{n}", nd) for n in names))


def _theta_of(z: dict, th, start):
    """The model parameters of the plan's named values ``z`` (`PLAN`) on the nominal ``th`` (SX or MX):
    the flick's and the scoop's (`dynamics.effect_library.Scoop`, direction ``(tilt_x, 1, tilt_z) /
    norm``; a neutral step ignores them)."""
    tx, ty = z["tilt_x"], z["tilt_y"]
    nrm = ca.sqrt(tx**2 + ty**2 + 1)
    sx, sz = (z[n] for n in SCOOP_TILTS)
    snrm = ca.sqrt(sx**2 + sz**2 + 1)
    parts = [th[k] for k in range(LAYOUT.size)]
    updates = {
        "point_x_m": z["point_x_m"],
        "point_y_m": z["point_y_m"],
        "dir_x": tx / nrm,
        "dir_y": ty / nrm,
        "dir_z": -1 / nrm,
        "flick_end_s": start + z["duration_s"],
        "scoop.force_N": z["scoop_N"],
        "scoop.point_x_m": z["scoop_x_m"],
        "scoop.point_y_m": 0.0,
        "scoop.dir_x": sx / snrm,
        "scoop.dir_y": 1 / snrm,
        "scoop.dir_z": sz / snrm,
        "scoop.start_s": z["scoop_start_s"],
        "scoop.duration_s": z["scoop_duration_s"],
    }
    for name, expr in updates.items():
        parts[LAYOUT.index[name]] = expr
    return ca.vertcat(*parts)


@registry_cache(maxsize=64)
def _sens_step(
    model_name: str,
    neutral: bool,
    forced: bool,
    dirs: tuple[str, ...] = PLAN.names,
    heading: bool = False,
    keep: tuple[str, ...] = (),
) -> ca.Function:
    """One RK4 step with its forward sensitivities to the plan values ``dirs`` (`PLAN` names), in SX:
    ``(xa (nx (1 + d)), z (PLAN), th, start, target, c (STEP_COEFFICIENTS)) -> (xa_next, knot)``,
    ``d = len(dirs)``.

    ``xa`` is the state and its Jacobian to ``dirs`` (`_augmented_state`); ``c`` the step's force
    pattern (0/1) and the coefficients of its start time and size in `TIME_BASIS`.
    ``forced=False`` is the force-free step (zero flick force: its terms fold away).  ``knot``
    (`_knot_values`) at the step's end: the pitch measure and the attitude's roll parts (quaternion:
    ``s = 2(w x + y z)``, ``c = 1 - 2(x^2 + y^2)``; Euler angles: the roll and 0), then the gradients
    of these three (with ``heading`` also the two heading parts and their gradients).  ``dirs=()``:
    the plain step and its knot values.  A ``neutral`` step keeps the effects ``keep``."""
    model = get_model(model_name)
    layout, form = model.layout, model.layout.form
    step = neutral_step(model_name, keep) if neutral else model.step
    nx, nd = model.nx, len(dirs)
    aug, knots = _augmented_state(nx, nd), _knot_values(nd, heading)
    xa = aug.symbol("xa", ca.SX)
    z = PLAN.symbol("z", ca.SX)
    th = ca.SX.sym("th", LAYOUT.size)
    start, target = ca.SX.sym("start"), ca.SX.sym("target")
    c = STEP_COEFFICIENTS.symbol("c", ca.SX)
    zv, cv = PLAN.unpack(z), STEP_COEFFICIENTS.unpack(c)
    x = aug.unpack(xa)["x"]
    v = ca.vertcat(start, zv["duration_s"], target)
    t0, h = ca.dot(cv["t0"], v), ca.dot(cv["h"], v)
    force = zv["force_N"] * cv["force_on"] if forced else 0.0
    xn = step(x, force, force, force, t0, h, _theta_of(zv, th, start))
    xs = ca.SX.sym("x", nx)
    att = xs[layout.attitude]
    outs = ca.vertcat(
        form.pitch_measure(att), *form.roll_parts(att), *(form.heading_parts(att) if heading else ())
    )
    out_fn = ca.Function("knot", [xs], [outs, ca.jacobian(outs, xs)])
    val, jac = out_fn(xn)
    xan, knot = xn, val
    if nd:
        s = aug.unpack(xa)["dx_dz"]
        seed = ca.SX(ca.DM(np.eye(PLAN.size)[:, [PLAN.index(n) for n in dirs]]))
        sn = ca.jtimes(xn, ca.vertcat(x, z), ca.vertcat(s, seed))
        grads = ca.mtimes(jac, sn)  # (3 or 5, d)
        names = [n for n in knots.names if not n.startswith("d_")]
        knot = knots.join(
            **{n: val[i] for i, n in enumerate(names)},
            **{f"d_{n}": grads[i, :].T for i, n in enumerate(names)},
        )
        xan = aug.join(x=xn, dx_dz=sn)
    names = ["xa", "z", "th", "start", "target", "c"]
    args = [xa, z, th, start, target, c]
    try:
        return ca.Function("plan_sens_step", args, [xan, knot], names, ["xa_next", "knot"], {"cse": True})
    except RuntimeError:  # older CasADi without the option
        return ca.Function("plan_sens_step", args, [xan, knot], names, ["xa_next", "knot"])


@registry_cache(maxsize=8)
def _free_step_depends_on_plan(model_name: str, neutral: bool, keep: tuple[str, ...] = ()) -> bool:
    """Whether a step before the flick depends on the plan ``z`` at all (structurally, in SX): the
    force-free step on the grid before the flick, whose times do not involve the duration (its
    duration coefficients in `STEP_COEFFICIENTS` are zero there).  Neutral effects: it does not (no
    force, no torque), so before the flick the sensitivities stay zero."""
    fn = _sens_step(model_name, neutral, False, (), False, keep)
    args = fn.sx_in()
    c = args[5]
    parts = [c[i] for i in range(STEP_COEFFICIENTS.size)]
    for name in ("t0.duration_s", "h.duration_s"):
        parts[STEP_COEFFICIENTS.index(name)] = 0
    args[5] = ca.vertcat(*parts)
    x_next = fn(*args)[0]
    return bool(ca.depends_on(x_next, args[1]))


def _step_coefficients(st: Structure) -> np.ndarray:
    """(STEP_COEFFICIENTS.size, N): per step the force pattern and the coefficients of t0 and h in
    `TIME_BASIS` (start, duration, target), the grid of `flight_function`."""
    n_pre, n_flick, n_post = st.steps

    def col(force_on: float, t0: list[float], h: list[float]) -> np.ndarray:
        return STEP_COEFFICIENTS.pack(force_on=force_on, t0=t0, h=h)

    cols = [col(0, [k / n_pre, 0, 0], [1 / n_pre, 0, 0]) for k in range(n_pre)]
    cols += [col(1, [1, k / n_flick, 0], [0, 1 / n_flick, 0]) for k in range(n_flick)]
    for k in range(n_post):  # t0 = end + (target - end) k / n_post with end = start + dur
        a = k / n_post
        cols.append(col(0, [1 - a, 1 - a, a], [-1 / n_post, -1 / n_post, 1 / n_post]))
    return np.array(cols, float).T


@registry_cache(maxsize=32)
def sensitivity_function(st: Structure, dirs: tuple[str, ...] = PLAN.names) -> ca.Function:
    """``sens(z (PLAN), p) -> (roll (1 x N+1), measure (1 x N+1), droll (d x N+1), dmeasure (d x N+1)[,
    heading (1 x N+1), dheading (d x N+1)])``, the last two for a structure with a heading target.

    The flight of `flight_function` (same grid and step, same numbers) with its forward
    sensitivities to the plan values ``dirs`` (`PLAN` names, ``d = len(dirs)``; the NLP's free
    variables) carried along, step by step (the RK4 step's variational equations in SX: the
    directions share the nominal work, one sweep in all), the steps without flick force specialised
    to the force-free step, and before the flick no sensitivities at all where that step does not
    depend on the plan.  ``droll`` and ``dmeasure`` are the gradients of the unwrapped roll (rad) and
    of the pitch measure at every knot (zero at knot 0: the initial state does not depend on the
    plan)."""
    model = get_model(st.model)
    layout, form = model.layout, model.layout.form
    nx, nd = model.nx, len(dirs)
    aug, kv = _augmented_state(nx, nd), _knot_values(nd, st.heading)
    z = PLAN.symbol("z")
    p = st.params.symbol("p")
    pv = st.params.unpack(p)
    th, x0, start, target = pv["theta"], pv["x0"], pv["start_s"], pv["target_s"]
    coef = _step_coefficients(st)
    xa = aug.join(x=x0, dx_dz=ca.MX.zeros(nx, nd))
    knots, k0 = [], 0
    for seg, (forced, n) in enumerate(((False, st.steps[0]), (True, st.steps[1]), (False, st.steps[2]))):
        if n == 0:
            continue
        plain = seg == 0 and not _free_step_depends_on_plan(st.model, st.neutral, st.keep)
        step = _sens_step(st.model, st.neutral, forced, () if plain else dirs, st.heading, st.keep)
        acc = step.mapaccum("acc", n)
        rep = [ca.repmat(a, 1, n) for a in (z, th, start, target)]
        xas, kn = acc(aug.unpack(xa)["x"] if plain else xa, *rep, ca.DM(coef[:, k0 : k0 + n]))
        if plain:  # the state before the flick does not depend on the plan: zero sensitivities
            xas = ca.vertcat(xas, ca.MX.zeros(aug.size - nx, n))
            kn = ca.vertcat(kn, ca.MX.zeros(kv.size - _knot_values(0, st.heading).size, n))
        xa = xas[:, -1]
        knots.append(kn)
        k0 += n
    kn = ca.horzcat(*knots)  # knots 1..N
    m1, s1, c1 = (kn[kv[name], :] for name in ("measure", "roll_a", "roll_b"))
    dm1, ds1, dc1 = (kn[kv[name], :] for name in ("d_measure", "d_roll_a", "d_roll_b"))
    zero = ca.MX.zeros(nd, 1)
    att0 = x0[layout.attitude]
    a0, b0 = form.roll_parts(att0)
    roll = form.unwrap_roll(ca.horzcat(a0, s1), ca.horzcat(b0, c1))
    droll = ca.horzcat(zero, form.roll_gradient(s1, c1, ds1, dc1))
    measure = form.clip_measure(ca.horzcat(form.pitch_measure(att0), m1))
    dmeasure = ca.horzcat(zero, dm1)
    outs, names = [roll, measure, droll, dmeasure], ["roll", "measure", "droll", "dmeasure"]
    if st.heading:
        h1, g1 = (kn[kv[name], :] for name in ("heading_a", "heading_b"))
        dh1, dg1 = (kn[kv[name], :] for name in ("d_heading_a", "d_heading_b"))
        ha0, hb0 = form.heading_parts(att0)
        outs.append(form.unwrap_roll(ca.horzcat(ha0, h1), ca.horzcat(hb0, g1)))
        outs.append(ca.horzcat(zero, form.roll_gradient(h1, g1, dh1, dg1)))
        names += ["heading", "dheading"]
    return ca.Function("plan_sens", [z, p], outs, ["z", "p"], names)


def _jac_g_function(ns: NlpStructure, sparsity: ca.Sparsity) -> ca.Function:
    """``nlp_jac_g(x, p) -> (g, jac_g_x)`` of `_nlp` from `sensitivity_function`: the constraint
    Jacobian assembled from the flight's forward sensitivities (one sweep) instead of CasADi's
    directional derivatives of the whole flight (one sweep per direction), projected onto the
    Jacobian's structural sparsity ``sparsity``."""
    st = ns.structure
    sym = _nlp_symbols(ns)
    zeta = sym.zeta
    # sensitivities to the free variables only, in their order: dz[free] / dws = diag(scale)
    sens = sensitivity_function(st, ns.free)(sym.z, sym.flight_p)
    roll, measure, droll, dmeasure = sens[:4]
    dz = ca.DM(np.diag(ns.scale))
    k0 = st.steps[0]
    if ns.objective == "pitch-at-target":
        m, jm = measure[0, -1], ca.mtimes(dmeasure[:, -1].T, dz)
    else:
        m, jm = measure[0, k0:].T, ca.mtimes(dmeasure[:, k0:].T, dz)
        if sym.select is not None:
            m, jm = ca.mtimes(sym.select, m), ca.mtimes(sym.select, jm)
    mm = ns.n_measure
    ones = ca.DM.ones(mm, 1)

    def row(d_free, d_zeta):
        """A block of Jacobian rows, its columns in the order of `NlpStructure.variables`."""
        parts = {"free": d_free, "zeta": d_zeta}
        return ca.horzcat(*(parts[n] for n in ns.variables.names))

    g = [roll[0, -1] - sym.target_roll]
    rows = [row(ca.mtimes(droll[:, -1].T, dz), 0)]
    if st.heading:
        heading, dheading = sens[4:6]
        g.append(heading[0, -1] - sym.target_heading)
        rows.append(row(ca.mtimes(dheading[:, -1].T, dz), 0))
    g += [m + zeta, zeta - m]
    rows += [row(jm, ones), row(-jm, ones)]
    if ns.cone:
        g.append(_cone(sym))
        grad = {n: 2 * sym.named[n] * sym.cone_c for n in TILTS}
        dcone = ca.horzcat(*(grad.get(n, 0) for n in ns.free))
        rows.append(row(ca.mtimes(dcone, dz), 0))
    jac = ca.project(ca.vertcat(*rows), sparsity)
    return ca.Function("nlp_jac_g", [sym.x, sym.p], [ca.vertcat(*g), jac], ["x", "p"], ["g", "jac_g_x"])
