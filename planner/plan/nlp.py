"""The planning NLP (CasADi; an active-set SQP or IPOPT), single shooting on the one model.

Variables: the free decision variables ``w`` of a `PlanProblem` (scaled to
about unit size) and, for the peak objective, an epigraph variable ``zeta``.

``peak-pitch``       minimise ``zeta`` s.t. ``-zeta <= m_k <= zeta`` at every knot
                     ``k`` from the flick start to the target time, where ``m`` is
                     sin(pitch) (rigid; monotone in pitch, so the same optimum)
                     or the pitch (paper model);
``pitch-at-target``  the seed paper's criterion: the same with the target knot only.

Constraints: unwrapped roll at the target time equals the target roll (see
`planner.plan.problem` for the smooth unwrapping), the direction inside the
cone ``tilt_x^2 + tilt_y^2 <= tan^2(cone_deg)``, box bounds on the rest.

Solvers (``--solver``):

``sqp`` (default)  CasADi's active-set SQP (``sqpmethod`` with the DAQP QP solver,
                   BFGS Hessian) on the full epigraph, every knot.  The NLP has
                   six variables, so the solver's own work per iteration is what
                   counts, and IPOPT's is many times the SQP's on a problem of this
                   size; and at the optimum five constraints hold with equality (the
                   roll, the point on two bounds, the direction on the cone, one pitch
                   knot), which an active-set method identifies without following a
                   barrier path to them.  On the paper's experiment: the
                   same optimum as IPOPT in fewer iterations and less time (both
                   measured in benchmarks/RESULTS.md, "Planning").  When the SQP does
                   not converge, IPOPT runs (`PlanNLP.solve`).
``ipopt``          IPOPT (L-BFGS Hessian) on the active knots (below).

Active knots (IPOPT): most of the ~120 epigraph constraints are far from binding, and
IPOPT's work per iteration (L-BFGS with a low-rank update of the KKT system)
grows with their number.  The IPOPT path therefore imposes the epigraph on
`N_ACTIVE` knots around the highest peaks of |pitch| (a 0/1 selection matrix
passed as a parameter, so one compiled NLP serves every selection), checks
the whole flight after each solve, and re-selects and restarts while a knot
outside the selection is above the epigraph variable; the full epigraph is the
fallback.  The same optimum on the paper's experiment in less IPOPT time than the
full epigraph (compared by hand from screened starts; not recorded in
benchmarks/RESULTS.md).  A
re-selection restarts warm (`planner.plan.functions.WARM_OPTIONS`: small barrier
parameter), a few iterations instead of a fresh barrier path.

The functions (objective, constraints, their Jacobian) come from
`planner.plan.functions`: built once per problem structure, compiled to C and
cached on disk.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.layout import VariableLayout
from kickflip.planner.plan.functions import (  # noqa: F401  (VAR_SCALE, ROLL_TOL_RAD re-exported)
    ROLL_TOL_RAD,
    VAR_SCALE,
    NlpStructure,
    nlp_params,
    nlp_solver,
    prepare,
    sqp_available,
    sqp_solver,
    sqp_stretch,
    use_compiled,
)
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.screening import objective_deg as screened_objective_deg
from kickflip.planner.plan.variables import plan_values

#: the local solvers of ``kickflip plan --solver``, the default first
SOLVERS = ("sqp", "ipopt")
#: a plan counts as reaching the target when its roll is this close, deg
FEASIBLE_ROLL_DEG = 0.05
#: an objective this small (deg) counts as zero: no plan is more than this better (|pitch| >= 0), and
#: it is the planning integrator's own error (`planner.plan.problem.PLAN_MAX_STEP_S`)
ZERO_OBJECTIVE_DEG = 1e-4

#: knots in the active epigraph (0: every knot): the peaks of |pitch| and their neighbours (a minimax
#: optimum in 5 free variables with one equality has at most 5 active peaks)
N_ACTIVE = 8
#: re-selections of the active knots before the full epigraph takes over
MAX_ROUNDS = 4
#: a knot outside the selection may exceed the epigraph variable by this (sin pitch; 6e-6 deg)
ACTIVE_TOL = 1e-7


@dataclass(frozen=True)
class LocalSolution:
    """One local solve: the full plan ``z`` (`PLAN`), its objective (deg), roll error (deg), status,
    time (s)."""

    z: np.ndarray
    objective_deg: float
    roll_error_deg: float
    success: bool
    status: str
    iterations: int
    solve_s: float
    #: "sqp", "ipopt", or "sqp, then ipopt" (the SQP did not converge and IPOPT took over)
    solver: str = "ipopt"
    #: heading error at the target, deg (0 without a heading target)
    heading_error_deg: float = 0.0

    @property
    def on_target(self) -> bool:
        """Roll (and heading) within `FEASIBLE_ROLL_DEG` of the target."""
        return max(abs(self.roll_error_deg), abs(self.heading_error_deg)) <= FEASIBLE_ROLL_DEG

    @property
    def values(self) -> dict[str, float]:
        """The plan by name (`planner.plan.variables.PLAN`)."""
        return plan_values(self.z)


@dataclass(frozen=True)
class _Run:
    """One solver call: its variables ``x`` (`NlpStructure.variables`), statistics and time (s)."""

    x: np.ndarray
    stats: dict
    time_s: float


class PlanNLP:
    """The planning NLP on a `PlanProblem`; build once, solve from many starts.

    ``solver``: one of `SOLVERS` (``"sqp"`` becomes IPOPT when this CasADi has no DAQP)."""

    def __init__(
        self, problem: PlanProblem, max_iter: int = 80, n_active: int = N_ACTIVE, solver: str = SOLVERS[0]
    ) -> None:
        if solver not in SOLVERS:
            raise InputError(f"--solver {solver!r}: choose from {', '.join(SOLVERS)}")
        self.problem = problem
        self.max_iter = max_iter
        self.n_active = n_active
        self.solver = "ipopt" if solver == "sqp" and not sqp_available() else solver
        self._structures: dict[int, NlpStructure] = {}

    def _structure(self, n_active: int) -> NlpStructure:
        """The NLP's structure with ``n_active`` knots (one object per count: its layouts are built once)."""
        if n_active not in self._structures:
            pr = self.problem
            self._structures[n_active] = NlpStructure(
                pr.structure, pr.free, pr.objective, pr.has_cone, n_active
            )
        return self._structures[n_active]

    def _params(self, select: np.ndarray | None = None) -> np.ndarray:
        pr = self.problem
        ns = self._structure(self.n_active if select is not None else 0)
        return nlp_params(
            ns, pr.flight_p, pr.nominal(), pr.target_deg, pr.tan_cone, select, pr.target_heading_deg
        )

    @cached_property
    def variables(self) -> VariableLayout:
        """The NLP's variables (`NlpStructure.variables`: the same for every active-knot count)."""
        return self._structure(0).variables

    def _variables(self, free: np.ndarray, zeta: float) -> np.ndarray:
        """The NLP's variables of scaled free values and the epigraph variable."""
        return self.variables.pack(free=free, zeta=zeta)

    def _unpack(self, x: np.ndarray) -> dict:
        return self.variables.unpack(x)

    def prepare(self) -> None:
        """Build (and compile, see `planner.plan.functions.prepare`) what `solve` needs first."""
        n_active = self.n_active if self.solver == "ipopt" and self._active() else 0
        prepare(self.problem.structure, self._structure(n_active), self.max_iter)

    def _active(self) -> bool:
        pr = self.problem
        return (
            self.n_active > 0 and pr.objective == "peak-pitch" and self.n_active < self._structure(0).n_knots
        )

    def _select(self, m: np.ndarray) -> np.ndarray:
        """0/1 matrix (n_active x n_knots) picking the knots around the highest peaks of ``m`` (|pitch|
        at the knots from the flick start): the local maxima (highest first), then their neighbours,
        then the highest other knots."""
        n, k = len(m), self.n_active
        left = np.concatenate([[-np.inf], m[:-1]])
        right = np.concatenate([m[1:], [-np.inf]])
        peaks = [int(i) for i in np.argsort(-m) if m[i] >= left[i] and m[i] >= right[i]]
        chosen: list[int] = []
        for j in [*peaks, *(i + d for i in peaks for d in (-1, 1))]:
            if 0 <= j < n and j not in chosen and len(chosen) < k:
                chosen.append(j)
        for j in np.argsort(-m):
            if len(chosen) == k:
                break
            if int(j) not in chosen:
                chosen.append(int(j))
        sel = np.zeros((k, n))
        sel[np.arange(k), chosen] = 1.0
        return sel

    def _run(self, n_active: int, x0: np.ndarray, p: np.ndarray, warm: bool = False) -> _Run:
        nlp = nlp_solver(self._structure(n_active), use_compiled(), self.max_iter, warm)
        lbx, ubx = self._box()
        t = time.perf_counter()
        sol = nlp.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        dt = time.perf_counter() - t
        return _Run(np.asarray(sol["x"]).ravel(), dict(nlp.solver.stats()), dt)

    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the scaled NLP variables ``(w / scale, zeta)``: the free variables' box, zeta >= 0
        (read-only: built once per NLP)."""
        return self._box_arrays

    @cached_property
    def _box_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        pr = self.problem
        free = pr.free_index
        lo, hi = pr.bounds()
        scale = VAR_SCALE[free]
        box = self._variables(lo[free] / scale, 0.0), self._variables(hi[free] / scale, np.inf)
        for v in box:
            v.setflags(write=False)
        return box

    def _start(self, w0: np.ndarray, objective_deg: float | None = None) -> tuple[np.ndarray, dict | None]:
        """The scaled start ``(w / scale, zeta)`` from the free values ``w0`` (clipped into the box,
        the epigraph variable just above the start's objective) and the start's flight (None when
        the start's objective, deg, is given: no flight needed)."""
        pr = self.problem
        free = pr.free_index
        lo, hi = pr.bounds()
        w0 = np.clip(np.asarray(w0, float), lo[free], hi[free])
        ev = None
        if objective_deg is None:
            ev = pr.evaluate(pr.full(w0))
            objective_deg = screened_objective_deg(pr, ev)
        form = pr.attitude
        zeta0 = form.deg_to_measure(min(float(objective_deg), form.measure_limit_deg))
        return self._variables(w0 / VAR_SCALE[free], zeta0 * 1.01), ev

    def _plan_of(self, x: np.ndarray) -> tuple[np.ndarray, dict]:
        """The full plan ``z`` of the scaled variables ``x`` and its flight."""
        pr = self.problem
        free = pr.free_index
        lo, hi = pr.bounds()
        z = pr.full(np.clip(self._unpack(x)["free"] * VAR_SCALE[free], lo[free], hi[free]))
        return z, pr.evaluate(z)

    def _solution(
        self, z: np.ndarray, ev: dict, stats: dict, iters: int, dt: float, solver: str
    ) -> LocalSolution:
        pr = self.problem
        heading = pr.target_heading_deg
        return LocalSolution(
            z=z,
            objective_deg=float(screened_objective_deg(pr, ev)),
            roll_error_deg=float(ev["roll_target_deg"] - pr.target_deg),
            success=bool(stats.get("success", False)),
            status=str(stats.get("return_status", "unknown")),
            iterations=iters,
            solve_s=dt,
            solver=solver,
            heading_error_deg=0.0 if heading is None else float(ev["heading_target_deg"] - heading),
        )

    def solve(self, w0: np.ndarray, objective_deg: float | None = None) -> LocalSolution:
        """The local optimum from the free values ``w0`` (unscaled, `PlanProblem.free` order): the SQP,
        and IPOPT if the SQP does not converge (below; or IPOPT alone, ``solver="ipopt"``).
        ``objective_deg``: the start's objective when known (the screen's), saving one flight."""
        if self.solver == "ipopt":
            return self._solve_ipopt(w0)
        sqp = self._solve_sqp(w0, objective_deg)
        if sqp.success:
            return sqp
        on_target = sqp.on_target
        if on_target and sqp.objective_deg <= ZERO_OBJECTIVE_DEG:
            # |pitch| >= 0: a plan on the target roll with a zero objective is a global optimum,
            # whatever the SQP's test said (at zero pitch at the target both epigraph sides are
            # active, and its steps vanish before the test holds)
            return replace(sqp, success=True, status=f"{sqp.status} (zero objective: optimal)")
        # IPOPT from where the SQP stopped when that is on the target roll (it stalls near some
        # optima), else from the same start
        if on_target:  # a warm start there (small barrier parameter): a few iterations
            ip = self._solve_ipopt(sqp.z[self.problem.free_index], warm=True, active_knots=False)
        else:
            ip = self._solve_ipopt(w0, active_knots=False)
        return replace(
            ip,
            iterations=ip.iterations + sqp.iterations,
            solve_s=ip.solve_s + sqp.solve_s,
            solver="sqp, then ipopt",
        )

    def _solve_sqp(self, w0: np.ndarray, objective_deg: float | None = None) -> LocalSolution:
        """The SQP on the full epigraph (every knot) from ``w0``."""
        x0, _ = self._start(w0, objective_deg)
        ns = self._structure(0)
        sqp = sqp_solver(ns, use_compiled(), self.max_iter)
        k = sqp_stretch(ns)
        lbx, ubx = self._box()
        t = time.perf_counter()
        sol = sqp.solver(
            x0=x0 / k,
            p=self._params(),
            lbx=lbx / k,
            ubx=ubx / k,
            lbg=sqp.lbg,
            ubg=sqp.ubg,
        )
        dt = time.perf_counter() - t
        stats = dict(sqp.solver.stats())
        z, ev = self._plan_of(k * np.asarray(sol["x"]).ravel())
        return self._solution(z, ev, stats, int(stats.get("iter_count", 0)), dt, "sqp")

    def _solve_ipopt(self, w0: np.ndarray, warm: bool = False, active_knots: bool = True) -> LocalSolution:
        """IPOPT from ``w0``; ``warm``: ``w0`` is near a solution, the first run already uses
        `planner.plan.functions.WARM_OPTIONS`; ``active_knots=False``: the full epigraph at once (the
        SQP's fallback: the NLP the SQP solved, whose compiled library is already loaded, where the
        active knots would compile another on a first run).

        Peak objective with ``n_active``: the epigraph on the knots around the
        highest peaks of |pitch| at the current point; after each solve the
        whole flight is checked, and if a knot outside the selection is above
        the epigraph variable the knots are re-selected there and IPOPT
        restarts from that point (so the result satisfies every knot's
        constraint, and is a KKT point of the full problem: the knots left out
        are inactive).  After `MAX_ROUNDS` the full epigraph finishes the job.
        """
        pr = self.problem
        k0 = pr.flight_start_knot
        x, ev = self._start(w0)
        iters, dt, stats = 0, 0.0, {}
        rounds = MAX_ROUNDS if active_knots and self._active() else 0
        done = False
        for k in range(rounds):  # a restart from a converged point is a warm one
            select = self._select(np.abs(ev["pitch_deg"][k0:]))
            run = self._run(self.n_active, x, self._params(select), warm=warm or k > 0)
            x, stats = run.x, run.stats
            iters += int(stats.get("iter_count", 0))
            dt += run.time_s
            z, ev = self._plan_of(x)
            peak = np.max(pr.attitude.deg_to_measure(np.abs(ev["pitch_deg"][k0:])))
            xv = self._unpack(x)
            if peak <= xv["zeta"] + ACTIVE_TOL:
                done = True
                break
            x = self._variables(xv["free"], peak * 1.001)  # restart feasible in the new knots
        if not done:
            run = self._run(0, x, self._params(), warm=warm or rounds > 0)
            x, stats = run.x, run.stats
            iters += int(stats.get("iter_count", 0))
            dt += run.time_s
            z, ev = self._plan_of(x)
        return self._solution(z, ev, stats, iters, dt, "ipopt")
