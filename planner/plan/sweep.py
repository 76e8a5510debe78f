"""One-factor sweeps of the roll at the target time (the seed paper's Figures 15-17).

``force``      the force magnitude from 0 to ``[plan] force_max_N``;
``point``      the application point's x and y, each moved by ``delta`` from the
               experiment's point (the paper's Figure 16 axis), on the deck;
``direction``  the direction vector ``(c, 0, -1)`` and ``(0, c, -1)`` (normalised)
               for components ``c`` from -1 to 1 (Figure 17).

Every series is one batched evaluation (`planner.plan.screening.evaluate_batch`) per
model, the other factors at the experiment's values.
"""

from __future__ import annotations

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.screening import evaluate_batch
from kickflip.planner.plan.variables import PLAN, TILTS, plan_values

FACTORS = ("force", "point", "direction")


def _series(problem: PlanProblem, factor: str, n: int) -> tuple[list[dict], str, float]:
    z0 = problem.nominal()
    v0 = plan_values(z0)
    exp = problem.experiment
    if factor == "force":
        x = np.linspace(0.0, exp.plan.force_max_N, n)
        zs = np.tile(z0[:, None], (1, n))
        zs[PLAN.index("force_N")] = x
        return [{"label": "force magnitude", "x": x, "z": zs}], "force (N)", v0["force_N"]
    if factor == "point":
        half_l, half_w = exp.board.length_m / 2, exp.board.width_m / 2
        px, py = v0["point_x_m"], v0["point_y_m"]
        hi = min(half_l - px, half_w - py)
        lo = max(-half_l - px, -half_w - py, -0.04)
        if not hi > lo:
            raise InputError("sweep point: the experiment's point leaves no room on the deck")
        d = np.linspace(lo, hi, n)
        out = []
        for name, label in (("point_x_m", "x changed"), ("point_y_m", "y changed")):
            zs = np.tile(z0[:, None], (1, n))
            zs[PLAN.index(name)] = v0[name] + d
            out.append({"label": label, "x": d * 1e3, "z": zs})
        return out, "change of the point coordinate (mm)", 0.0
    if factor == "direction":
        c = np.linspace(-1.0, 1.0, n)
        out = []
        for name, label in (("tilt_x", "vector (c, 0, -1)"), ("tilt_y", "vector (0, c, -1)")):
            zs = np.tile(z0[:, None], (1, n))
            for tilt in TILTS:
                zs[PLAN.index(tilt)] = 0.0
            zs[PLAN.index(name)] = c
            out.append({"label": label, "x": c, "z": zs})
        return out, "direction component c", 0.0
    raise InputError(f"sweep: unknown factor {factor!r}; choose from {', '.join(FACTORS)}")


def sweep(problems: dict[str, PlanProblem], factor: str, n: int = 41) -> dict:
    """Roll and pitch at the target time of one factor's sweep in each model's problem.

    Returns ``{factor, models, target_time_s, target_roll_deg, x_label, x_experiment,
    series: [{label, x, roll_deg: {model: array}, pitch_deg: {model: array},
    max_abs_pitch_deg: {model: array}}]}``.
    """
    if n < 2:
        raise InputError(f"--points {n}: need at least 2")
    first = next(iter(problems.values()))
    series, x_label, x_exp = _series(first, factor, n)
    for s in series:
        s["roll_deg"], s["pitch_deg"], s["max_abs_pitch_deg"] = {}, {}, {}
        for model, pr in problems.items():
            ev = evaluate_batch(pr, s["z"], compiled=False)
            s["roll_deg"][model] = ev["roll_target_deg"]
            s["pitch_deg"][model] = ev["pitch_target_deg"]
            s["max_abs_pitch_deg"][model] = ev["max_abs_pitch_deg"]
        del s["z"]
    return {
        "factor": factor,
        "models": list(problems),
        "target_time_s": first.target_s,
        "target_roll_deg": first.target_deg,
        "x_label": x_label,
        "x_experiment": x_exp,
        "series": series,
    }
