"""Robustness of a plan to execution noise: batched Monte Carlo, and optimising for it.

A rider cannot repeat a flick exactly.  `ExecutionNoise` draws independent
normal errors with the given standard deviations: the force magnitude scaled
by ``1 + N(0, force_rel)``, the toe point moved by ``N(0, point_m)`` along x
and y (kept on the deck), the direction tilted by a random small rotation
with ``N(0, direction_deg)`` about each of two axes perpendicular to it.

A flip *succeeds* when its unwrapped roll at the target time is within
``roll_tol_deg`` of the target (for a shove, its heading too) and its peak |pitch| over the
flight stays below ``pitch_limit_deg``.  The errors are the toe's: a plan's scoop is executed as
planned.  The success probability is estimated from ``n`` flips in
batched evaluations of the compiled flight function (`planner.plan.screening`),
with its binomial standard error.

`optimise_robust` maximises the probability itself: a sample-average
approximation with common random numbers (the same noise draws for every
candidate), smoothed by logistic steps of width ``smooth_deg`` so the search
sees slopes, searched by Nelder-Mead from the nominal optimum, then re-scored
on fresh draws (so the reported probability is not biased by the search).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.layout import VariableLayout
from kickflip.planner.plan.problem import PlanProblem, direction_from_tilt
from kickflip.planner.plan.screening import evaluate_batch
from kickflip.planner.plan.variables import PLAN, VAR_SCALE, plan_values

#: the standard-normal execution errors of one flip (the columns of `draws`): force, point x,
#: point y, and the direction's tilts about two axes perpendicular to it
ERRORS = VariableLayout.scalars("force", "point_x", "point_y", "direction_1", "direction_2")


@dataclass(frozen=True)
class ExecutionNoise:
    """Standard deviations of the execution errors: relative force, point (m), direction (deg)."""

    force_rel: float = 0.10
    point_m: float = 0.005
    direction_deg: float = 5.0

    def __post_init__(self) -> None:
        for name in ("force_rel", "point_m", "direction_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"execution noise {name} must be a finite number >= 0, got {v}")


@dataclass(frozen=True)
class Success:
    """What counts as a landed flip: roll within ``roll_tol_deg`` of the target, peak |pitch| below
    ``pitch_limit_deg``."""

    roll_tol_deg: float = 30.0
    pitch_limit_deg: float = 30.0

    def __post_init__(self) -> None:
        if not (self.roll_tol_deg > 0 and self.pitch_limit_deg > 0):
            raise InputError("--roll-tol and --pitch-limit must be positive (deg)")


@dataclass(frozen=True)
class RobustReport:
    probability: float
    stderr: float
    n: int
    roll_mean_deg: float
    roll_std_deg: float
    pitch_p50_deg: float
    pitch_p95_deg: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def draws(n: int, seed: int) -> np.ndarray:
    """Standard normal draws (n, ERRORS.size): the columns of `ERRORS`."""
    return np.random.default_rng(seed).standard_normal((n, ERRORS.size))


def perturb(problem: PlanProblem, z: np.ndarray, noise: ExecutionNoise, eps: np.ndarray) -> np.ndarray:
    """Plans (PLAN.size, n) of ``z`` executed with the standard-normal errors ``eps`` (n, ERRORS.size)."""
    v0 = plan_values(z)
    e = ERRORS.unpack(np.asarray(eps, float).T)
    n = eps.shape[0]
    zs = np.tile(np.asarray(z, float)[:, None], (1, n))
    zs[PLAN.index("force_N")] = np.maximum(0.0, v0["force_N"] * (1 + noise.force_rel * e["force"]))
    half_l = problem.experiment.board.length_m / 2
    half_w = problem.experiment.board.width_m / 2
    zs[PLAN.index("point_x_m")] = np.clip(v0["point_x_m"] + noise.point_m * e["point_x"], -half_l, half_l)
    zs[PLAN.index("point_y_m")] = np.clip(v0["point_y_m"] + noise.point_m * e["point_y"], -half_w, half_w)
    u = direction_from_tilt(v0["tilt_x"], v0["tilt_y"])
    e1 = np.cross(u, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    a = math.radians(noise.direction_deg)
    v = (
        u[:, None]
        + np.tan(a * e["direction_1"])[None, :] * e1[:, None]
        + np.tan(a * e["direction_2"])[None, :] * e2[:, None]
    )
    v = np.where(v[2] < -1e-6, v, np.array([[0.0], [0.0], [-1.0]]))  # never flips to pushing up
    zs[PLAN.index("tilt_x")] = v[0] / -v[2]
    zs[PLAN.index("tilt_y")] = v[1] / -v[2]
    return zs


def success_score(
    problem: PlanProblem, ev: dict[str, np.ndarray], success: Success, smooth_deg: float = 0.0
) -> np.ndarray:
    """Per flip: 1/0 success (``smooth_deg`` = 0) or its logistic smoothing.  With a heading target
    (a shove) the heading must land within the roll tolerance too."""
    roll_err = np.abs(ev["roll_target_deg"] - problem.target_deg)
    if problem.target_heading_deg is not None:
        roll_err = np.maximum(roll_err, np.abs(ev["heading_target_deg"] - problem.target_heading_deg))
    pitch = ev["max_abs_pitch_deg"]
    if smooth_deg <= 0:
        return ((roll_err <= success.roll_tol_deg) & (pitch <= success.pitch_limit_deg)).astype(float)

    def sig(x: np.ndarray) -> np.ndarray:
        return 0.5 * (1 + np.tanh(x / (2 * smooth_deg)))

    return sig(success.roll_tol_deg - roll_err) * sig(success.pitch_limit_deg - pitch)


def monte_carlo(
    problem: PlanProblem,
    z: np.ndarray,
    noise: ExecutionNoise = ExecutionNoise(),
    success: Success = Success(),
    n: int = 10_000,
    seed: int = 1,
    compiled: bool = True,
) -> RobustReport:
    """Success probability of plan ``z`` under execution noise from ``n`` batched flips."""
    if n < 2:
        raise InputError(f"--mc {n}: need at least 2 flips")
    ev = evaluate_batch(problem, perturb(problem, z, noise, draws(n, seed)), compiled=compiled)
    ok = success_score(problem, ev, success)
    p = float(ok.mean())
    return RobustReport(
        probability=p,
        stderr=math.sqrt(max(p * (1 - p), 1e-12) / n),
        n=n,
        roll_mean_deg=float(np.mean(ev["roll_target_deg"])),
        roll_std_deg=float(np.std(ev["roll_target_deg"])),
        pitch_p50_deg=float(np.percentile(ev["max_abs_pitch_deg"], 50)),
        pitch_p95_deg=float(np.percentile(ev["max_abs_pitch_deg"], 95)),
    )


def _project(problem: PlanProblem, w: np.ndarray) -> np.ndarray:
    """Free values clipped to the box and the direction pulled into the cone."""
    lo, hi = problem.bounds()
    free = problem.free_index
    z = problem.full(np.clip(w, lo[free], hi[free]))
    tilts = [PLAN.index("tilt_x"), PLAN.index("tilt_y")]
    t = math.hypot(*z[tilts])
    if t > problem.tan_cone:
        z[tilts] *= problem.tan_cone / t
    return z[free]


def optimise_robust(
    problem: PlanProblem,
    z0: np.ndarray,
    noise: ExecutionNoise = ExecutionNoise(),
    success: Success = Success(),
    n_search: int = 2048,
    smooth_deg: float = 2.0,
    max_evals: int = 150,
    seed: int = 2,
    progress: Callable[[str], None] | None = None,
) -> np.ndarray:
    """The plan (PLAN.size,) maximising the smoothed success probability, searched from ``z0``."""
    from scipy.optimize import minimize  # here, not with the module: its import slows every ``kickflip plan``

    free = problem.free_index
    scale = VAR_SCALE[free]
    eps = draws(n_search, seed)
    count = [0]

    def loss(ws: np.ndarray) -> float:
        z = problem.full(_project(problem, ws * scale))
        ev = evaluate_batch(problem, perturb(problem, z, noise, eps), compiled=True)
        count[0] += 1
        if progress and count[0] % 25 == 0:
            progress(f"plan: robust search, {count[0]} evaluations of {n_search} flips")
        return -float(success_score(problem, ev, success, smooth_deg).mean())

    res = minimize(
        loss,
        z0[free] / scale,
        method="Nelder-Mead",
        options={"maxfev": max_evals, "xatol": 1e-3, "fatol": 1e-4, "initial_simplex": None},
    )
    return problem.full(_project(problem, res.x * scale))
