"""The NLP of a street plan (`planner.plan.street_problem`): the least peak pitch that lands the trick.

Variables: the decisions ``z`` (`FLICK`) divided by `FLICK_SCALE` and an epigraph variable ``zeta``.
Minimise ``zeta + REGULARISATION * |(z - z_rider) / scale|^2`` subject to

- the unwrapped roll at the target time equal to the trick's (``roll(T) = target``);
- ``-zeta <= sin(pitch_k) <= zeta`` at every knot after the start (the peak |pitch|, a smooth
  epigraph; the start's pitch is the pop's, no flick changes it);
- the peak force ``peak_share(a) J / d <= force_max_N`` (the rider's pulse shape ``a``) and the
  direction in the cone ``p^2 + q^2 <= tan^2`` (tilts in the board's frame);
- the box of `StreetPlanProblem.bounds`.

The small pull towards the rider's own flick picks, among flicks of (nearly) the same peak pitch,
the one nearest to what the rider did: where the peak is set by the pop (the start's pitch), every
flick that lands is as good and the change asked for is the least.

IPOPT (limited-memory Hessian) from the rider's flick clipped into the box and from a few starts
about it; the best plan on the target is kept.  The NLP's oracle, gradient and constraint Jacobian
are compiled through the disk cache (`dynamics.compiled`), one library per step structure.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import cached_compile_all
from kickflip.dynamics.effects import registry_cache
from kickflip.dynamics.errors import SolverError
from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.model import get_model
from kickflip.planner.fit.flick_pulse import peak_share
from kickflip.planner.plan.functions import SQP_QPSOLVER, sqp_available, use_compiled
from kickflip.planner.plan.street_problem import (
    FLICK,
    FLICK_SCALE,
    StreetPlanProblem,
    _params,
    street_flight_function,
)

#: weight of the pull towards the rider's flick (in sin(pitch) per squared scaled change: a change of
#: one `FLICK_SCALE` in every decision costs what 0.004 deg of peak pitch does)
REGULARISATION = 1e-5
#: a plan lands its target when its roll is this close, deg
ON_TARGET_DEG = 0.05
#: starts beside the rider's own flick (drawn about it, seeded)
EXTRA_STARTS = 1
MAX_ITER = 150
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-8,
    "ipopt.constr_viol_tol": 1e-6,
    "ipopt.hessian_approximation": "limited-memory",
    "ipopt.max_iter": MAX_ITER,
}


@dataclass(frozen=True)
class StreetPlanSolution:
    """The plan: decisions ``z`` (`FLICK`), its peak |pitch| and roll error (deg), the solver's status,
    the starts tried (their decisions and peaks), time (s)."""

    z: np.ndarray
    max_abs_pitch_deg: float
    roll_error_deg: float
    status: str
    iterations: int
    starts: tuple[dict, ...]
    solve_time_s: float

    @property
    def values(self) -> dict[str, float]:
        return {n: float(v) for n, v in FLICK.unpack(self.z).items()}


@registry_cache(maxsize=4)
def _nlp_params(nx: int) -> VariableLayout:
    return VariableLayout.of(
        ("flight", _params(nx).size), ("target_rad", ()), ("tan2", ()), ("fmax", ()), ("rider", FLICK.size)
    )


@registry_cache(maxsize=16)
def _nlp(steps: tuple[int, int, int], keep: tuple[str, ...]):
    """The NLP's (x, p) -> (f, g) oracle, its gradient and constraint Jacobian, and ``lbg``, ``ubg``."""
    nx = get_model("rigid").nx
    pl = _nlp_params(nx)
    x = ca.MX.sym("x", FLICK.size + 1)
    p = pl.symbol("p")
    pv = pl.unpack(p)
    scale = ca.DM(FLICK_SCALE)
    z = x[: FLICK.size] * scale
    zeta = x[FLICK.size]
    zv = FLICK.unpack(z)
    share = peak_share(_params(nx).unpack(pv["flight"])["shape"])
    roll, measure, *_ = street_flight_function(steps, keep)(z, pv["flight"])
    m = measure[0, 1:].T
    dz = (z - pv["rider"]) / scale
    f = zeta + REGULARISATION * ca.sumsqr(dz)
    g = ca.vertcat(
        roll[0, -1] - pv["target_rad"],
        m + zeta,
        zeta - m,
        share * zv["impulse_Ns"] - pv["fmax"] * zv["duration_s"],
        zv["dir_p"] ** 2 + zv["dir_q"] ** 2 - pv["tan2"],
    )
    nm = m.shape[0]
    lbg = np.concatenate([[0.0], np.zeros(2 * nm), [-np.inf, -np.inf]])
    ubg = np.concatenate([[0.0], np.full(2 * nm, np.inf), [0.0, 0.0]])
    oracle = ca.Function("street_plan_nlp", [x, p], [f, g], ["x", "p"], ["f", "g"])
    both = ca.Function(
        "street_plan_jac_fg",
        [x, p],
        [f, ca.gradient(f, x), g, ca.jacobian(g, x)],
        ["x", "p"],
        ["f", "grad_f", "g", "jac_g"],
    )
    return (oracle, both), lbg, ubg


def _ipopt_derivatives(both: ca.Function) -> tuple[ca.Function, ca.Function]:
    """IPOPT's objective gradient and constraint Jacobian from the one (compiled) derivative function."""
    x, p = both.mx_in()
    f, grad_f, g, jac_g = both(x, p)
    return (
        ca.Function("street_plan_grad_f", [x, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
        ca.Function("street_plan_jac_g", [x, p], [g, jac_g], ["x", "p"], ["g", "jac_g_x"]),
    )


#: the compiled oracle has no derivatives of its own: no multiplier post-processing
_COMPILED_ORACLE = {
    "no_nlp_grad": True,
    "calc_lam_p": False,
    "calc_lam_x": False,
    "calc_f": False,
    "calc_g": False,
}
SQP_OPTIONS = {
    "qpsol": SQP_QPSOLVER,
    "qpsol_options": {"error_on_fail": False},
    "hessian_approximation": "limited-memory",
    "max_iter": MAX_ITER,
    "tol_pr": 1e-7,
    "tol_du": 1e-7,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
    "print_time": False,
    "show_eval_warnings": False,
}


@registry_cache(maxsize=16)
def _solvers(steps: tuple[int, int, int], keep: tuple[str, ...], compiled: bool) -> tuple[ca.Function, ...]:
    """The local solvers: CasADi's active-set SQP (when this CasADi has DAQP; the planner's choice,
    `planner.plan.nlp`: far fewer iterations than IPOPT on a tiny NLP), then IPOPT."""
    fns, _, _ = _nlp(steps, keep)
    out = cached_compile_all(list(fns), prefix="kickflip_street_plan") if compiled else list(fns)
    solvers = []
    if out[0] is not fns[0]:
        if sqp_available():
            opts = {**SQP_OPTIONS, **_COMPILED_ORACLE, "jac_fg": out[1]}
            solvers.append(ca.nlpsol("street_plan_sqp", "sqpmethod", out[0], opts))
        grad_f, jac_g = _ipopt_derivatives(out[1])
        opts = {**IPOPT_OPTIONS, **_COMPILED_ORACLE, "grad_f": grad_f, "jac_g": jac_g}
        solvers.append(ca.nlpsol("street_plan", "ipopt", out[0], opts))
        return tuple(solvers)
    x, p = fns[0].mx_in()
    f, g = fns[0](x, p)
    nlp = {"x": x, "p": p, "f": f, "g": g}
    if sqp_available():
        solvers.append(ca.nlpsol("street_plan_sqp", "sqpmethod", nlp, SQP_OPTIONS))
    solvers.append(ca.nlpsol("street_plan", "ipopt", nlp, IPOPT_OPTIONS))
    return tuple(solvers)


def solve_street_plan(
    problem: StreetPlanProblem, seed: int = 0, extra_starts: int = EXTRA_STARTS, progress=None
) -> StreetPlanSolution:
    """The least-peak-pitch flick that lands ``problem``'s trick, from the rider's flick and
    ``extra_starts`` starts about it; `SolverError` when none lands it."""
    t_all = time.perf_counter()
    pr = problem
    solvers = _solvers(pr.steps, pr.keep, use_compiled())
    _, lbg, ubg = _nlp(pr.steps, pr.keep)
    nx = get_model("rigid").nx
    lo, hi = pr.bounds()
    rider = np.clip(pr.rider, lo, hi)
    rider = np.where(np.isfinite(rider), rider, 0.5 * (lo + hi))
    p = _nlp_params(nx).pack(
        flight=pr.flight_p,
        target_rad=math.radians(pr.target_deg),
        tan2=pr.tan_cone**2,
        fmax=pr.force_max_N,
        rider=rider,
    )
    rng = np.random.default_rng(seed)
    starts = [_feasible_start(rider, lo, hi, pr)]
    for _ in range(extra_starts):
        w = rider + rng.normal(0.0, 1.0, FLICK.size) * FLICK_SCALE
        starts.append(_feasible_start(np.clip(w, lo, hi), lo, hi, pr))
    inf = np.array([np.inf])
    lbx = np.concatenate([lo / FLICK_SCALE, [0.0]])
    ubx = np.concatenate([hi / FLICK_SCALE, inf])
    tried, best = [], None
    for k, w0 in enumerate(starts):
        ev = pr.evaluate(w0)
        zeta0 = math.sin(math.radians(min(ev["max_abs_pitch_deg"], 89.0))) * 1.01
        t = time.perf_counter()
        x0 = np.concatenate([w0 / FLICK_SCALE, [zeta0]])
        iters, names = 0, []
        for solver in solvers:  # the SQP; IPOPT from the same start where it does not land the trick
            sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            stats = solver.stats()
            iters += int(stats.get("iter_count", 0))
            names.append("sqp" if solver.name().endswith("sqp") else "ipopt")
            z = np.clip(np.asarray(sol["x"]).ravel()[: FLICK.size] * FLICK_SCALE, lo, hi)
            ev = pr.evaluate(z)
            err = ev["roll_target_deg"] - pr.target_deg
            if abs(err) <= ON_TARGET_DEG:
                break
        entry = {
            "start": k,
            "max_abs_pitch_deg": ev["max_abs_pitch_deg"],
            "roll_error_deg": err,
            "status": str(stats.get("return_status", "unknown")),
            "solver": ", then ".join(names),
            "iterations": iters,
            "solve_s": time.perf_counter() - t,
        }
        tried.append(entry)
        if progress is not None:
            progress(
                f"plan: start {k + 1}/{len(starts)}: peak |pitch| {ev['max_abs_pitch_deg']:.2f} deg, roll "
                f"error {err:+.3f} deg ({entry['solver']}: {entry['status']}, {iters} iterations)"
            )
        if abs(err) <= ON_TARGET_DEG and (
            best is None or entry["max_abs_pitch_deg"] < best[1]["max_abs_pitch_deg"]
        ):
            best = (z, entry)
    if best is None:
        raise SolverError(
            f"trick {pr.window.index}: no flick within the [plan] bounds lands the "
            f"{pr.trick_kind.replace('_', ' ')} by {pr.target_s:.3f} s (closest roll error "
            f"{min(abs(e['roll_error_deg']) for e in tried):.1f} deg from {len(starts)} starts)"
        )
    z, entry = best
    return StreetPlanSolution(
        z=z,
        max_abs_pitch_deg=float(entry["max_abs_pitch_deg"]),
        roll_error_deg=float(entry["roll_error_deg"]),
        status=entry["status"],
        iterations=entry["iterations"],
        starts=tuple(tried),
        solve_time_s=time.perf_counter() - t_all,
    )


def _feasible_start(w: np.ndarray, lo: np.ndarray, hi: np.ndarray, pr: StreetPlanProblem) -> np.ndarray:
    """``w`` with its peak force and direction moved inside their limits (the solver starts inside)."""
    w = np.array(w, float)
    ij, idur = FLICK.index("impulse_Ns"), FLICK.index("duration_s")
    w[ij] = min(w[ij], 0.95 * pr.force_max_N * w[idur] / pr.peak_share)
    ip, iq = FLICK.index("dir_p"), FLICK.index("dir_q")
    r = math.hypot(w[ip], w[iq])
    if r > 0.95 * pr.tan_cone:
        w[[ip, iq]] *= 0.95 * pr.tan_cone / r
    return np.clip(w, lo, hi)
