"""Monte Carlo robustness of plans under execution noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.plan.problem import PlanProblem, direction_from_tilt
from kickflip.planner.plan.robust import ExecutionNoise, Success, draws, monte_carlo, optimise_robust, perturb
from kickflip.planner.plan.screening import evaluate_batch
from kickflip.planner.plan.solve import solve_plan
from kickflip.planner.plan.variables import PLAN, plan_values, with_values


@pytest.fixture(autouse=True, scope="module")
def _cold_compile_cache(tmp_path_factory):
    # CI starts with no compiled planning libraries: compile into a fresh folder, never the user's cache
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("KICKFLIP_CACHE_DIR", str(tmp_path_factory.mktemp("kickflip-cache")))
        yield


N = 512  # one compiled batch size for the whole module (one compile)


@pytest.fixture(scope="module")
def planned():
    pr = PlanProblem(default_experiment(), "rigid")
    return pr, solve_plan(pr, n_screen=128, n_local=1).z


@pytest.mark.slow
def test_without_noise_success_is_certain_or_impossible(planned):
    pr, z = planned
    peak = pr.evaluate(z)["max_abs_pitch_deg"]
    quiet = ExecutionNoise(0.0, 0.0, 0.0)
    assert monte_carlo(pr, z, quiet, Success(1.0, peak + 0.5), n=N).probability == 1.0
    assert monte_carlo(pr, z, quiet, Success(1.0, peak - 0.5), n=N).probability == 0.0


@pytest.mark.slow
def test_batched_flips_equal_one_by_one_flights(planned):
    pr, z = planned
    zs = perturb(pr, z, ExecutionNoise(), draws(N, 5))
    ev = evaluate_batch(pr, zs, compiled=True)
    for k in range(0, N, 97):
        one = pr.evaluate(zs[:, k])
        assert abs(one["roll_target_deg"] - ev["roll_target_deg"][k]) < 1e-6
        assert abs(one["max_abs_pitch_deg"] - ev["max_abs_pitch_deg"][k]) < 1e-6


def test_execution_noise_has_the_stated_spread():
    # away from the deck edge, so clipping to the deck does not shrink the spread
    pr = PlanProblem(default_experiment(), "rigid")
    z = with_values(pr.nominal(), {"point_y_m": 0.03, "tilt_x": 0.2, "tilt_y": -0.1})
    n = 20_000  # relative standard error of a std estimate: 1/sqrt(2n) = 0.5 %; allow 3 %
    noise = ExecutionNoise(0.10, 0.005, 5.0)
    zs = perturb(pr, z, noise, draws(n, 3))
    v0, vs = plan_values(z), PLAN.unpack(zs)
    assert np.std(vs["force_N"] / v0["force_N"]) == pytest.approx(0.10, rel=0.03)
    assert np.std(vs["point_x_m"]) == pytest.approx(0.005, rel=0.03)
    assert np.std(vs["point_y_m"]) == pytest.approx(0.005, rel=0.03)
    u = direction_from_tilt(v0["tilt_x"], v0["tilt_y"])
    v = np.array([direction_from_tilt(a, b) for a, b in zip(vs["tilt_x"], vs["tilt_y"], strict=True)])
    angle = np.arccos(np.clip(v @ u, -1, 1))
    # two independent perpendicular tilts of std sigma: E[angle^2] = 2 sigma^2
    assert math.sqrt(np.mean(angle**2) / 2) == pytest.approx(math.radians(5.0), rel=0.03)


@pytest.mark.slow
def test_optimising_the_probability_repairs_a_poor_plan(planned):
    pr, z = planned
    poor = z.copy()
    poor[0] *= 0.85  # 15 % too little force: lands about 50 deg short
    success = Success(roll_tol_deg=30.0, pitch_limit_deg=30.0)
    before = monte_carlo(pr, poor, ExecutionNoise(), success, n=N, seed=11).probability
    better = optimise_robust(pr, poor, ExecutionNoise(), success, n_search=N, max_evals=60, seed=12)
    after = monte_carlo(pr, better, ExecutionNoise(), success, n=N, seed=11).probability
    # binomial standard error at n = 512 is at most 0.022; demand a gain of 10 of them
    assert after > before + 0.22, (before, after)
