"""The work of a calibration fit, estimated before its NLP is built.

A fit integrates the model over every sample interval of its window in RK4
substeps of at most `planner.fit.problem.MAX_STEP_S`, for every start.  The
memory of the NLP grows with the substeps of the window (intervals x substeps
per interval), its time with those times the starts, and the compiled interval
Jacobian's C source with the substeps per interval.  A recording in the wrong
time unit or a whole session given as one flip would otherwise build an NLP of
gigabytes for minutes before anything is said; here it is refused with the
numbers and what to do.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from kickflip.dynamics.errors import InputError

#: most RK4 substeps in one fit's window (memory of the NLP); a lab flip takes a few hundred
MAX_WINDOW_STEPS = 20_000
#: most substeps x starts of one fit (its time)
MAX_FIT_WORK = 5 * MAX_WINDOW_STEPS
#: most substeps per sample interval (sample intervals up to 20 ms at the 1.25 ms substep)
MAX_SUBSTEPS = 16
#: substeps per interval up to which the interval Jacobian is compiled: its generated C grows with
#: the substeps, and so do the compiler's time and memory (measured in benchmarks/RESULTS.md); above
#: it the NLP keeps CasADi's own Jacobian (same numbers, slower per fit, nothing to compile)
MAX_COMPILED_SUBSTEPS = 8


def check_fit_work(source: str, n_intervals: int, substeps: int, starts: int = 1) -> None:
    """Refuse (`InputError`) a fit whose window or starts exceed the budget, with the numbers."""
    steps = n_intervals * substeps
    what = (
        f"{source}: the fit window holds {n_intervals} sample intervals x {substeps} RK4 substeps"
        f" = {steps} steps"
    )
    if substeps > MAX_SUBSTEPS:
        raise InputError(
            f"{what}: sample intervals this long ({substeps} substeps each) are not a flip's; "
            "check the time column's unit and the sample rate"
        )
    if steps > MAX_WINDOW_STEPS:
        raise InputError(
            f"{what}, more than the {MAX_WINDOW_STEPS} a fit may hold (about 2 GB); cut the recording "
            "to one flip (rest, flick, flight and landing)"
        )
    if steps * starts > MAX_FIT_WORK:
        most = max(1, MAX_FIT_WORK // steps)
        raise InputError(
            f"{what} x {starts} starts, more work than the budget of {MAX_FIT_WORK} step-starts "
            f"(about 60 s); use at most --starts {most} on this recording"
        )


def substeps_per_interval(intervals_s: np.ndarray, max_step_s: float) -> int:
    """RK4 substeps per sample interval: from the median interval (with 1 ms jitter the rare
    longest intervals take slightly longer substeps instead of slowing every one)."""
    return max(1, int(np.ceil(float(np.median(intervals_s)) / max_step_s - 1e-9)))


def check_joint_work(sources: Sequence[str], window_steps: Sequence[int], starts: int = 1) -> None:
    """Refuse (`InputError`) a joint fit of several recordings (`planner.fit.joint`) whose NLP, which
    holds every recording's window, or whose work (each recording's own fit for the start, then the
    joint one, ``starts`` each) exceeds the budget of one fit, with the numbers and how many fit."""
    steps = [int(s) for s in window_steps]
    total = sum(steps)
    what = f"{len(steps)} recordings hold {total} RK4 steps in their fit windows together"
    fit_in = 0
    acc = 0
    for s in steps:
        if acc + s > MAX_WINDOW_STEPS or 2 * (acc + s) * starts > MAX_FIT_WORK:
            break
        acc += s
        fit_in += 1
    if total > MAX_WINDOW_STEPS:
        raise InputError(
            f"{what}, more than the {MAX_WINDOW_STEPS} a joint fit may hold (about 2 GB); fit at most "
            f"the first {fit_in} together ({', '.join(sources[:2])}, ...), or fewer or shorter recordings"
        )
    if 2 * total * starts > MAX_FIT_WORK:
        raise InputError(
            f"{what} x {starts} starts, twice over (each recording's own fit, then the joint one): more "
            f"work than the budget of {MAX_FIT_WORK} step-starts (about 60 s); use fewer starts or at "
            f"most {fit_in} recordings"
        )
