"""``plan``: screen, refine the best starts by local solves (SQP, IPOPT), report the best.

The report of a plan comes from `dynamics.simulate.simulate` (the same code and
1 ms step as ``kickflip simulate``) sampled at `REPORT_FS_HZ`, so a user
re-simulating the planned flick gets the reported numbers (the plan itself is
optimised on the coarser `planner.plan.problem.PLAN_MAX_STEP_S` grid, see there).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.errors import SolverError
from kickflip.dynamics.integrators import DEFAULT_MAX_STEP_S
from kickflip.dynamics.simulate import Trajectory, simulate
from kickflip.planner.plan.nlp import SOLVERS, LocalSolution, PlanNLP
from kickflip.planner.plan.problem import VARIABLES, PlanProblem, default_local, default_starts
from kickflip.planner.plan.screening import objective_deg as screened_objective_deg
from kickflip.planner.plan.screening import screen
from kickflip.planner.plan.variables import plan_values, with_values

#: output rate of the reported trajectories, Hz (peak pitch on a 0.5 ms grid)
REPORT_FS_HZ = 2000.0
#: extra local solves (from the next best screened starts) when none of the first ones converged on
#: the target roll
FALLBACK_LOCAL = 3
#: the seed paper's two plans (section 4.3), as changes to the experiment's flick (`PLAN` names)
PAPER_PLANS: dict[str, dict[str, float]] = {
    "paper_force_7.1N": {"force_N": 7.1},
    "paper_point_69.5_59.5mm": {"point_x_m": 0.0695, "point_y_m": 0.0595},
}


@dataclass(frozen=True)
class PlanResult:
    """The best plan ``z`` (`planner.plan.variables.PLAN`; by name: `values`), its objective (deg),
    every local solve and timings (s)."""

    problem: PlanProblem
    z: np.ndarray
    objective_deg: float
    status: str
    locals: tuple[LocalSolution, ...]
    screen_s: float
    solve_s: float
    total_s: float
    n_screened: int
    #: the local solver asked for (`planner.plan.nlp.SOLVERS`)
    solver: str = SOLVERS[0]

    @property
    def values(self) -> dict[str, float]:
        """The best plan by name: ``force_N``, ``point_x_m``, ``point_y_m``, ``tilt_x``, ``tilt_y``,
        ``duration_s``."""
        return plan_values(self.z)


def _unreached_hint(problem: PlanProblem, n_screen: int) -> str:
    """What to try when no plan reaches the target: only what this run did not already do."""
    from kickflip.planner.plan.problem import VARY_GROUPS

    missing = [g for g in VARY_GROUPS if g not in problem.vary]
    tips = [f"--vary {','.join((*problem.vary, *missing))}"] if missing else []
    tips += ["a later --target-time", "wider [plan] bounds"]
    if n_screen < 1024:
        tips.append(f"--starts {max(4 * n_screen, 64)} (this run screened {n_screen})")
    return ", ".join(tips[:-1]) + " or " + tips[-1]


def solve_plan(
    problem: PlanProblem,
    n_screen: int | None = None,
    n_local: int | None = None,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    solver: str = SOLVERS[0],
) -> PlanResult:
    """Multi-start: one batched screen of ``n_screen`` plans (default: `default_starts`), a local
    solve (``solver``, see `planner.plan.nlp`) from the ``n_local`` best (default: `default_local`).

    When none of those runs ends at a converged plan on the target roll, the local solver also runs
    from the next best screened starts, up to `FALLBACK_LOCAL` more."""
    if n_local is None:
        n_local = default_local(problem)
    t_all = time.perf_counter()
    nlp = PlanNLP(problem, solver=solver)
    if n_screen is None:
        n_screen = default_starts(problem, nlp.solver)  # IPOPT when this CasADi has no QP solver for the SQP
    nlp.prepare()  # a cold start compiles the screen's and the NLP's libraries side by side
    scr = screen(problem, n_screen, n_local + FALLBACK_LOCAL, seed, progress=progress)
    starts = scr.starts
    start_objective = screened_objective_deg(problem, scr.evaluations)[scr.chosen]
    t_screen = time.perf_counter() - t_all
    sols: list[LocalSolution] = []
    for j in range(starts.shape[1]):
        good = any(s.success and s.on_target for s in sols)
        if j >= n_local and good:
            break
        sol = nlp.solve(starts[problem.free_index, j], float(start_objective[j]))
        sols.append(sol)
        if progress:
            heading = (
                f", heading error {sol.heading_error_deg:+.2e} deg"
                if problem.target_heading_deg is not None
                else ""
            )
            progress(
                f"plan: {sol.solver} from start {j + 1}: objective {sol.objective_deg:.3f} deg, "
                f"roll error {sol.roll_error_deg:+.2e} deg{heading}, {sol.status} in {sol.solve_s:.2f} s"
            )
    t_solve = time.perf_counter() - t_all - t_screen
    feasible = [s for s in sols if s.on_target]
    if not feasible:
        best_err = min(max(abs(s.roll_error_deg), abs(s.heading_error_deg)) for s in sols)
        target = f"the target roll {problem.target_deg} deg"
        if problem.target_heading_deg is not None:
            target += f" and heading {problem.target_heading_deg} deg"
        raise SolverError(
            f"no plan reaches {target} at {problem.target_s} s "
            f"(closest misses by {best_err:.1f} deg); try {_unreached_hint(problem, n_screen)}"
        )
    best = min(feasible, key=lambda s: s.objective_deg)
    return PlanResult(
        problem=problem,
        z=best.z,
        objective_deg=best.objective_deg,
        status=best.status,
        locals=tuple(sols),
        screen_s=t_screen,
        solve_s=t_solve,
        total_s=time.perf_counter() - t_all,
        n_screened=n_screen + 1,
        solver=nlp.solver,
    )


def trajectory_of(problem: PlanProblem, z: np.ndarray, t_end_s: float | None = None) -> Trajectory:
    """The plan's flight through `simulate` (same model and effects), at `REPORT_FS_HZ`."""
    return simulate(
        problem.experiment_for(z),
        problem.model,
        t_end_s=problem.target_s if t_end_s is None else t_end_s,
        fs_hz=REPORT_FS_HZ,
        max_step_s=DEFAULT_MAX_STEP_S,
        theta=problem.theta(z),
    )


def scoop_summary(problem: PlanProblem, z: np.ndarray) -> dict | None:
    """The scoop of plan ``z`` (None without one): ``force_N`` (peak, >= 0), ``point_m`` (body),
    ``direction`` (world unit vector), ``start_s``, ``duration_s``, ``impulse_Ns`` (the raised
    cosine's: half the peak times the duration)."""
    v = problem.scoop_values(z)
    if not v:
        return None
    sign = 1.0 if v["scoop.force_N"] >= 0 else -1.0
    return {
        "force_N": abs(v["scoop.force_N"]),
        "point_m": [v["scoop.point_x_m"], v["scoop.point_y_m"], 0.0],
        "direction": [sign * v[f"scoop.dir_{a}"] + 0.0 for a in "xyz"],
        "start_s": v["scoop.start_s"],
        "duration_s": v["scoop.duration_s"],
        "impulse_Ns": 0.5 * abs(v["scoop.force_N"]) * v["scoop.duration_s"],
    }


def flick_summary(problem: PlanProblem, z: np.ndarray) -> dict:
    """Spec section 6 fields of plan ``z``: the flick, and roll/pitch at the target and peak pitch;
    also the heading (unwrapped yaw) at the target, the scoop (`scoop_summary`) and the kind the
    flight lands as (``kickflip tricks``' classification of its roll and heading changes)."""
    from kickflip.sensing.sessions.kinds import classify

    e = problem.experiment_for(z)
    tr = trajectory_of(problem, z)
    k = np.searchsorted(tr.time_s, e.flick.start_s - 1e-12)
    roll, pitch, heading = (float(v) for v in tr.euler_deg[-1])
    return {
        "force_N": e.flick.force_N,
        "point_m": list(e.flick.point_m),
        "direction": list(e.flick.direction),
        "start_s": e.flick.start_s,
        "duration_s": e.flick.duration_s,
        "target_time_s": problem.target_s,
        "roll_deg": roll,
        "pitch_deg": pitch,
        "max_abs_pitch_deg": float(np.max(np.abs(tr.euler_deg[k:, 1]))),
        "heading_deg": heading,
        "scoop": scoop_summary(problem, z),
        "lands_as": classify(roll - e.initial.roll_deg, heading - e.initial.yaw_deg, e.rider.stance),
    }


def paper_plan_vectors(problem: PlanProblem) -> dict[str, np.ndarray]:
    """The paper's 7.1 N and [69.5, 59.5] mm plans applied to this experiment's flick."""
    return {name: with_values(problem.nominal(), change) for name, change in PAPER_PLANS.items()}


def bounds_reached(problem: PlanProblem, z) -> list[str]:
    """The free plan variables that sit on a bound of the box, as one phrase each."""
    lo, hi = problem.bounds()
    out = []
    for k in problem.free_index:
        span = max(float(hi[k] - lo[k]), 1e-12)
        for side, b in (("lower", lo[k]), ("upper", hi[k])):
            if abs(float(z[k]) - float(b)) <= 1e-6 * span:
                out.append(f"{VARIABLES[k]} = {float(z[k]):.4g} at its {side} bound")
    return out


def plan_report(result: PlanResult) -> dict:
    """The JSON of ``kickflip plan`` (spec section 6 plus objective, status, timings, paper plans)."""
    pr = result.problem
    rep = flick_summary(pr, result.z)
    paper = {name: flick_summary(pr, z) for name, z in paper_plan_vectors(pr).items()}
    obj_key = "max_abs_pitch_deg" if pr.objective == "peak-pitch" else "pitch_deg"
    rep.update(
        {
            "model": pr.model,
            "effects_params": dict(pr.values),
            "vary": list(pr.vary),
            "free_variables": list(pr.free),
            "objective": pr.objective,
            "objective_deg": abs(rep[obj_key]),
            "at_bound": bounds_reached(pr, result.z),
            "target_roll_deg": pr.target_deg,
            "kind": pr.trick_kind,
            "stance": pr.experiment.rider.stance,
            "target_heading_deg": pr.target_heading_deg,
            "status": result.status,
            "solve_time_s": result.total_s,
            "screen_time_s": result.screen_s,
            "ipopt_time_s": result.solve_s,
            "local_time_s": result.solve_s,
            "solver": result.solver,
            "n_screened": result.n_screened,
            "local_solutions": [
                {
                    "objective_deg": s.objective_deg,
                    "roll_error_deg": s.roll_error_deg,
                    "heading_error_deg": s.heading_error_deg,
                    "status": s.status,
                    "iterations": s.iterations,
                    "time_s": s.solve_s,
                    "solver": s.solver,
                }
                for s in result.locals
            ],
            "paper_plans": paper,
        }
    )
    return rep
