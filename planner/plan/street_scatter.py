"""A street plan's robustness under the rider's own scatter: the spread of their inferred flicks.

Every other trick of the same kind in the session is fitted (`planner.fit.street.fit_trick`); each
inferred flick is a deviation from the rider's mean flick: the impulse as a ratio to the mean (its
log), the onset after its window's start, the duration, the point, and the direction's tilts in the
board's frame (the push is fixed in the deck; its shape stays this trick's). The Monte Carlo draws
deviations from a normal distribution with the sample mean and covariance of those deviations (a
covariance of rank at most ``n - 1`` for ``n`` tricks: the scatter the rider showed, no more),
applies each draw to the plan (and, for comparison, to the rider's own flick of the planned trick)
and flies it from the trick's start state in the plan's model, all draws in one batched call.
Landed: the roll at the target within ``roll_tol_deg`` of the trick's.

The spread of inferred flicks holds the inference's own errors too (each flick's standard errors):
it is the scatter as the recording shows it, an upper bound on the rider's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import cached_compile_all
from kickflip.dynamics.effects import registry_cache
from kickflip.planner.plan.functions import use_compiled
from kickflip.planner.plan.street_problem import FLICK, StreetPlanProblem, street_flight_function

#: the deviations the scatter is described by (the impulse as a log ratio to the mean)
DEVIATIONS = ("log_impulse", "onset_after_start_s", "duration_s", "point_x_m", "point_y_m", "dir_p", "dir_q")
#: draws of the Monte Carlo by default
DEFAULT_MC = 2000
#: landed: roll at the target within this of the trick's, deg (`kickflip plan --roll-tol`'s default)
ROLL_TOL_DEG = 30.0
#: drawn durations and impulses stay above these (a push lasts, and pushes)
MIN_DURATION_S = 0.002


@dataclass(frozen=True)
class RiderScatter:
    """The inferred flicks of ``tricks`` (numbers) as deviation vectors (`DEVIATIONS`, one row each)."""

    tricks: tuple[int, ...]
    deviations: np.ndarray

    @property
    def n(self) -> int:
        return len(self.tricks)

    @property
    def mean(self) -> np.ndarray:
        return self.deviations.mean(axis=0)

    @property
    def covariance(self) -> np.ndarray:
        return np.atleast_2d(np.cov(self.deviations, rowvar=False))

    @property
    def spread(self) -> dict[str, float]:
        """The standard deviation of each deviation (impulse: relative, as a share)."""
        sd = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        return {n: float(v) for n, v in zip(DEVIATIONS, sd, strict=True)}


def deviation_of(problem: StreetPlanProblem) -> np.ndarray:
    """The rider's flick of ``problem``'s trick as a `DEVIATIONS` vector (the impulse's log, the onset
    after the window's start)."""
    v = FLICK.unpack(problem.rider)
    return np.array(
        [
            math.log(max(v["impulse_Ns"], 1e-9)),
            v["onset_s"] - problem.start_s,
            v["duration_s"],
            v["point_x_m"],
            v["point_y_m"],
            v["dir_p"],
            v["dir_q"],
        ]
    )


def rider_scatter(problems: dict[int, StreetPlanProblem]) -> RiderScatter:
    """The scatter of the inferred flicks of the tricks ``problems`` (number -> its problem)."""
    numbers = tuple(sorted(problems))
    rows = np.array([deviation_of(problems[n]) for n in numbers])
    return RiderScatter(numbers, rows)


def draws(scatter: RiderScatter, n: int, seed: int) -> np.ndarray:
    """(n, 7) deviations from the scatter's mean, drawn from its normal distribution."""
    rng = np.random.default_rng(seed)
    cov = scatter.covariance
    # the square root of a positive semi-definite covariance (rank <= tricks - 1)
    vals, vecs = np.linalg.eigh(cov)
    vals = np.where(vals > 1e-12 * max(float(vals.max()), 0.0), vals, 0.0)  # rounding: no direction
    root = vecs * np.sqrt(vals)
    return rng.standard_normal((n, len(DEVIATIONS))) @ root.T


def apply(z: np.ndarray, dev: np.ndarray, start_s: float, target_s: float) -> np.ndarray:
    """(7, n) flicks: ``z`` (FLICK) moved by each row of ``dev`` (the impulse scaled by exp), the
    pulse kept between the model's start and the target time."""
    out = np.tile(np.asarray(z, float)[:, None], (1, len(dev)))
    out[FLICK.index("impulse_Ns")] *= np.exp(dev[:, 0])
    d = np.clip(out[FLICK.index("duration_s")] + dev[:, 2], MIN_DURATION_S, 0.5 * (target_s - start_s))
    out[FLICK.index("duration_s")] = d
    out[FLICK.index("onset_s")] = np.clip(
        out[FLICK.index("onset_s")] + dev[:, 1], start_s, target_s - 1.01 * d
    )
    for k, name in enumerate(("point_x_m", "point_y_m", "dir_p", "dir_q"), start=3):
        out[FLICK.index(name)] += dev[:, k]
    return out


@registry_cache(maxsize=16)
def _summary(steps: tuple[int, int, int], keep: tuple[str, ...], compiled: bool) -> ca.Function:
    """``summary(z, p) -> (roll at the target (rad), peak |sin pitch| after the start)``."""
    z = FLICK.symbol("z")
    flight = street_flight_function(steps, keep)
    p = ca.MX.sym("p", flight.size1_in(1))
    roll, measure, *_ = flight(z, p)
    fn = ca.Function(
        "street_plan_summary",
        [z, p],
        [roll[0, -1], ca.mmax(ca.fabs(measure[0, 1:]))],
        ["z", "p"],
        ["roll", "peak"],
    )
    return cached_compile_all([fn], prefix="kickflip_street_plan_mc")[0] if compiled else fn


def fly_batch(problem: StreetPlanProblem, zs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll at the target and peak |pitch| (deg) of the flicks ``zs`` (7, n), on two threads."""
    fn = _summary(problem.steps, problem.keep, use_compiled())
    n = zs.shape[1]
    roll, peak = fn.map(n, "thread", 2)(zs, np.tile(problem.flight_p[:, None], (1, n)))
    peak = np.degrees(np.arcsin(np.clip(np.asarray(peak).ravel(), -1, 1)))
    return np.degrees(np.asarray(roll).ravel()), peak


def landing_summary(problem: StreetPlanProblem, roll: np.ndarray, peak: np.ndarray, tol: float) -> dict:
    """The share landed (roll within ``tol``) with its binomial standard error, the roll error's
    spread and the peak pitch's median and 90th percentile."""
    err = roll - problem.target_deg
    ok = np.abs(err) <= tol
    share = float(ok.mean())
    return {
        "landed_share": share,
        "landed_stderr": float(math.sqrt(max(share * (1 - share), 0.0) / len(ok))),
        "roll_error_median_deg": float(np.median(err)),
        "roll_error_sd_deg": float(np.std(err)),
        "roll_error_p90_abs_deg": float(np.quantile(np.abs(err), 0.9)),
        "max_abs_pitch_median_deg": float(np.median(peak)),
        "max_abs_pitch_p90_deg": float(np.quantile(peak, 0.9)),
    }


def monte_carlo(
    problem: StreetPlanProblem,
    plan_z: np.ndarray,
    scatter: RiderScatter,
    n: int = DEFAULT_MC,
    seed: int = 0,
    roll_tol_deg: float = ROLL_TOL_DEG,
) -> tuple[dict, dict[str, np.ndarray]]:
    """The plan and the rider's own flick under ``n`` draws of the rider's scatter (the same draws):
    the summary of each, and the drawn rolls at the target (deg) of each."""
    dev = draws(scatter, n, seed)
    out: dict = {"n": int(n), "roll_tol_deg": float(roll_tol_deg)}
    rolls = {}
    for name, z in (("plan", plan_z), ("rider", problem.rider)):
        roll, peak = fly_batch(problem, apply(z, dev, problem.start_s, problem.target_s))
        out[name] = landing_summary(problem, roll, peak, roll_tol_deg)
        rolls[name] = roll
    return out, rolls
