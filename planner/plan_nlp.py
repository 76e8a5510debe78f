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

from planner.plan_problem import IDX, PlanProblem

#: typical sizes of the decision variables (N, m, m, 1, 1, s), for scaling inside IPOPT
VAR_SCALE = np.array([5.0, 0.05, 0.05, 0.3, 0.3, 0.02])
#: roll constraint tolerance handed to IPOPT, rad (1e-6 rad = 6e-5 deg)
ROLL_TOL_RAD = 1e-6
#: expand the MX graph to SX inside IPOPT: 2.5x faster iterations, but ~0.5 s to build (not worth
#: it for the default two local solves)
EXPAND = False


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

    def __init__(self, problem: PlanProblem, max_iter: int = 80, hessian: str = "limited-memory") -> None:
        self.problem = problem
        self.max_iter = max_iter
        self.hessian = hessian

    @cached_property
    def _solver(self) -> tuple[ca.Function, int]:
        pr = self.problem
        free = pr.free_index
        nf = len(free)
        scale = VAR_SCALE[free]
        ws = ca.MX.sym("w", nf)  # scaled free variables
        zeta = ca.MX.sym("zeta")
        nominal = pr.nominal()
        parts = [ca.MX(float(v)) for v in nominal]
        for j, k in enumerate(free):
            parts[k] = ws[j] * float(scale[j])
        z = ca.vertcat(*parts)
        roll, measure, _ = pr.flight(z)
        k0 = pr.flight_start_knot
        m = measure[0, -1] if pr.objective == "pitch-at-target" else measure[0, k0:]
        target = math.radians(pr.target_deg)
        g = [roll[0, -1] - target, (m + zeta).T, (zeta - m).T]
        lbg = [0.0, np.zeros(m.numel()), np.zeros(m.numel())]
        ubg = [0.0, np.full(m.numel(), np.inf), np.full(m.numel(), np.inf)]
        if "tilt_x" in pr.free or "tilt_y" in pr.free:
            tilt2 = z[IDX["tilt_x"]] ** 2 + z[IDX["tilt_y"]] ** 2
            g.append(tilt2 / pr.tan_cone**2 if pr.tan_cone > 0 else tilt2)
            lbg.append(-np.inf)
            ubg.append(1.0 if pr.tan_cone > 0 else 0.0)
        nlp = {"x": ca.vertcat(ws, zeta), "f": zeta, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.max_iter,
            "ipopt.tol": 1e-8,
            "ipopt.constr_viol_tol": ROLL_TOL_RAD,
            "ipopt.hessian_approximation": self.hessian,
            "ipopt.mu_strategy": "adaptive",
            "expand": EXPAND,
        }
        self._lbg = np.concatenate([np.atleast_1d(v) for v in lbg])
        self._ubg = np.concatenate([np.atleast_1d(v) for v in ubg])
        return ca.nlpsol("plan", "ipopt", nlp, opts), nf

    def solve(self, w0: np.ndarray) -> LocalSolution:
        """IPOPT from the free values ``w0`` (unscaled, `PlanProblem.free` order)."""
        pr = self.problem
        solver, nf = self._solver
        free = pr.free_index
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
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg)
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
