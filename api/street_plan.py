"""The public API of the plan for one rider's trick: `plan_from` (``kickflip plan --from REC --trick N``).

The trick's street fit (`kickflip.street_fit.fit_trick`) gives its measured start state and the
rider's inferred flick; the plan (`kickflip.planner.plan.street_problem`) starts from that state and
finds the flick of the same form that lands the target trick with the least peak pitch; the report
(`kickflip.planner.plan.street_report`) states the change from the inferred flick; with two or more
tricks of the same kind in the session, the plan's robustness under the rider's own scatter
(`kickflip.planner.plan.street_scatter`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kickflip.dynamics.errors import InputError, SolverError
from kickflip.results import RecordedFlip

Progress = Callable[[str], None]


@dataclass(frozen=True)
class StreetPlan:
    """The plan for one trick of a session.

    Attributes
    ----------
    problem : kickflip.planner.plan.street_problem.StreetPlanProblem
        The trick's start state, targets and bounds (``problem.fit``: the street fit).
    solution : kickflip.planner.plan.street_solve.StreetPlanSolution
        The planned flick (``z``, ``values``), its peak pitch and roll error, the solver's record.
    scatter : dict or None
        The Monte Carlo under the rider's scatter (None: fewer than two tricks of the kind).
    scatter_tricks : tuple of int
        The tricks of the same kind whose inferred flicks gave the scatter (this one included).
    times_s : dict
        Wall time of the steps: ``fit``, ``plan``, ``scatter``, ``total``.
    """

    problem: Any
    solution: Any
    scatter: dict | None
    scatter_tricks: tuple[int, ...]
    times_s: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    #: the drawn rolls at the target (deg) of the plan and of the rider's flick (``plan``, ``rider``)
    scatter_rolls_deg: dict = field(default_factory=dict)

    @property
    def plan(self) -> dict:
        from kickflip.planner.plan.street_report import flick_numbers

        return flick_numbers(self.problem, self.solution.z)

    @property
    def change(self) -> dict:
        """The change from the inferred flick: ``numbers``, ``words``, ``sentence``."""
        from kickflip.planner.plan.street_report import change

        return change(self.problem, self.solution.z)

    def to_json(self) -> dict:
        """The JSON of ``kickflip plan --from`` (docs/interfaces.md)."""
        from kickflip.planner.plan.street_report import at_bound, inferred_numbers

        pr, sol, fit = self.problem, self.solution, self.problem.fit
        w = pr.window
        plan = self.plan
        return {
            "source": w.source,
            "trick": w.index,
            "kind": pr.trick_kind,
            "detected_kind": pr.detected_kind,
            "stance": pr.experiment.rider.stance,
            "model": "rigid",
            "effects": list(fit.effects),
            "objective": "peak-pitch",
            "start": {
                "model_start_s": pr.start_s,
                "target_time_s": pr.target_s,
                "landing_s": float(w.landing_s),
                "initial_quat": [float(v) for v in pr.x0[:4]],
                "initial_rate_dps": [math.degrees(v) for v in pr.x0[4:7]],
                "measured_rate_dps": [math.degrees(v) for v in w.omega0_rps],
                "inertia_kgm2": [float(v) for v in pr.experiment.board.inertia],
                "r_ref": pr.r_ref.tolist(),
            },
            "target_roll_deg": pr.target_deg,
            "target_time_s": pr.target_s,
            "roll_deg": plan["roll_deg"],
            "roll_error_deg": plan["roll_deg"] - pr.target_deg,
            "max_abs_pitch_deg": plan["max_abs_pitch_deg"],
            "plan": plan,
            "inferred": inferred_numbers(pr),
            "change": self.change,
            "at_bound": at_bound(pr, sol.z),
            "bounds": _bounds(pr),
            "solver": {
                "status": sol.status,
                "iterations": sol.iterations,
                "starts": list(sol.starts),
                "solve_time_s": sol.solve_time_s,
            },
            "scatter": self.scatter,
            "scatter_tricks": list(self.scatter_tricks),
            "fit": {
                "rms_flight_dps": float(fit.rms_flight_dps),
                "chi2": float(fit.chi2),
                "edge": str(fit.edge),
                "warnings": list(fit.warnings),
            },
            "times_s": dict(self.times_s),
            "warnings": list(self.warnings),
        }


def _bounds(pr) -> dict:
    from kickflip.planner.plan.street_problem import FLICK

    lo, hi = pr.bounds()
    out = {n: [float(a), float(b)] for n, a, b in zip(FLICK.names, lo, hi, strict=True)}
    out["force_max_N"] = pr.force_max_N
    out["cone_deg"] = float(pr.experiment.plan.cone_deg)
    return out


def _window(flip: RecordedFlip, number: int, report) -> None:
    """Put trick ``number``'s window in the recording's cache (one detection and one attitude estimate
    for the session, whatever the number of tricks)."""
    from kickflip.sensing.sessions.window import session_attitude, trick_window

    key = ("trick-window", number)
    if key not in flip._fit_sessions:
        if "session-attitude" not in flip._fit_sessions:
            flip._fit_sessions["session-attitude"] = session_attitude(flip.samples, flip.experiment, report)
        att = flip._fit_sessions["session-attitude"]
        flip._fit_sessions[key] = trick_window(flip.samples, flip.experiment, number, report, att)


def plan_from(
    recording: RecordedFlip | str | Path,
    trick: int,
    kind: str | None = None,
    effects: Sequence[str] | str = (),
    *,
    scatter: bool = True,
    mc: int = 2000,
    roll_tol_deg: float = 30.0,
    seed: int = 0,
    progress: Progress | None = None,
) -> StreetPlan:
    """The plan for one rider's trick: the flick that lands it with the least peak pitch from the
    measured pop state, and the change from the rider's inferred flick.

    Parameters
    ----------
    recording : RecordedFlip, str or Path
        A riding session (`load_recording`; a path is loaded with the experiment file beside it, else
        as a street board, regular stance, axes as logged).
    trick : int
        The trick's number, from 1, as `find_tricks` lists them.
    kind : str, optional
        The trick to land: ``kickflip``, ``heelflip``, ``double_kickflip`` or ``double_heelflip``
        (default: the kind `find_tricks` detected), for the experiment's ``[rider] stance``.
    effects : sequence of str or str
        Effects fitted beside the flick and planned with at their fitted values (default: none).
    scatter : bool
        With two or more tricks of the detected kind in the session, fit each and give the plan's
        robustness under the spread of the rider's inferred flicks (a street fit per trick).
    mc : int
        Draws of that Monte Carlo (100 to 200000).
    roll_tol_deg : float
        Landed: the roll at the target within this of the trick's, deg.
    seed : int
        Seed of the Monte Carlo and the solver's second start.
    progress : callable, optional
        Called with a line per step.

    Returns
    -------
    StreetPlan
        ``plan`` (the planned flick: impulse, onset, duration, point, direction, its roll and peak
        pitch), ``change`` (numbers and words), ``scatter``; ``to_json()`` is the JSON of
        ``kickflip plan --from``.

    Raises
    ------
    InputError
        ``trick`` out of range, a kind that is not a flip without a shove, a recording with a force
        column, bad ``mc`` or ``roll_tol_deg``.
    SolverError
        No flick within the ``[plan]`` bounds lands the trick.
    """
    from kickflip.pipeline import _recording
    from kickflip.planner.plan.street_problem import StreetPlanProblem, planned_kind
    from kickflip.planner.plan.street_scatter import monte_carlo, rider_scatter
    from kickflip.planner.plan.street_solve import solve_street_plan
    from kickflip.sensing.sessions.detector import find_tricks
    from kickflip.sensing.sessions.window import pick_trick
    from kickflip.street_fit import fit_trick, load_session

    if isinstance(mc, bool) or not isinstance(mc, int) or not 100 <= mc <= 200_000:
        raise InputError(f"--mc {mc!r}: between 100 and 200000 draws")
    if isinstance(roll_tol_deg, bool) or not isinstance(roll_tol_deg, int | float) or not roll_tol_deg > 0:
        raise InputError(f"--roll-tol must be a positive number of degrees, got {roll_tol_deg!r}")
    say = progress or (lambda _m: None)
    t_all = time.perf_counter()
    # a path: the experiment file beside it, else a street board (as `kickflip flick` reads a session)
    flip = (
        load_session(recording, progress=progress)
        if isinstance(recording, str | Path)
        else _recording(recording)
    )
    report = find_tricks(flip.samples, flip.experiment)
    this = pick_trick(report, trick)
    planned_kind(kind, this.kind, trick)  # before any fit
    _window(flip, trick, report)
    t = time.perf_counter()
    fit = fit_trick(flip, trick, effects, progress)
    t_fit = time.perf_counter() - t
    problem = StreetPlanProblem(fit, flip.experiment, kind)
    say(
        f"plan: trick {trick} ({problem.detected_kind}): the {problem.trick_kind.replace('_', ' ')} from the "
        f"measured state at {problem.start_s:.3f} s, landing at {problem.target_s:.3f} s"
    )
    t = time.perf_counter()
    solution = solve_street_plan(problem, seed=seed, progress=progress)
    t_plan = time.perf_counter() - t
    same = [k + 1 for k, tr in enumerate(report.tricks) if tr.kind == this.kind]
    result_scatter, used, warnings, rolls = None, (trick,), [], {}
    t = time.perf_counter()
    if scatter and len(same) >= 2:
        problems = {trick: problem}
        for n in same:
            if n == trick:
                continue
            say(
                f"plan: the rider's scatter: fitting trick {n} ({this.kind}), "
                f"{len(problems) + 1} of {len(same)}"
            )
            _window(flip, n, report)
            try:
                problems[n] = StreetPlanProblem(
                    fit_trick(flip, n, effects), flip.experiment, problem.trick_kind
                )
            except (InputError, SolverError) as e:  # a trick the street fit cannot take: left out, said
                warnings.append(f"trick {n} left out of the scatter: {e}")
        if len(problems) >= 2:
            rs = rider_scatter(problems)
            result_scatter, rolls = monte_carlo(problem, solution.z, rs, mc, seed + 1, roll_tol_deg)
            result_scatter["spread"] = rs.spread
            result_scatter["tricks"] = list(rs.tricks)
            used = rs.tricks
    elif scatter:
        warnings.append(
            f"the session holds no other {this.kind.replace('_', ' ')}: no robustness under the rider's "
            "scatter (it needs two or more tricks of the kind)"
        )
    t_scatter = time.perf_counter() - t
    times = {"fit": t_fit, "plan": t_plan, "scatter": t_scatter, "total": time.perf_counter() - t_all}
    return StreetPlan(problem, solution, result_scatter, tuple(used), times, tuple(warnings), rolls)
