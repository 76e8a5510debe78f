"""Batched evaluation of many plans at once, and the multi-start screen.

`evaluate_batch` maps the structure's summary function
(`planner.plan.functions`: the planning flight, the one model's mapaccum'd
step) over a batch of plans in ONE call on two threads: per plan the unwrapped
roll at the target, the peak |pitch| over the flight and the pitch at the
target.  Compiled (default; the library is cached on disk, see
`dynamics.compiled`) or in CasADi's virtual machine (``compiled=False`` or
``KICKFLIP_COMPILE=0``: the same numbers, slower).  Its throughput is not recorded in
benchmarks/RESULTS.md; its "Planning" section has the screen's share of a plan's time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from kickflip.planner.plan.functions import batch_summary, use_compiled
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.variables import PLAN, TILTS


def measure_to_deg(problem: PlanProblem, m: np.ndarray) -> np.ndarray:
    """Pitch measure (`dynamics.state.AttitudeForm`: sin pitch or pitch rad) -> degrees."""
    return problem.attitude.measure_to_deg(m)


def evaluate_batch(problem: PlanProblem, zs: np.ndarray, compiled: bool = True) -> dict[str, np.ndarray]:
    """Roll at the target, peak |pitch| and pitch at the target (deg) of plans ``zs`` (PLAN.size, B), in one
    call of the structure's summary mapped over the batch on two threads (compiled unless
    ``compiled=False`` or compiling is off)."""
    zs = np.asarray(zs, float)
    b = zs.shape[1]
    fn = batch_summary(problem.structure, b, use_compiled(compiled))
    s = np.asarray(fn(zs, np.tile(problem.flight_p[:, None], (1, b))))
    return {
        "roll_target_deg": np.degrees(s[0]),
        "max_abs_pitch_deg": measure_to_deg(problem, s[1]),
        "pitch_target_deg": measure_to_deg(problem, s[2]),
        # the heading only where it is a target (else not computed: nan)
        "heading_target_deg": np.degrees(s[3]) if s.shape[0] > 3 else np.full(b, np.nan),
    }


@lru_cache(maxsize=64)
def unit_points(d: int, n: int, seed: int) -> np.ndarray:
    """``n`` points (n, d) of a randomly shifted R_d low-discrepancy sequence in the unit cube of
    dimension ``d``, read-only; cached.

    R_d (M. Roberts, "The unreasonable effectiveness of quasirandom sequences", 2018):
    ``u_k = frac(s + k alpha)``, ``alpha_j = phi^-(j+1)`` with ``phi`` the positive root of
    ``x^(d+1) = x + 1`` (the golden ratio for d = 1), shifted by ``s`` drawn from ``seed``
    (Cranley-Patterson rotation: each seed another equally even design).  It replaced scipy's
    scrambled Sobol sampler, whose import (``scipy.stats``, with ``scipy.optimize``'s share) was a
    large part of every ``kickflip plan``'s start-up (the fresh-process times: benchmarks/RESULTS.md,
    "Planning"); the default multi-start found the reference optimum with either on the seeds of
    7 problems at 16 and 32 starts, and of pitch at the target (compared by hand, not recorded
    there)."""
    if d == 0:
        return np.zeros((n, 0))
    phi = 2.0
    for _ in range(60):  # the fixed point of x = (1 + x)^(1/(d+1)), reached from 2 to rounding
        phi = (1.0 + phi) ** (1.0 / (d + 1))
    alpha = phi ** -np.arange(1.0, d + 1.0)
    shift = np.random.default_rng(seed).random(d)
    u = (shift + np.arange(1, n + 1)[:, None] * alpha) % 1.0
    u.setflags(write=False)
    return u


def sample_plans(problem: PlanProblem, n: int, seed: int = 0) -> np.ndarray:
    """``n`` plans (PLAN.size, n) spread evenly over the free variables' box (`unit_points`); the direction
    uniformly over the cone's disk of tilts; fixed variables at the experiment's values."""
    free = problem.free
    lo, hi = problem.bounds()
    d = len(free)
    u = unit_points(d, n, seed)
    z = np.tile(problem.nominal()[:, None], (1, n))
    cols = {name: u[:, j] for j, name in enumerate(free)}
    for name in free:
        if name in TILTS:
            continue
        k = PLAN.index(name)
        z[k] = lo[k] + (hi[k] - lo[k]) * cols[name]
    if "tilt_x" in free:  # both tilts are free together (the "direction" group)
        r = problem.tan_cone * np.sqrt(cols["tilt_x"])
        a = 2 * math.pi * cols["tilt_y"]
        z[PLAN.index("tilt_x")] = r * np.cos(a)
        z[PLAN.index("tilt_y")] = r * np.sin(a)
    return z


def objective_deg(problem: PlanProblem, ev: dict[str, np.ndarray]) -> np.ndarray:
    """The problem's objective (deg) of evaluations ``ev`` (`evaluate_batch`, or one flight's
    `PlanProblem.evaluate`)."""
    if problem.objective == "pitch-at-target":
        return np.abs(ev["pitch_target_deg"])
    return ev["max_abs_pitch_deg"]


@dataclass(frozen=True)
class Screen:
    """The multi-start screen: the chosen ``starts`` (PLAN.size, keep), best first, and the screen's
    ``evaluations`` (`evaluate_batch` of every screened plan, with their plans ``"z"``, their
    ``"merit"`` and the starts' columns ``"chosen"``)."""

    starts: np.ndarray
    evaluations: dict[str, np.ndarray]

    @property
    def chosen(self) -> np.ndarray:
        """The starts' columns in the evaluations."""
        return self.evaluations["chosen"]


def screen(
    problem: PlanProblem,
    n: int = 1024,
    keep: int = 3,
    seed: int = 0,
    roll_weight: float = 0.1,
    progress: Callable[[str], None] | None = None,
) -> Screen:
    """Evaluate ``n`` sampled plans in one batched call and return the ``keep`` best
    starting points (PLAN.size, keep) by the merit
    ``objective * |target roll| / |roll| + roll_weight * |roll error|`` (deg; a roll on the
    wrong side counts as 1 deg), with the screen's evaluations, as a `Screen`.  The experiment's
    own flick is always among the candidates.

    The merit judges a sampled plan by the pitch it would have on the target roll: the
    flick's torque drives roll and pitch alike, so scaling its force to bring the roll to
    the target scales the pitch about as much, and the roll error, which the local solve
    removes, counts little.  Against ``objective +
    |roll error|`` it left the local solve in a poor basin less often (free duration and
    double kickflip at 32-64 starts, compared by hand over seeded plans; not recorded in
    benchmarks/RESULTS.md)."""
    zs = np.hstack([problem.nominal()[:, None], sample_plans(problem, n, seed)])
    if progress:
        progress(f"plan: screening {zs.shape[1]} starts in one batched evaluation")
    ev = evaluate_batch(problem, zs)
    roll = ev["roll_target_deg"]
    # roll on the target's side scales to it; roll on the other side (or none) as if it were 1 deg
    toward = np.where(roll * problem.target_deg > 0, np.abs(roll), 0.0)
    on_target = objective_deg(problem, ev) * abs(problem.target_deg) / np.maximum(toward, 1.0)
    merit = on_target + roll_weight * np.abs(roll - problem.target_deg)
    if problem.target_heading_deg is not None:  # a shove: its heading error counts as the roll's
        merit = merit + roll_weight * np.abs(ev["heading_target_deg"] - problem.target_heading_deg)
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
    return Screen(zs[:, chosen], {**ev, "z": zs, "merit": merit, "chosen": np.array(chosen, int)})
