"""Planning: the multi-start plan (screen + SQP, or IPOPT) against an independent global search.

The problem is the seed paper's experiment (flick at 0.029 s for 25 ms, paper
board, target roll -360 deg at 0.329 s, the spec's ``[plan]`` bounds), all of
force, point and direction free, objective the peak |pitch| over the flight.

The independent global search is scipy's ``differential_evolution`` over the
SAME simulator (`planner.plan.screening.evaluate_batch`, the one model on the same
grid: the structure's summary function COMPILED to C and mapped over the whole
population on two threads, one call per generation: the fastest batched
evaluator there is; and, for comparison, one compiled flight per candidate), minimising
``peak |pitch| + 1 deg per deg of roll error`` (an exact penalty: larger than
the constraint's multiplier, ~0.1) plus a large penalty outside the cone, no
polishing (no gradients).  A DE point counts as feasible when its roll is within
0.01 deg of the target.  "Time to the same objective" is the time until DE's best
feasible point is within the stated tolerance of the plan's objective.  Two DE
set-ups: scipy's default population (popsize 15) and the fastest population
found by trying popsize 5, 8, 10, 15 and the strategies best1bin,
currenttobest1bin, randtobest1bin (popsize 8, best1bin: about 1.6x faster to
every tolerance; popsize 5 stalls above 0.001 deg), so the baseline is what a
user who tunes DE for this problem would get.

Timings are medians of repeated runs in this process.  The plan's time is the
steady state: a NEW `PlanProblem` each run, whose functions (built once per
problem structure and compiled through the on-disk cache of
`dynamics.compiled`) are already loaded, just as DE's compiled evaluator is.
The one-off costs are measured separately in fresh processes of
``kickflip plan``: cold (empty cache folder: generate C, compile, load), warm
(library on disk: build the graphs, generate and hash the C, load) and
interpreted (``KICKFLIP_COMPILE=0``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.optimize import brentq, differential_evolution

from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.plan.nlp import SOLVERS
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.robust import ExecutionNoise, Success, monte_carlo
from kickflip.planner.plan.screening import evaluate_batch
from kickflip.planner.plan.solve import flick_summary, paper_plan_vectors, solve_plan
from kickflip.planner.plan.variables import PLAN

TITLE = "Planning: multi-start SQP / IPOPT vs differential evolution"
DE_FEASIBLE_DEG = 0.01
TOLERANCES_DEG = (0.1, 0.01, 0.001, 0.0001)


#: a more thorough multi-start than the default (screen, local solves), timed and checked alongside it
THOROUGH = (256, 2)
#: the DE set-ups: (short name, description, population batched, popsize)
DE_SETUPS = (
    (
        "batched DE, popsize 15",
        "population in one batched call of the compiled summary, popsize 15 (scipy's default)",
        True,
        15,
    ),
    (
        "batched DE, popsize 8",
        "population in one batched call, popsize 8 (tuned: the fastest tried)",
        True,
        8,
    ),
    ("per-candidate DE", "one compiled flight per candidate, popsize 15", False, 15),
)


def _plan_times(
    repeats: int, n_screen: int | None = None, n_local: int | None = None, solver: str = SOLVERS[0]
) -> tuple[float, float, float, object]:
    """Medians of the total, screen and local-solve times (s) of ``repeats`` plans (a new problem
    each)."""
    times, screens, solves, res = [], [], [], None
    for _ in range(repeats):
        t = time.perf_counter()
        res = solve_plan(PlanProblem(default_experiment(), "rigid"), n_screen, n_local, solver=solver)
        times.append(time.perf_counter() - t)
        screens.append(res.screen_s)
        solves.append(res.solve_s)
    return float(np.median(times)), float(np.median(screens)), float(np.median(solves)), res


def _cli_run(env: dict[str, str]) -> tuple[float, float]:
    """Wall time of a fresh ``kickflip plan`` process (s) and the plan's own solve time in it (s)."""
    with tempfile.TemporaryDirectory(prefix="kickflip-bench-") as tmp:
        out = os.path.join(tmp, "plan.json")
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", "import sys; from planner.cli import main; sys.exit(main(sys.argv[1:]))"]
            + ["plan", "--json", out],
            env={**os.environ, **env},
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - t
        with open(out, encoding="utf-8") as fh:
            return wall, float(json.load(fh)["solve_time_s"])


def _first_run_costs(repeats: int) -> list[str]:
    """Fresh-process ``kickflip plan`` wall times: cold cache, warm cache, interpreter (medians)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="kickflip-cache-") as cache:
        cold = [_cli_run({"KICKFLIP_CACHE_DIR": os.path.join(cache, str(k))}) for k in range(repeats)]
        warm = [_cli_run({"KICKFLIP_CACHE_DIR": os.path.join(cache, "0")}) for _ in range(repeats)]
    interp = [_cli_run({"KICKFLIP_COMPILE": "0"}) for _ in range(repeats)]
    for label, runs in (
        ("cold cache (compiles the planning libraries)", cold),
        ("warm cache (libraries on disk)", warm),
        ("interpreter (KICKFLIP_COMPILE=0)", interp),
    ):
        wall = float(np.median([r[0] for r in runs]))
        solve = float(np.median([r[1] for r in runs]))
        rows.append(f"| {label} | {wall:.2f} s | {solve:.3f} s |")
    return rows


def _de(problem: PlanProblem, maxiter: int, seed: int, vectorized: bool, popsize: int = 15) -> dict:
    lo, hi = problem.bounds()
    free = problem.free_index
    hist: list[tuple[float, int, float, np.ndarray]] = []
    nfev = [0]
    t0 = time.perf_counter()

    def f(w: np.ndarray) -> np.ndarray:
        z = problem.full(w) if vectorized else problem.full(w)[:, None]
        over = np.maximum(
            0.0, np.hypot(z[PLAN.index("tilt_x")], z[PLAN.index("tilt_y")]) / problem.tan_cone - 1.0
        )
        if vectorized:  # the whole population in one batched call
            ev = evaluate_batch(problem, z)
        else:  # one flight per candidate, the usual way to run DE
            one = problem.evaluate(z[:, 0])
            ev = {k: np.array([one[k]]) for k in ("roll_target_deg", "max_abs_pitch_deg")}
        err = np.abs(ev["roll_target_deg"] - problem.target_deg)
        obj = ev["max_abs_pitch_deg"]
        nfev[0] += z.shape[1]
        ok = (err <= DE_FEASIBLE_DEG) & (over <= 0)
        if ok.any():
            k = int(np.argmin(np.where(ok, obj, np.inf)))
            if not hist or obj[k] < hist[-1][2]:
                hist.append((time.perf_counter() - t0, nfev[0], float(obj[k]), z[:, k].copy()))
        out = obj + 1.0 * err + 1e3 * over
        return out if vectorized else float(out[0])

    res = differential_evolution(
        f,
        list(zip(lo[free], hi[free], strict=True)),
        vectorized=vectorized,
        updating="deferred",
        popsize=popsize,
        maxiter=maxiter,
        tol=0,
        seed=seed,
        polish=False,
    )
    return {"time_s": time.perf_counter() - t0, "nfev": nfev[0], "hist": hist, "fun": float(res.fun)}


def _repair(problem: PlanProblem, z: np.ndarray) -> tuple[float, float]:
    """Put a DE point exactly on the roll constraint by its force (1-D root); its peak pitch and
    the roll error it had (a point 0.01 deg short of the target may have slightly less pitch)."""
    z = z.copy()
    err0 = problem.evaluate(z)["roll_target_deg"] - problem.target_deg

    k = PLAN.index("force_N")

    def miss(force: float) -> float:
        z[k] = force
        return problem.evaluate(z)["roll_target_deg"] - problem.target_deg

    f0 = float(z[k])
    z[k] = brentq(miss, 0.98 * f0, min(1.02 * f0, problem.experiment.plan.force_max_N), xtol=1e-10)
    return problem.evaluate(z)["max_abs_pitch_deg"], err0


def run(quick: bool) -> str:
    problem = PlanProblem(default_experiment(), "rigid")
    solve_plan(problem)  # warm-up: imports, first CasADi builds, compiled libraries loaded
    t_plan, t_screen, t_local, res = _plan_times(5 if quick else 9)  # the defaults of `kickflip plan`
    solve_plan(PlanProblem(default_experiment(), "rigid"), *THOROUGH)  # the same structure: no build
    t_thorough, _, _, res_thorough = _plan_times(5 if quick else 9, *THOROUGH)
    solve_plan(PlanProblem(default_experiment(), "rigid"), solver="ipopt")  # its own NLP library
    t_ip, t_ip_screen, t_ip_local, res_ip = _plan_times(5 if quick else 9, solver="ipopt")
    obj = res.objective_deg
    v = res.values
    lines = [
        "Paper experiment, rigid model, all of force, point, direction free, objective peak |pitch| "
        "(flick start to target time).",
        "",
        "| | value |",
        "|---|---|",
        f"| plan objective (peak pitch) | {obj:.4f} deg |",
        f"| plan time, steady state, `kickflip plan` defaults (median; screen {res.n_screened} + "
        f"{len(res.locals)} local solve, {res.solver.upper()}) "
        f"| {t_plan * 1e3:.1f} ms (screen {t_screen * 1e3:.1f} ms, {res.solver.upper()} "
        f"{t_local * 1e3:.1f} ms: {', '.join(str(s.iterations) for s in res.locals)} iterations) |",
        f"| the same with IPOPT (`--solver ipopt`) | {t_ip * 1e3:.1f} ms (screen {t_ip_screen * 1e3:.1f} ms, "
        f"IPOPT {t_ip_local * 1e3:.1f} ms: {', '.join(str(s.iterations) for s in res_ip.locals)} "
        f"iterations), objective {res_ip.objective_deg:.4f} deg ({res_ip.objective_deg - obj:+.1e} deg) |",
        f"| thorough multi-start (--starts {THOROUGH[0]} --local {THOROUGH[1]}), steady state | "
        f"{t_thorough * 1e3:.1f} ms, objective {res_thorough.objective_deg:.4f} deg "
        f"({res_thorough.objective_deg - obj:+.1e} deg from the default's) |",
        f"| plan: F, point, direction | {v['force_N']:.3f} N, [{v['point_x_m'] * 1e3:.1f}, "
        f"{v['point_y_m'] * 1e3:.1f}] mm, tilt ({v['tilt_x']:.3f}, {v['tilt_y']:.3f}) |",
    ]

    # one-off costs in fresh processes
    lines += [
        "",
        "`kickflip plan` (all of force, point, direction free) in a fresh process, median of "
        f"{2 if quick else 3}: wall time including Python start-up and imports, and the plan's "
        "`solve_time_s` (screen + local solve, including building and loading its functions):",
        "",
        "| fresh process | wall time | solve_time_s |",
        "|---|---|---|",
        *_first_run_costs(2 if quick else 3),
    ]

    # the paper's plans in the same (rigid) physics
    lines += [
        "",
        "| plan in rigid physics | roll at 0.329 s | pitch at 0.329 s | peak pitch | gain of the optimum |",
    ]
    lines += ["|---|---|---|---|---|"]
    best = flick_summary(problem, res.z)
    lines.append(
        f"| optimum (this planner) | {best['roll_deg']:.2f} | {best['pitch_deg']:.2f} | "
        f"{best['max_abs_pitch_deg']:.2f} | - |"
    )
    for name, z in paper_plan_vectors(problem).items():
        s = flick_summary(problem, z)
        gain = 1 - best["max_abs_pitch_deg"] / s["max_abs_pitch_deg"]
        lines.append(
            f"| {name} | {s['roll_deg']:.2f} | {s['pitch_deg']:.2f} | {s['max_abs_pitch_deg']:.2f} | "
            f"{gain * 100:.0f} % less peak pitch |"
        )

    # the independent global search: population batched (default and tuned popsize), one flight per candidate
    maxiter = 150 if quick else 800
    ratios: dict[str, float] = {}
    for name, label, vectorized, popsize in DE_SETUPS:
        seeds = (1,) if quick or not vectorized else (1, 2, 3)
        runs = [_de(problem, maxiter, sd, vectorized, popsize) for sd in seeds]
        de = runs[0]
        de_best = de["hist"][-1][2] if de["hist"] else float("nan")
        repaired, err0 = _repair(problem, de["hist"][-1][3]) if de["hist"] else (float("nan"), 0.0)
        lines += [
            "",
            f"differential_evolution ({label}), seeds {list(seeds)}: {maxiter} generations, "
            f"{de['nfev']} evaluations in {np.median([r['time_s'] for r in runs]):.1f} s (median); seed "
            f"{seeds[0]}: best feasible (|roll error| <= {DE_FEASIBLE_DEG} deg) "
            f"peak pitch {de_best:.5f} deg at roll error {err0:+.4f} deg; put exactly on the target roll "
            f"(force root) {repaired:.5f} deg.  Objective gap plan - DE (on the constraint) = "
            f"{obj - repaired:+.5f} deg "
            f"({'plan matches or beats DE' if obj <= repaired + 1e-6 else 'DE is better'}).",
            "",
            "| tolerance on the objective | DE time to reach it (median over seeds) | DE evaluations | "
            "time ratio DE / plan (defaults, steady state) | "
            f"ratio DE / thorough plan ({THOROUGH[0]} starts, {THOROUGH[1]} local) | "
            "ratio DE / plan with IPOPT |",
            "|---|---|---|---|---|---|",
        ]
        for tol in TOLERANCES_DEG:
            hits = [next((h for h in r["hist"] if h[2] <= obj + tol), None) for r in runs]
            if any(h is None for h in hits):
                t_max = max(r["time_s"] for r in runs)
                reached = sum(h is not None for h in hits)
                lines.append(
                    f"| {tol} deg | not reached by {len(hits) - reached} of {len(hits)} runs in "
                    f"{t_max:.1f} s | > {de['nfev']} | > {t_max / t_plan:.0f} | > {t_max / t_thorough:.0f} | "
                    f"> {t_max / t_ip:.0f} |"
                )
            else:
                t_hit = float(np.median([h[0] for h in hits]))
                n_hit = int(np.median([h[1] for h in hits]))
                ratios[f"{name}|{tol}"] = t_hit / t_plan
                lines.append(
                    f"| {tol} deg | {t_hit:.2f} s | {n_hit} | {t_hit / t_plan:.0f} | "
                    f"{t_hit / t_thorough:.0f} | {t_hit / t_ip:.0f} |"
                )
    tight = TOLERANCES_DEG[-1]
    summary = (
        ", ".join(
            f"{ratios[f'{name}|{tight}']:.0f}x ({name})"
            for name, *_ in DE_SETUPS
            if f"{name}|{tight}" in ratios
        )
        or f"not measured: DE did not get that close in {maxiter} generations (the tables give lower bounds)"
    )
    lines += [
        "",
        f"Time ratio DE / plan to the plan's objective within {tight} deg (the plan's own objective is "
        f"converged far below that: its SQP and IPOPT runs agree to 1e-6 deg): {summary}.",
        "",
    ]

    # the screen's reliability over seeds
    seeds = range(2 if quick else 16)
    objs = [solve_plan(PlanProblem(default_experiment(), "rigid"), seed=s).objective_deg for s in seeds]
    thorough = [
        solve_plan(PlanProblem(default_experiment(), "rigid"), *THOROUGH, seed=s).objective_deg for s in seeds
    ]
    lines += [
        f"Multi-start reliability: seeds {seeds.start}..{seeds.stop - 1} give objectives "
        f"{min(objs):.6f} .. {max(objs):.6f} deg (defaults), {min(thorough):.6f} .. {max(thorough):.6f} deg "
        f"(thorough: {THOROUGH[0]} starts, {THOROUGH[1]} local solves).",
    ]

    # Monte Carlo robustness throughput
    n = 10_000
    monte_carlo(problem, res.z, n=n)  # compile
    t = time.perf_counter()
    rep = monte_carlo(problem, res.z, ExecutionNoise(), Success(), n=n)
    dt = time.perf_counter() - t
    lines += [
        "",
        f"Monte Carlo robustness of the optimum: {n} flips in {dt:.2f} s ({n / dt:.0f} flips/s, compiled "
        f"batch), P(|roll - target| <= 30 deg and peak pitch <= 30 deg) = {rep.probability:.3f} "
        f"+- {rep.stderr:.3f} under force 10 %, point 5 mm, direction 5 deg (1 sigma); roll std "
        f"{rep.roll_std_deg:.1f} deg.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(run("--quick" in sys.argv))
