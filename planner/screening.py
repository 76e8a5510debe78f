"""Batched evaluation of many plans at once, and the multi-start screen.

`summary_function` maps the planning flight function (`PlanProblem.flight`,
the one model's mapaccum'd step) over a batch of plans in ONE call: per plan
the unwrapped roll at the target (rad), the peak |pitch measure| over the
flight and the pitch measure at the target (sin(pitch) for the rigid model,
pitch in rad for the paper model).  Uncompiled it runs in CasADi's virtual
machine on two threads (about 2,000 flips/s, no start-up cost: used by the
screen); compiled (a map of a mapaccum is a C loop, small code) about
30,000 flips/s after a ~2 s compile (used by Monte Carlo robustness).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.stats import qmc

from dynamics.integrators import _jit_options
from planner.plan_problem import IDX, PlanProblem

#: plans per thread-chunk of a compiled batch (batches are padded to a multiple)
CHUNK = 2048


def _summary(problem: PlanProblem) -> ca.Function:
    z = ca.MX.sym("z", 6)
    roll, measure, _ = problem.flight(z)
    k0 = problem.flight_start_knot
    out = ca.vertcat(roll[0, -1], ca.mmax(ca.fabs(measure[0, k0:])), measure[0, -1])
    return ca.Function("summary", [z], [out], ["z"], ["s"])


@lru_cache(maxsize=16)
def summary_function(problem: PlanProblem, batch: int, compiled: bool) -> ca.Function:
    """``f(Z (6 x batch)) -> S (3 x batch)``: roll at target, peak measure, measure at target."""
    summ = _summary(problem)
    if not compiled:
        return summ.map(batch, "thread", 2)
    inner = summ.map(batch // 2 if batch % 2 == 0 else batch, "serial")
    xin = inner.mx_in()
    try:
        inner = ca.Function("summary_jit", xin, inner.call(xin), _jit_options())
    except RuntimeError:  # no working C compiler: the virtual machine gives the same numbers
        pass
    return inner.map(2, "thread", 2) if batch % 2 == 0 else inner


def measure_to_deg(problem: PlanProblem, m: np.ndarray) -> np.ndarray:
    """Pitch measure (sin pitch or pitch rad) -> degrees."""
    m = np.asarray(m, float)
    return np.degrees(np.arcsin(np.clip(m, -1, 1)) if problem.model == "rigid" else m)


def evaluate_batch(
    problem: PlanProblem, zs: np.ndarray, compiled: bool = False, chunk: int = CHUNK
) -> dict[str, np.ndarray]:
    """Roll at the target, peak |pitch| and pitch at the target (deg) of plans ``zs`` (6, B)."""
    zs = np.asarray(zs, float)
    b = zs.shape[1]
    size = min(chunk, b + (b % 2)) if compiled else b
    fn = summary_function(problem, size, compiled)
    outs = []
    for start in range(0, b, size):
        part = zs[:, start : start + size]
        n = part.shape[1]
        if n < size:
            part = np.hstack([part, np.tile(part[:, -1:], (1, size - n))])
        outs.append(np.asarray(fn(part))[:, :n])
    s = np.hstack(outs)
    return {
        "roll_target_deg": np.degrees(s[0]),
        "max_abs_pitch_deg": measure_to_deg(problem, s[1]),
        "pitch_target_deg": measure_to_deg(problem, s[2]),
    }


def sample_plans(problem: PlanProblem, n: int, seed: int = 0) -> np.ndarray:
    """``n`` scrambled-Sobol plans (6, n) over the free variables' box; the direction
    uniformly over the cone's disk of tilts; fixed variables at the experiment's values."""
    free = problem.free
    lo, hi = problem.bounds()
    d = len(free)
    u = qmc.Sobol(d, scramble=True, seed=seed).random(n) if d else np.zeros((n, 0))
    z = np.tile(problem.nominal()[:, None], (1, n))
    cols = {name: u[:, j] for j, name in enumerate(free)}
    for name in free:
        if name in ("tilt_x", "tilt_y"):
            continue
        k = IDX[name]
        z[k] = lo[k] + (hi[k] - lo[k]) * cols[name]
    if "tilt_x" in free:  # both tilts are free together (the "direction" group)
        r = problem.tan_cone * np.sqrt(cols["tilt_x"])
        a = 2 * math.pi * cols["tilt_y"]
        z[IDX["tilt_x"]] = r * np.cos(a)
        z[IDX["tilt_y"]] = r * np.sin(a)
    return z


def objective_deg(problem: PlanProblem, ev: dict[str, np.ndarray]) -> np.ndarray:
    if problem.objective == "pitch-at-target":
        return np.abs(ev["pitch_target_deg"])
    return ev["max_abs_pitch_deg"]


def screen(
    problem: PlanProblem,
    n: int = 1024,
    keep: int = 3,
    seed: int = 0,
    roll_weight: float = 1.0,
    progress: Callable[[str], None] | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Evaluate ``n`` sampled plans in one batched call and return the ``keep`` best
    starting points (6, keep) by the merit ``objective + roll_weight * |roll error|``
    (both deg), plus the screen's evaluations.  The experiment's own flick is
    always among the candidates."""
    zs = np.hstack([problem.nominal()[:, None], sample_plans(problem, n, seed)])
    if progress:
        progress(f"plan: screening {zs.shape[1]} starts in one batched evaluation")
    ev = evaluate_batch(problem, zs, compiled=False)
    merit = objective_deg(problem, ev) + roll_weight * np.abs(ev["roll_target_deg"] - problem.target_deg)
    merit = np.where(np.isfinite(merit), merit, np.inf)
    order = np.argsort(merit)
    lo, hi = problem.bounds()
    span = np.where(hi > lo, hi - lo, 1.0)
    chosen: list[int] = []
    for i in order:  # distinct starts: at least 5 % of the box apart in some free variable
        if all(np.max(np.abs(zs[:, i] - zs[:, j]) / span) > 0.05 for j in chosen):
            chosen.append(int(i))
        if len(chosen) == keep:
            break
    return zs[:, chosen], {**ev, "z": zs, "merit": merit}
