"""The two local solvers of the planning NLP: the default active-set SQP and IPOPT.

The SQP is the default because it is faster on this six-variable NLP; a user relies on it giving
IPOPT's optimum, and on every local solve ending at a converged plan on the target roll even where
the SQP stops early (a degenerate optimum: zero pitch at the target), because IPOPT then finishes.
"""

from __future__ import annotations

import json

import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.cli import main
from kickflip.planner.plan.nlp import FEASIBLE_ROLL_DEG, PlanNLP
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.screening import screen
from kickflip.planner.plan.solve import solve_plan


@pytest.mark.slow
@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_sqp_and_ipopt_find_the_same_optimum(model):
    exp = default_experiment()
    sqp = solve_plan(PlanProblem(exp, model), solver="sqp")
    ipopt = solve_plan(PlanProblem(exp, model), solver="ipopt")
    assert sqp.solver == "sqp" and ipopt.solver == "ipopt"
    assert all(s.solver == "ipopt" for s in ipopt.locals)
    # both stop at tolerances of ~1e-6 deg on the objective; 1e-4 deg is the benchmark's tightest
    assert sqp.objective_deg == pytest.approx(ipopt.objective_deg, abs=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("objective", ["peak-pitch", "pitch-at-target"])
def test_every_local_solve_ends_converged_on_the_target_roll(objective):
    pr = PlanProblem(default_experiment(), "rigid", objective=objective)
    nlp = PlanNLP(pr)
    for seed in (0, 1):
        starts = screen(pr, 32, 4, seed).starts
        for j in range(starts.shape[1]):
            sol = nlp.solve(starts[pr.free_index, j])
            assert sol.success, (seed, j, sol.solver, sol.status)
            assert abs(sol.roll_error_deg) <= FEASIBLE_ROLL_DEG
            assert sol.solver in ("sqp", "sqp, then ipopt")


@pytest.mark.slow
def test_solver_option_on_the_command_line(tmp_path, capsys):
    out = {}
    for solver in ("sqp", "ipopt"):
        path = tmp_path / f"{solver}.json"
        assert main(["plan", "--solver", solver, "--json", str(path)]) == 0
        out[solver] = json.loads(path.read_text())
        assert out[solver]["solver"] == solver
        assert out[solver]["local_solutions"][0]["solver"] in (solver, "sqp, then ipopt")
    assert out["sqp"]["objective_deg"] == pytest.approx(out["ipopt"]["objective_deg"], abs=1e-3)
    capsys.readouterr()
    assert main(["plan", "--solver", "newton"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error:")


def test_without_a_qp_solver_for_the_sqp_the_planner_uses_ipopt(monkeypatch):
    # a CasADi build without DAQP: the default solver becomes IPOPT (with its larger screen)
    monkeypatch.setattr("kickflip.planner.plan.nlp.sqp_available", lambda: False)
    res = solve_plan(PlanProblem(default_experiment(), "rigid"))
    assert res.solver == "ipopt" and res.n_screened == 64 + 1
    assert all(s.solver == "ipopt" for s in res.locals)
    assert abs(res.locals[0].roll_error_deg) <= FEASIBLE_ROLL_DEG


@pytest.mark.slow
def test_default_multistart_finds_the_thorough_optimum_for_every_seed():
    # free duration: the problem whose screen most often handed the local solve a poor basin (seeds
    # 61, 69 and 72 of these 96 before the screen judged starts by their pitch scaled to the target
    # roll); 96 default plans take about a second
    exp = default_experiment()

    def problem():
        return PlanProblem(exp, "rigid", vary=("force", "point", "direction", "duration"))

    best = min(solve_plan(problem(), 512, 4, seed=s).objective_deg for s in (100, 101))
    for seed in range(96):
        got = solve_plan(problem(), seed=seed).objective_deg
        assert got <= best + 1e-4, (seed, got, best)
