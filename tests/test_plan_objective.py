"""What the planner optimises: least peak pitch, and why the paper's pitch-at-target is a poor criterion."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.solve import solve_plan
from kickflip.planner.plan.sweep import sweep
from kickflip.planner.plan.variables import PLAN, with_values


@pytest.mark.slow
def test_pitch_at_target_hides_a_large_sway_that_peak_pitch_avoids():
    exp = default_experiment()
    peak_plan = solve_plan(PlanProblem(exp, "rigid"), n_screen=128, n_local=1)
    at_target = PlanProblem(exp, "rigid", objective="pitch-at-target")
    tgt = solve_plan(at_target, n_screen=128, n_local=1)
    ev = at_target.evaluate(tgt.z)
    # the paper's criterion is met (pitch passes through zero at the target) ...
    assert abs(ev["pitch_target_deg"]) < 1.0
    # ... by a flight that sways far more than the least-peak plan
    assert ev["max_abs_pitch_deg"] > peak_plan.objective_deg + 20.0


@pytest.mark.slow
def test_no_feasible_neighbour_has_less_peak_pitch():
    # move point and direction at random inside the bounds near the optimum, put the force back
    # on the roll constraint (root of roll - target), and compare the peak pitch
    pr = PlanProblem(default_experiment(), "rigid")
    best = solve_plan(pr, n_screen=256, n_local=2)
    lo, hi = pr.bounds()
    rng = np.random.default_rng(0)
    worse = 0
    for _ in range(12):
        z = best.z.copy()
        point = [PLAN.index("point_x_m"), PLAN.index("point_y_m")]
        tilts = [PLAN.index("tilt_x"), PLAN.index("tilt_y")]
        z[point] = np.clip(z[point] + rng.normal(0, 0.004, 2), lo[point], hi[point])
        t = z[tilts] + rng.normal(0, 0.05, 2)
        z[tilts] = t * min(1.0, pr.tan_cone / np.hypot(*t))

        def miss(force, z=z):
            zz = with_values(z, {"force_N": force})
            return pr.evaluate(zz)["roll_target_deg"] - pr.target_deg

        if miss(1.0) * miss(10.0) > 0:
            continue
        z = with_values(z, {"force_N": brentq(miss, 1.0, 10.0, xtol=1e-6)})
        # 1e-3 deg: the optimiser's own tolerance is far tighter; this only absorbs round-off
        assert pr.evaluate(z)["max_abs_pitch_deg"] >= best.objective_deg - 1e-3
        worse += 1
    assert worse >= 8  # most neighbours were really compared


def test_sweeps_reproduce_the_papers_trends():
    exp = default_experiment()
    problems = {m: PlanProblem(exp, m, ("force",)) for m in ("rigid", "paper")}
    force = sweep(problems, "force", 21)["series"][0]
    for m in problems:  # Figure 15: more force, more (negative) roll
        assert np.all(np.diff(force["roll_deg"][m]) < 0)
    direction = sweep(problems, "direction", 21)
    for s in direction["series"]:  # Figure 17: the roll is largest near (0, 0, -1), falling off both ways
        r = s["roll_deg"]["paper"]
        assert abs(s["x"][np.argmin(r)]) <= 0.1 + 1e-12  # one grid step of c from zero
        assert max(r[0], r[-1]) > 0.75 * r[10]
    point = sweep(problems, "point", 21)
    x_series, y_series = point["series"]
    for m in problems:  # Figure 16: y matters much more than x
        assert np.ptp(y_series["roll_deg"][m]) > 3 * np.ptp(x_series["roll_deg"][m])
