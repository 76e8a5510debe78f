"""The planning NLP (CasADi + IPOPT), single shooting on the one model.

Variables: the free decision variables ``w`` of a `PlanProblem` (scaled to
about unit size) and, for the peak objective, an epigraph variable ``zeta``.

``peak-pitch``       minimise ``zeta`` s.t. ``-zeta <= m_k <= zeta`` at every knot
                     ``k`` from the flick start to the target time, where ``m`` is
                     sin(pitch) (rigid; monotone in pitch, so the same optimum)
                     or the pitch (paper model);
``pitch-at-target``  the seed paper's criterion: the same with the target knot only.

Constraints: unwrapped roll at the target time equals the target roll (see
`planner.plan_problem` for the smooth unwrapping), the direction inside the
cone ``tilt_x^2 + tilt_y^2 <= tan^2(cone_deg)``, box bounds on the rest.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from planner.plan_functions import (  # noqa: F401  (VAR_SCALE, ROLL_TOL_RAD re-exported)
    ROLL_TOL_RAD,
    VAR_SCALE,
    NlpStructure,
    nlp_params,
    nlp_solver,
    use_compiled,
)
from planner.plan_problem import PlanProblem


@dataclass(frozen=True)
class LocalSolution:
    """One IPOPT run: the full plan ``z`` (6,), its objective (deg), status and time."""

    z: np.ndarray
    objective_deg: float
    roll_error_deg: float
    success: bool
    status: str
    iterations: int
    solve_s: float


class PlanNLP:
    """IPOPT on a `PlanProblem`; build once, solve from many starts."""

    def __init__(self, problem: PlanProblem, max_iter: int = 80) -> None:
        self.problem = problem
        self.max_iter = max_iter

    @cached_property
    def _solver(self) -> tuple[ca.Function, np.ndarray, np.ndarray]:
        pr = self.problem
        ns = NlpStructure(pr.structure, tuple(int(k) for k in pr.free_index), pr.objective, pr.has_cone)
        return nlp_solver(ns, use_compiled(), self.max_iter)

    @cached_property
    def _p(self) -> np.ndarray:
        pr = self.problem
        return nlp_params(pr.flight_p, pr.nominal(), pr.target_deg, pr.tan_cone)

    def solve(self, w0: np.ndarray) -> LocalSolution:
        """IPOPT from the free values ``w0`` (unscaled, `PlanProblem.free` order)."""
        pr = self.problem
        solver, lbg, ubg = self._solver
        free = pr.free_index
        nf = len(free)
        scale = VAR_SCALE[free]
        lo, hi = pr.bounds()
        w0 = np.clip(np.asarray(w0, float), lo[free], hi[free])
        z0 = pr.full(w0)
        ev = pr.evaluate(z0)
        zeta0 = abs(ev["pitch_target_deg"]) if pr.objective == "pitch-at-target" else ev["max_abs_pitch_deg"]
        zeta0 = math.sin(math.radians(min(zeta0, 89.0))) if pr.model == "rigid" else math.radians(zeta0)
        x0 = np.append(w0 / scale, zeta0 * 1.01)
        lbx = np.append(lo[free] / scale, 0.0)
        ubx = np.append(hi[free] / scale, np.inf)
        t = time.perf_counter()
        sol = solver(x0=x0, p=self._p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        dt = time.perf_counter() - t
        stats = solver.stats()
        x = np.asarray(sol["x"]).ravel()
        w = np.clip(x[:nf] * scale, lo[free], hi[free])
        z = pr.full(w)
        ev = pr.evaluate(z)
        obj = abs(ev["pitch_target_deg"]) if pr.objective == "pitch-at-target" else ev["max_abs_pitch_deg"]
        return LocalSolution(
            z=z,
            objective_deg=float(obj),
            roll_error_deg=float(ev["roll_target_deg"] - pr.target_deg),
            success=bool(stats.get("success", False)),
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", -1)),
            solve_s=dt,
        )
