"""The public API's functions: load, simulate, estimate, fit, diagnose and plan.

Each function checks its arguments and raises `InputError` with one clear message for
bad ones; a numerical failure is a `SolverError`.  The command line (``kickflip ...``)
is a thin layer over these functions.  The heavy modules (CasADi models, filters,
NLPs) are imported by the functions that need them, so ``import kickflip`` stays cheap.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment, default_experiment, meta_path_for
from kickflip.dynamics.experiment import load_experiment as _load_experiment
from kickflip.planner.calibration import Calibration
from kickflip.results import Plan, RecordedFlip, Robustness, Trajectory

if TYPE_CHECKING:
    from kickflip.planner.diagnosis import Diagnosis
    from kickflip.planner.diagnosis.joint import JointDiagnosis
    from kickflip.planner.plan.problem import PlanProblem
    from kickflip.sensing.filters import Attitude
    from kickflip.sensing.sessions.report import TrickReport

PathLike = str | Path
RecordingLike = RecordedFlip | PathLike
Progress = Callable[[str], None]

#: the highest output rate of `simulate`, Hz, and its longest simulated time, s (a flip lasts
#: under a second; these bound the work and the output)
MAX_FS_HZ = 1e5
MAX_T_END_S = 60.0
#: fewest Monte Carlo flips of a robustness estimate
MIN_MC = 100
ROBUST_MODES = ("evaluate", "optimise")


# ----------------------------------------------------------------------------- loading


def load_experiment(path: PathLike) -> Experiment:
    """Read an experiment file (TOML, ``docs/interfaces.md`` section 4).

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file: board, flick, sensor, initial attitude, plan bounds.

    Returns
    -------
    Experiment
        The validated experiment (``board``, ``flick``, ``sensor``, ``initial``, ``plan``).

    Raises
    ------
    InputError
        The file is missing, not TOML, or holds an unknown key or an implausible value.
    """
    return _load_experiment(_path(path, "path"))


def paper_experiment() -> Experiment:
    """The seed paper's pre-experiment: its board (303.72 x 120 mm, 300 g), 5 N at [89.5, 42.5] mm
    from 0.029 s for 25 ms, target roll -360 deg at 0.329 s, the spec's ``[plan]`` bounds."""
    return default_experiment()


def load_recording(path: PathLike, meta: PathLike | Experiment | None = None) -> RecordedFlip:
    """Read a recording and its experiment.

    Parameters
    ----------
    path : str or Path
        The recording: the CSV of ``docs/interfaces.md`` section 3
        (``time_s, acc_*_g, gyro_*_dps[, force_N]``) or a raw MPU6050 int16 log.
    meta : str, Path, Experiment or None
        The experiment file (or an `Experiment`); default: the ``.toml`` beside the recording.

    Returns
    -------
    RecordedFlip
        The samples with their experiment attached.

    Raises
    ------
    InputError
        A missing or malformed file (the message names file, row and column), or no
        experiment file beside the recording when ``meta`` is not given.
    """
    from kickflip.sensing.plausibility import check_against_experiment
    from kickflip.sensing.recording import load_recording as read_samples

    p = _path(path, "path")
    if not p.is_file():
        raise InputError(f"{p}: no such recording file")
    if isinstance(meta, Experiment):
        exp = meta
    elif meta is None:
        beside = meta_path_for(p)
        if not beside.is_file():
            raise InputError(f"{p}: no experiment file {beside} beside it; pass meta=EXP.toml")
        exp = _load_experiment(beside)
    else:
        exp = _load_experiment(_path(meta, "meta"))
    # no rest window is required here: a riding session has none; the lab steps that need one
    # (`RecordedFlip.rest`) say so when asked
    samples = read_samples(p, exp.sensor, rest=False)
    check_against_experiment(samples, exp)
    return RecordedFlip(samples, exp, p.stem)


def find_tricks(recording: RecordedFlip | PathLike) -> TrickReport:
    """Every trick of a recording of any length (a riding session), in time order.

    Parameters
    ----------
    recording : RecordedFlip, str or Path
        From `load_recording` (a path is loaded with the experiment file beside it). The
        experiment's ``[sensor] axes``, full scales and ``position_m`` (estimated from the
        flights when absent) and ``[rider] stance`` are used.

    Returns
    -------
    TrickReport
        ``tricks``: per trick ``kind``, ``pop_s``, ``takeoff_s``, ``landing_s``, ``airtime_s``,
        ``roll_deg``, ``yaw_deg``, peak rates, saturated samples, ``landed``, warnings; and what
        was found about the recording (sample rate, held repeats, gaps and dropouts, mounting,
        where the gyro bias came from). ``to_json()`` is the JSON of ``kickflip tricks``.
    """
    from kickflip.sensing.sessions.detector import find_tricks as detect

    flip = _recording(recording)
    return detect(flip.samples, flip.experiment)


def lab_names() -> list[str]:
    """Names of the embedded lab recordings (``flip-5N``, ...), sorted.

    They are SIMULATED recordings of the seed paper's set-up, made by an independent
    simulator with effects the tool has to find (``sensing/data/lab/README.md``).
    """
    from kickflip.sensing.data import lab_names as names

    return names()


def lab_recording(name: str) -> RecordedFlip:
    """One of the embedded (simulated) lab recordings, with its experiment.

    Parameters
    ----------
    name : str
        One of `lab_names` (``"flip-2.2N"``, ``"flip-5N"``, ``"flip-5N-raw"``, ``"flip-scuff"``).

    Returns
    -------
    RecordedFlip

    Raises
    ------
    InputError
        An unknown name (the message lists the known ones).
    """
    from kickflip.sensing.data import load_lab

    if not isinstance(name, str):
        raise InputError(f"lab recording name must be a string, got {type(name).__name__}")
    samples, exp = load_lab(name)
    return RecordedFlip(samples, exp, name)


# ----------------------------------------------------------------------------- simulate


def simulate(
    experiment: Experiment | PathLike | None = None,
    model: str = "rigid",
    effects: Sequence[str] | str = (),
    *,
    values: Mapping[str, float] | None = None,
    t_end_s: float | None = None,
    fs_hz: float = 500.0,
) -> Trajectory:
    """Simulate an experiment's flick from rest through the one CasADi model.

    Parameters
    ----------
    experiment : Experiment, str, Path or None
        The experiment (or its file); default: the seed paper's pre-experiment.
    model : {"rigid", "paper"}
        Euler's equations with quaternion kinematics, or the seed paper's simplification.
    effects : sequence of str or str
        Effects switched on at typical sizes (``"rebound,table_contact"`` or a list).
    values : Mapping[str, float], optional
        Model parameters by name (e.g. ``{"rebound.torque_Nm": -0.01}``), overriding the typical
        sizes; a `Calibration`'s ``plan_values()`` fits here.
    t_end_s : float, optional
        End time, s (default: the flick start + 0.424 s, the seed paper's recording), at most 60 s.
    fs_hz : float
        Output rate, Hz (the integration step is at most 1 ms whatever the rate), at most 1e5.

    Returns
    -------
    Trajectory
        ``time_s``, ``roll_deg``, ``pitch_deg``, ``yaw_deg``, ``rate_x_dps`` ... at the output times.

    Raises
    ------
    InputError
        An unknown model, effect or parameter, a value outside its bounds, or a rate or time
        out of range.
    """
    from kickflip.dynamics.effects import LAYOUT, parse_effects
    from kickflip.dynamics.model import get_model
    from kickflip.dynamics.simulate import simulate as integrate

    exp = _experiment(experiment)
    get_model(model)
    names = parse_effects(effects, model)
    if not _finite(fs_hz) or not 0 < fs_hz <= MAX_FS_HZ:
        raise InputError(f"the output rate must be in (0, {MAX_FS_HZ:.0f}] Hz, got {fs_hz!r}")
    if t_end_s is not None and (not _finite(t_end_s) or not 0 < t_end_s <= MAX_T_END_S):
        raise InputError(f"the end time must be in (0, {MAX_T_END_S:g}] s, got {t_end_s!r}")
    checked: dict[str, float] = {}
    for name, v in dict(values or {}).items():
        if name not in LAYOUT.index:
            raise InputError(f"unknown model parameter {name!r}")
        k = LAYOUT.index[name]
        lo, hi = float(LAYOUT.lower[k]), float(LAYOUT.upper[k])
        if not _finite(v) or not lo <= v <= hi:
            raise InputError(f"model parameter {name} must be within [{lo:g}, {hi:g}], got {v!r}")
        checked[name] = float(v)
    tr = integrate(exp, model, names, checked, t_end_s=t_end_s, fs_hz=float(fs_hz))
    return Trajectory.from_simulation(tr, names)


# ----------------------------------------------------------------------------- estimate


def estimate(recording: RecordedFlip | PathLike, filter: str = "ekf-rts") -> Attitude:
    """The board's attitude at every sample of a recording.

    Parameters
    ----------
    recording : RecordedFlip, str or Path
        From `load_recording` or `lab_recording` (a path is loaded with its experiment).
    filter : str
        ``"ekf-rts"`` (default: error-state quaternion EKF with gyro bias, lever-arm correction,
        accelerometer off in flight, RTS smoother), ``"ekf"``, the seed paper's
        ``"complementary"`` and ``"kalman"``, ``"gyro"`` (integration only) or ``"tilt"``.

    Returns
    -------
    Attitude
        ``time_s`` (N,), ``quat`` (N, 4) body to world, ``euler_deg`` (N, 3) roll, pitch, yaw in
        degrees (roll and yaw unwrapped), at the logged times (a sensor delay compensated).
    """
    from kickflip.sensing.filters import FILTERS
    from kickflip.sensing.filters import estimate as run_filter

    flip = _recording(recording)
    if filter not in FILTERS:
        raise InputError(f"unknown filter {filter!r}; choose from {', '.join(FILTERS)}")
    return run_filter(flip.samples, flip.experiment, filter, rest=flip.rest, events=flip.events)


# ----------------------------------------------------------------------------- fit, diagnose


def fit(
    recording: RecordingLike | Sequence[RecordingLike],
    effects: Sequence[str] | str = (),
    *,
    model: str = "rigid",
    starts: int = 1,
    fixed: Mapping[str, float] | None = None,
    strict: bool = True,
    progress: Progress | None = None,
    per_recording: Sequence[str] | str = (),
    trick: int | None = None,
) -> Calibration:
    """Calibrate the model to a recording, or to several recordings of one board at once.

    With ``trick=N`` (one trick of a riding session, numbered from 1 as `find_tricks` lists
    them) the street fit instead: the model starts from the measured state at the takeoff, the
    flick is a nuisance pulse, both edges are tried; it returns that fit
    (`kickflip.planner.fit.street.StreetFit`, the same as ``kickflip.flick(...).fit``).

    Weighted least squares on the gyro rates over the flight (multiple shooting, IPOPT,
    Gauss-Newton Hessian), with standard errors and identifiability warnings.  Given several
    recordings, one NLP fits them together: the effects' parameters shared (the board's), each
    recording's force nuisances and table release its own, standard errors from the joint
    covariance with each recording's own noise level (``kickflip.planner.fit.joint``).

    Parameters
    ----------
    recording : RecordedFlip, str or Path, or a sequence of them
        From `load_recording` or `lab_recording` (a path is loaded with its experiment).  A
        sequence of two or more is fitted jointly: recordings of the same board (the same
        ``[board]``), each one lab flip, none given twice.
    effects : sequence of str or str
        Effects to fit (``docs/interfaces.md`` section 5); none fits the base model only.
    model : {"rigid", "paper"}
        The model to fit.
    starts : int
        Starts of the effect parameters (typical sizes, then random draws), 1 to 50.
    fixed : Mapping[str, float], optional
        Parameters (model or nuisance names) held at the given values.
    strict : bool
        Raise `SolverError` when no start converged (else return it, with a warning).
    progress : callable, optional
        Called with one line: the size of the work, then one per IPOPT solve.
    per_recording : sequence of str or str
        With several recordings: effects (all their parameters) or effect parameters that each
        recording has of its own (they change from flick to flick), besides the table release,
        which always does.

    Returns
    -------
    Calibration
        ``values`` (model parameters, what `plan` uses) apart from ``nuisances`` (``force.*``,
        ``pulse.*``), ``stderr``, the residuals and the full fit (``calibration.fit``).  For
        several recordings: ``values``/``stderr`` the shared parameters, ``recordings`` each
        recording's own `Calibration` at the joint solution, ``fit`` the `JointFitResult`.

    Raises
    ------
    InputError
        An unknown effect or model, one that does not apply to the model, or bad ``starts``;
        for several recordings also different boards, a recording given twice, or more work
        than the fit budget (``kickflip.planner.fit.budget``).
    SolverError
        With ``strict``, when the fit did not converge.
    """
    from kickflip.dynamics.effects import parse_effects
    from kickflip.dynamics.model import get_model
    from kickflip.planner.fit.problem import MAX_STARTS, refuse_inputs

    get_model(model)
    names = parse_effects(effects, model)
    refuse_inputs(names)  # before any work on the recordings
    if trick is not None:
        from kickflip.street_fit import fit_trick

        return fit_trick(_one_session(recording, "fit"), trick, names, progress)
    flips = _recordings(recording, "fit")
    if isinstance(starts, bool) or not isinstance(starts, int) or not 1 <= starts <= MAX_STARTS:
        raise InputError(f"starts must be a whole number from 1 to {MAX_STARTS}, got {starts!r}")
    extra = _per_recording(per_recording)
    if len(flips) == 1:
        session = _fit_session(flips[0], model)
        session.report_progress(progress, starts)
        return Calibration.from_fit(session.fit(names, starts, fixed, strict), flips[0].experiment)
    joint = _joint_session(flips, model, starts, extra)
    joint.report_progress(progress, starts)
    result = joint.fit(names, starts, fixed, strict)
    return Calibration.from_joint(result, [f.experiment for f in flips])


def diagnose(
    recording: RecordingLike | Sequence[RecordingLike],
    baseline: str = "rigid",
    *,
    candidates: Sequence[str] | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    per_recording: Sequence[str] | str = (),
    trick: int | None = None,
) -> Diagnosis | JointDiagnosis:
    """Name what the base model lacks on a recording, or on several recordings of one board.

    With ``trick=N`` (one trick of a riding session, from 1 as `find_tricks` lists them) the street
    fit's diagnosis instead (`kickflip.planner.fit.street_diagnosis.StreetDiagnosis`).

    Fits the base model, then adds candidate effects by forward selection while one improves
    a noise-aware BIC decisively; pairs the recording cannot tell apart are reported with the
    measurement that would separate them.  Given several recordings, every candidate is
    fitted to all of them at once (`fit` with a sequence) and scored on the summed cost, so a
    pair that one recording cannot tell apart may be told apart by two.

    Parameters
    ----------
    recording : RecordedFlip, str or Path, or a sequence of them
        From `load_recording` or `lab_recording` (a path is loaded with its experiment); two or
        more: recordings of the same board, diagnosed jointly.
    baseline : {"rigid", "paper"}
        The base model.
    candidates : sequence of str, optional
        Effects to try (default: every effect that applies to the baseline).
    workers : int, optional
        Processes for the candidate fits, this one among them (default: from the machine: one per
        CPU, at most one per candidate).
    progress : callable, optional
        Called with a line of text as the search goes.
    per_recording : sequence of str or str
        With several recordings: effects or effect parameters each recording has of its own
        (as `fit`).

    Returns
    -------
    Diagnosis or JointDiagnosis
        ``causes`` (most important first), ``baseline_rms_dps``, ``extended_rms_dps``, ``gain``,
        ``noise_dps``, ``candidates``, ``not_identifiable``; ``to_json()`` is the JSON of
        ``kickflip diagnose``.  For several recordings a ``JointDiagnosis``: the same fields
        pooled over the recordings, and ``recordings``, one ``Diagnosis`` per recording.
    """
    from kickflip.dynamics.model import get_model
    from kickflip.planner.diagnosis import diagnose as search

    if trick is not None:
        from kickflip.street_fit import diagnose_trick

        return diagnose_trick(_one_session(recording, "diagnose"), trick, candidates, progress)
    flips = _recordings(recording, "diagnose")
    get_model(baseline)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers must be a whole number of at least 1, got {workers!r}")
    if candidates is not None:
        from kickflip.dynamics.effects import parse_effects

        candidates = parse_effects(list(candidates), baseline)
    extra = _per_recording(per_recording)
    if len(flips) == 1:
        flip = flips[0]
        return search(
            flip.samples, flip.experiment, baseline, candidates=candidates, workers=workers, progress=progress
        )
    from kickflip.planner.diagnosis.joint import diagnose_joint

    _check_joint_work(flips)
    return diagnose_joint(
        [f.samples for f in flips],
        [f.experiment for f in flips],
        baseline,
        candidates=candidates,
        workers=workers,
        progress=progress,
        per_recording=extra,
    )


# ----------------------------------------------------------------------------- plan


def plan_problem(
    experiment: Experiment | PathLike | None = None,
    calibration: Calibration | None = None,
    vary: Sequence[str] | str | None = None,
    objective: str = "peak-pitch",
    *,
    model: str | None = None,
    effects: Sequence[str] | str = (),
    target_time_s: float | None = None,
    target_roll_deg: float | None = None,
    kind: str | None = None,
) -> PlanProblem:
    """The planning problem `plan` solves (arguments as there); ``kickflip sweep`` uses it too."""
    from kickflip.dynamics.effects import parse_effects, typical_values
    from kickflip.dynamics.trick_kinds import parse_kind, trick_target
    from kickflip.planner.plan.problem import SCOOP_VARY, PlanProblem, parse_vary

    if calibration is not None and not isinstance(calibration, Calibration):
        raise InputError(
            f"calibration must be a Calibration (from kickflip.fit or kickflip.load_calibration), "
            f"got {type(calibration).__name__}"
        )
    if experiment is None and calibration is not None and calibration.experiment is not None:
        exp = calibration.experiment
    else:
        exp = _experiment(experiment)
    model = (calibration.model if calibration is not None else "rigid") if model is None else model
    values: dict[str, float] = {}
    for e in parse_effects(effects, model):
        values.update(typical_values(e, exp.flick.end_s))
    if calibration is not None:
        values.update(calibration.plan_values(model, exp.flick.start_s))
    for name, t in (("target time", target_time_s), ("target roll", target_roll_deg)):
        if t is not None and not _finite(t):
            raise InputError(f"the {name} must be a finite number, got {t!r}")
    if kind is not None:
        if not isinstance(kind, str):
            raise InputError(f"kind must be a trick kind (text), got {type(kind).__name__}")
        parse_kind(kind)
        if target_roll_deg is not None:
            raise InputError(f"the trick kind {kind!r} and a target roll both set the target roll: give one")
    aim = kind if kind is not None else (exp.plan.kind if target_roll_deg is None else None)
    groups = parse_vary(vary)
    if vary is None and aim is not None and trick_target(aim, exp.rider.stance).has_shove:
        groups = parse_vary([*groups, *SCOOP_VARY])  # a shove: the scoop's force is free too
    return PlanProblem(
        exp,
        model,
        groups,
        objective,
        values,
        target_time_s=target_time_s,
        target_roll_deg=target_roll_deg,
        kind=kind,
    )


def plan(
    experiment: Experiment | PathLike | None = None,
    calibration: Calibration | None = None,
    vary: Sequence[str] | str | None = None,
    objective: str = "peak-pitch",
    robust: str | bool | None = None,
    *,
    model: str | None = None,
    effects: Sequence[str] | str = (),
    target_time_s: float | None = None,
    target_roll_deg: float | None = None,
    kind: str | None = None,
    solver: str = "sqp",
    starts: int | None = None,
    local: int | None = None,
    seed: int = 0,
    mc: int = 10_000,
    force_noise: float = 0.10,
    point_noise_m: float = 0.005,
    direction_noise_deg: float = 5.0,
    roll_tol_deg: float = 30.0,
    pitch_limit_deg: float = 30.0,
    progress: Progress | None = None,
) -> Plan:
    """The flick that lands the target roll with the least pitch.

    A batched multi-start screen, then a local NLP solve (active-set SQP, IPOPT where it does
    not converge) from the best starts, on the same CasADi model as `simulate` and `fit`.

    Parameters
    ----------
    experiment : Experiment, str, Path or None
        The experiment (board, flick timing, ``[plan]`` bounds and targets); default: the
        calibration's own (the recording's experiment), else the seed paper's.
    calibration : Calibration, optional
        A fitted board (`fit`, or `load_calibration` of a saved fit): its
        model values are planned with, the fitted table release moved to the plan's clock.
    vary : sequence of str or str, optional
        Factors to free: ``force``, ``point``, ``direction``, ``duration``, ``scoop``,
        ``scoop_direction`` (default: the first three, and both scoop groups for a kind with a shove).
    objective : {"peak-pitch", "pitch-at-target"}
        Least peak |pitch| over the flight (default), or the seed paper's pitch at the target.
    robust : {None, "evaluate", "optimise"} or bool
        Also estimate the success probability under execution noise (Monte Carlo of ``mc``
        flips; True is ``"evaluate"``); ``"optimise"`` also finds the plan that maximises it.
    model : {"rigid", "paper"}, optional
        Default: the calibration's model, else ``"rigid"``.
    effects : sequence of str or str
        Effects switched on at typical sizes (a calibration's values take precedence).
    target_time_s, target_roll_deg : float, optional
        Override the experiment's ``[plan]`` targets (s, deg).
    kind : str, optional
        The trick to land (default: the experiment's ``[plan] kind``): ``kickflip``, ``heelflip``,
        ``double_kickflip``, ``double_heelflip``, ``shove_it``, ``varial_kickflip``,
        ``varial_heelflip`` or ``tre_flip``, for the experiment's ``[rider] stance`` (goofy mirrors
        the signs). Its roll, and for a kind with a shove the heading (ZYX yaw), at the target
        time are the targets; a shove frees the back foot's scoop (the second force, the ``scoop``
        and ``scoop_direction`` groups of ``vary``). Not together with ``target_roll_deg``.
    solver : {"sqp", "ipopt"}
        The local NLP solver.
    starts, local : int, optional
        Plans screened in the batched multi-start and local solves from the best of them.
    seed : int
        Seed of the screen and the Monte Carlo.
    mc : int
        Monte Carlo flips (at least 100).
    force_noise, point_noise_m, direction_noise_deg : float
        Execution errors (1 sigma): relative force, toe point (m), direction (deg).
    roll_tol_deg, pitch_limit_deg : float
        Landed: roll within ``roll_tol_deg`` of the target and peak |pitch| below ``pitch_limit_deg``.
    progress : callable, optional
        Called with a line of text as the work goes.

    Returns
    -------
    Plan
        ``force_N``, ``point_m``, ``direction``, ``roll_deg``, ``pitch_deg`` (at the target),
        ``max_abs_pitch_deg``, ``robust`` (when asked); ``to_json()`` is the ``kickflip plan`` JSON.

    Raises
    ------
    InputError
        Bad arguments (unknown factor, objective, solver or model; a target before the flick;
        a calibration of another model's effects).
    SolverError
        No plan reaches the target roll.
    """
    from kickflip.planner.plan.nlp import SOLVERS
    from kickflip.planner.plan.problem import default_local
    from kickflip.planner.plan.robust import ExecutionNoise, Success, monte_carlo, optimise_robust
    from kickflip.planner.plan.solve import flick_summary, plan_report, solve_plan

    if solver not in SOLVERS:
        raise InputError(f"unknown solver {solver!r}; choose from {', '.join(SOLVERS)}")
    robust = {True: "evaluate", False: None}.get(robust, robust) if isinstance(robust, bool) else robust
    if robust is not None and robust not in ROBUST_MODES:
        raise InputError(f"robust must be None or one of {', '.join(ROBUST_MODES)}, got {robust!r}")
    for name, n in (("starts", starts), ("local", local)):
        if n is not None and not _whole(n, 1):
            raise InputError(f"{name} must be a whole number of at least 1, got {n!r}")
    if robust and not _whole(mc, MIN_MC):
        raise InputError(f"the Monte Carlo needs at least {MIN_MC} flips, got {mc!r}")
    noise = ExecutionNoise(force_noise, point_noise_m, direction_noise_deg)
    success = Success(roll_tol_deg, pitch_limit_deg)
    problem = plan_problem(
        experiment,
        calibration,
        vary,
        objective,
        model=model,
        effects=effects,
        target_time_s=target_time_s,
        target_roll_deg=target_roll_deg,
        kind=kind,
    )
    n_local = default_local(problem) if local is None else local
    if starts is not None:  # no more local solves than screened starts (the flick's own included)
        n_local = min(n_local, starts + 1)
    say = progress or (lambda _m: None)
    result = solve_plan(problem, starts, n_local, seed, progress=progress, solver=solver)
    report = plan_report(result)
    robustness = None
    if robust:
        say(f"plan: Monte Carlo of {mc} flips under execution noise")
        nominal = monte_carlo(problem, result.z, noise, success, mc, seed=seed + 1)
        robustness = Robustness(robust, noise, success, nominal)
        if robust == "optimise":
            say("plan: maximising the success probability (common random numbers, Nelder-Mead)")
            z_r = optimise_robust(problem, result.z, noise, success, seed=seed + 2, progress=progress)
            robustness = Robustness(
                robust,
                noise,
                success,
                nominal,
                optimised_flick=flick_summary(problem, z_r),
                optimised=monte_carlo(problem, z_r, noise, success, mc, seed=seed + 3),
                nominal_same_draws=monte_carlo(problem, result.z, noise, success, mc, seed=seed + 3),
                optimised_z=z_r,
            )
    return Plan(
        force_N=float(report["force_N"]),
        point_m=tuple(float(v) for v in report["point_m"]),  # type: ignore[arg-type]
        direction=tuple(float(v) for v in report["direction"]),  # type: ignore[arg-type]
        start_s=float(report["start_s"]),
        duration_s=float(report["duration_s"]),
        target_time_s=float(report["target_time_s"]),
        target_roll_deg=float(report["target_roll_deg"]),
        roll_deg=float(report["roll_deg"]),
        pitch_deg=float(report["pitch_deg"]),
        max_abs_pitch_deg=float(report["max_abs_pitch_deg"]),
        objective=problem.objective,
        model=problem.model,
        values=dict(problem.values),
        robust=robustness,
        kind=report["kind"],
        heading_deg=float(report["heading_deg"]),
        target_heading_deg=report["target_heading_deg"],
        scoop=report["scoop"],
        problem=problem,
        solution=result,
        report=report,
    )


# ----------------------------------------------------------------------------- argument checks


def _finite(v: object) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)


def _whole(v: object, least: int) -> bool:
    return not isinstance(v, bool) and isinstance(v, int) and v >= least


def _path(value: object, what: str) -> Path:
    if not isinstance(value, str | Path):
        raise InputError(f"{what} must be a file path (str or Path), got {type(value).__name__}")
    return Path(value)


def _experiment(value: Experiment | PathLike | None) -> Experiment:
    if value is None:
        return default_experiment()
    if isinstance(value, Experiment):
        return value
    if isinstance(value, str | Path):
        return _load_experiment(value)
    raise InputError(f"experiment must be an Experiment or a TOML path, got {type(value).__name__}")


def _require_one_flip(flip: RecordedFlip, step: str) -> None:
    """Refuse a recording that is not one lab flip (a riding session, or motion without a
    flight): the lab model starts from rest with one flick."""
    from kickflip.sensing.sessions.filter_inputs import require_one_flip

    require_one_flip(
        flip.samples, flip.experiment, step, "pick one trick with trick=N (kickflip.find_tricks lists them)"
    )


def _recordings(value: RecordingLike | Sequence[RecordingLike], step: str) -> list[RecordedFlip]:
    """One recording or several (a list or tuple), each loaded and checked to be one lab flip;
    several must be of one board and distinct (`_require_one_board`)."""
    if isinstance(value, list | tuple):
        if not value:
            raise InputError(f"{step}: no recordings given")
        flips = [_recording(v) for v in value]
    else:
        flips = [_recording(value)]
    for flip in flips:
        _require_one_flip(flip, step)
    if len(flips) > 1:
        _require_one_board(flips)
    return flips


def _one_session(value: RecordingLike | Sequence[RecordingLike], step: str) -> RecordedFlip:
    """The one recording of ``trick=N`` (a joint fit is of lab flips)."""
    if isinstance(value, list | tuple):
        if len(value) != 1:
            raise InputError(f"{step} with trick=N takes one recording, got {len(value)}")
        value = value[0]
    return _recording(value)


def _name(flip: RecordedFlip) -> str:
    return flip.name or flip.source


def _require_one_board(flips: Sequence[RecordedFlip]) -> None:
    """Refuse recordings of different boards (their ``[board]`` differs) or one recording given
    twice (its information would count twice): a joint fit shares the board's parameters."""
    import numpy as np

    first = flips[0]
    for flip in flips[1:]:
        a, b = first.experiment.board, flip.experiment.board
        if a != b:
            diff = [
                f"{k} {getattr(a, k)!r} vs {getattr(b, k)!r}"
                for k in a.__dataclass_fields__
                if getattr(a, k) != getattr(b, k)
            ]
            raise InputError(
                f"{_name(flip)}: its board differs from {_name(first)}'s ({'; '.join(diff)}): a joint fit "
                "shares the board's parameters; fit different boards separately"
            )
    for i, flip in enumerate(flips):
        for other in flips[:i]:
            same_file = flip.source == other.source and not flip.source.startswith("<")
            if same_file or (
                flip.samples.gyro_dps.shape == other.samples.gyro_dps.shape
                and np.array_equal(flip.samples.gyro_dps, other.samples.gyro_dps)
            ):
                raise InputError(
                    f"{_name(flip)} is the same recording as {_name(other)}: given twice, its information "
                    "would count twice"
                )


def _per_recording(value: Sequence[str] | str) -> tuple[str, ...]:
    from kickflip.planner.fit.joint import per_recording_names

    items = [v.strip() for v in value.split(",") if v.strip()] if isinstance(value, str) else list(value)
    if not all(isinstance(v, str) for v in items):
        raise InputError(f"per_recording must name effects or effect parameters, got {value!r}")
    per_recording_names(items)  # checks the names
    return tuple(items)


def _fit_session(flip: RecordedFlip, model: str, joint: bool = False):
    """The recording's calibration NLP for ``model`` (built once per recording and model); for a
    joint fit with its flick end fitted (`kickflip.planner.fit.joint`)."""
    from kickflip.planner.fit import FitSession

    key = (model, "joint") if joint else model
    session = flip._fit_sessions.get(key)
    if session is None:
        session = FitSession(
            flip.samples, flip.experiment, model, flip.rest, flip.events, fit_flick_end=joint
        )
        flip._fit_sessions[key] = session
    return session


def _check_joint_work(flips: Sequence[RecordedFlip], starts: int = 1) -> None:
    """Refuse a joint fit beyond the budget before any NLP is built."""
    from kickflip.planner.fit.joint import check_recordings

    check_recordings(
        [f.samples for f in flips],
        [f.experiment for f in flips],
        [f.rest for f in flips],
        [f.events for f in flips],
        starts,
    )


def _joint_session(flips: Sequence[RecordedFlip], model: str, starts: int, per_recording: Sequence[str]):
    """The joint calibration NLP of several recordings, from their own sessions."""
    from kickflip.planner.fit.joint import JointFitSession

    _check_joint_work(flips, starts)
    return JointFitSession([_fit_session(f, model, joint=True) for f in flips], per_recording)


def _recording(value: RecordedFlip | PathLike) -> RecordedFlip:
    if isinstance(value, RecordedFlip):
        return value
    if isinstance(value, str | Path):
        return load_recording(value)
    raise InputError(
        "recording must come from kickflip.load_recording or kickflip.lab_recording (or be a path), "
        f"got {type(value).__name__}"
    )
