"""``kickflip demo``: the whole story on the embedded lab recordings, in pictures.

Stages, each timed and reported (a stage whose module is missing or that
fails is named as such in the report and on stderr, and the exit status is
1; nothing is skipped silently):

1. simulate the seed paper's flick with both models;
2. estimate attitude of every lab recording (default filter beside the paper's
   complementary filter);
3. diagnose every recording: the base model's misfit, the causes, the gain;
4. calibrate the board: fit the causes named for ``flip-5N`` to it;
5. plan the perfect flip for the calibrated board;

then ``DIR/report.md`` with the figures (PNG beside it) and a summary table.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.simulate import simulate
from kickflip.planner.cli import progress
from kickflip.planner.output import save_figure
from kickflip.planner.report import FigureRef, Report, Section, StageStatus, markdown_table, write_report

#: the recording the board is calibrated on (the seed paper's pre-experiment)
CALIBRATION_RECORDING = "flip-5N"


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="run the whole story on the embedded lab data and write a report",
        description=(
            "Estimate attitude, diagnose, calibrate and plan on the embedded lab recordings, "
            "and write DIR/report.md with figures and a summary table."
        ),
    )
    p.add_argument("--out", default="kickflip-demo", help="output folder (default: ./kickflip-demo)")
    p.add_argument(
        "--recordings",
        default=None,
        help="comma-separated subset of the lab recordings to use (default: all)",
    )
    p.set_defaults(run=run)


# ----------------------------------------------------------------------------- the run's state


@dataclass
class Demo:
    """What the stages share: the output folder, the lab data, results and report parts.

    ``candidates`` (diagnosis candidates; None = all), ``plan_starts`` and ``plan_local``
    (the planner's screen and local solves; None = its defaults) let tests run a reduced demo.
    """

    out: Path
    names: tuple[str, ...]
    candidates: tuple[str, ...] | None = None
    plan_starts: int | None = None
    plan_local: int | None = None
    results: dict = field(default_factory=dict)
    sections: list[Section] = field(default_factory=list)
    stages: list[StageStatus] = field(default_factory=list)

    def figure(self, name: str, fig, caption: str) -> FigureRef:
        save_figure(self.out / name, fig)
        return FigureRef(name, caption)


class StageNotRun(Exception):
    """A stage could not run because an earlier stage it needs did not succeed."""


class StagePartial(Exception):
    """A stage did part of its work (what is missing is the message)."""


def _run_stage(demo: Demo, name: str, fn: Callable[[Demo], None]) -> None:
    progress(f"kickflip demo: {name} ...")
    t0 = time.perf_counter()
    debug = os.environ.get("KICKFLIP_DEBUG") == "1"
    try:
        fn(demo)
        status, detail = "ok", ""
    except ModuleNotFoundError as exc:
        if debug:
            raise
        status, detail = "not run", f"module {exc.name} is missing"
    except StageNotRun as exc:
        status, detail = "not run", str(exc)
    except StagePartial as exc:
        status, detail = "partial", str(exc)
    except (InputError, SolverError) as exc:
        if debug:
            raise
        status, detail = "failed", " ".join(str(exc).split())
    except Exception as exc:  # an internal failure of one stage: the others still run and say so
        if debug:
            raise
        status, detail = "failed", f"internal failure ({type(exc).__name__}: {' '.join(str(exc).split())})"
    seconds = time.perf_counter() - t0
    demo.stages.append(StageStatus(name, status, seconds, detail))
    if status == "ok":
        progress(f"kickflip demo: {name} done in {seconds:.1f} s")
    else:
        progress(f"kickflip demo: {name} {status.upper()}: {detail}")


# ----------------------------------------------------------------------------- stage 1: simulate


def _at(tr, t: float) -> np.ndarray:
    return np.array([np.interp(t, tr.time_s, tr.euler_deg[:, k]) for k in range(3)])


def stage_simulate(demo: Demo) -> None:
    from kickflip.planner.plots.trajectory import trajectory_figure

    exp = default_experiment()
    trajs = [simulate(exp, m) for m in ("rigid", "paper")]
    fig = trajectory_figure(
        trajs,
        title="seed paper's flick (5 N at [89.5, 42.5] mm): rigid body (solid) vs paper model (dashed)",
        flick=(exp.flick.start_s, exp.flick.end_s),
    )
    # the rates panel's legend where no line runs (the roll rate sits near -850 deg/s in flight)
    fig.axes[1].legend(fontsize=8, ncol=2, loc="center right")
    ref = demo.figure("simulate.png", fig, "the seed paper's flick simulated with both models")
    t_target = exp.plan.target_time_s
    rows = []
    for tr in trajs:
        r, p, y = _at(tr, t_target)
        rows.append((tr.model, f"{r:.1f}", f"{p:.1f}", f"{y:.1f}"))
    table = markdown_table(("model", f"roll at {t_target:.3f} s (deg)", "pitch (deg)", "yaw (deg)"), rows)
    demo.results["simulate"] = {tr.model: tr for tr in trajs}
    demo.sections.append(
        Section(
            "Simulation of the seed paper's flick",
            (
                "The paper's model drops the gyroscopic term of Euler's equations and integrates body "
                "rates as Euler-angle rates; the rigid-body model keeps both.",
            ),
            (table,),
            (ref,),
        )
    )


# ----------------------------------------------------------------------------- stage 2: attitude


@dataclass(frozen=True)
class LabFlip:
    """One embedded lab recording with its experiment, rest window and events."""

    name: str
    rec: object
    exp: object
    rest: object
    events: object
    csv_path: Path
    toml_path: Path


def lab_flips(names: tuple[str, ...] | None = None) -> list[LabFlip]:
    """The embedded lab recordings (package data of ``sensing``), loaded and segmented."""
    from kickflip.sensing.data import lab_names, lab_paths, load_lab
    from kickflip.sensing.events import detect_events
    from kickflip.sensing.rest import calibrate_rest

    available = lab_names()
    chosen = list(available) if not names else list(names)
    for n in chosen:
        if n not in available:
            raise InputError(f"--recordings: unknown lab recording {n!r}; choose from {', '.join(available)}")
    flips = []
    for n in chosen:
        rec, exp = load_lab(n)
        rest = calibrate_rest(rec)
        csv_path, toml_path = lab_paths(n)
        flips.append(LabFlip(n, rec, exp, rest, detect_events(rec, rest), csv_path, toml_path))
    return flips


def _angle_at(att, t: float) -> np.ndarray:
    e = att.euler_deg
    return np.array([np.interp(t, att.time_s, e[:, k]) for k in range(3)])


def _flight_end_s(f: LabFlip) -> float:
    """The last sample of free flight (s): the one before the landing impact, else the recording's last."""
    t = f.rec.time_s
    if f.events.landing_s is None:
        return float(t[-1])
    before = t[t < f.events.landing_s]
    return float(before[-1]) if len(before) else float(t[0])


def stage_load(demo: Demo) -> None:
    flips = lab_flips(demo.names or None)
    demo.results["lab"] = flips
    rows = []
    for f in flips:
        ev = f.events
        land = f"{ev.landing_s:.3f}" if ev.landing_s is not None else "none"
        rows.append(
            (
                f.name,
                f.rec.n,
                f"{f.rec.fs_hz:.0f}",
                "yes" if f.rec.force_N is not None else "no",
                f"{ev.flick_start_s:.3f} - {ev.flick_end_s:.3f} ({ev.flick_source})",
                land,
                f"{np.max(f.rest.gyro_noise_dps):.2f}",
                f"{np.max(np.abs(f.rest.gyro_bias_dps)):.2f}",
            )
        )
    table = markdown_table(
        (
            "recording",
            "samples",
            "rate (Hz)",
            "force column",
            "flick (s)",
            "landing (s)",
            "gyro noise at rest (deg/s)",
            "max gyro bias (deg/s)",
        ),
        rows,
    )
    demo.sections.append(
        Section(
            "The embedded lab recordings",
            (
                "Each recording starts at rest (gyro bias, noise and initial tilt are measured there), then "
                "the flick (found from the force column), the free flight, and the landing impact, "
                "which is excluded from fitting.",
            ),
            (table,),
        )
    )


def stage_attitude(demo: Demo) -> None:
    from kickflip.sensing.filters import DEFAULT_FILTER, estimate

    flips = _need(demo, "lab", "the lab recordings did not load")
    out: dict[str, dict] = {}
    rows, figures = [], []
    for f in flips:
        atts = {
            name: estimate(f.rec, f.exp, name, rest=f.rest, events=f.events)
            for name in (DEFAULT_FILTER, "complementary")
        }
        out[f.name] = atts
        # a third opinion that trusts no accelerometer at all: bias-corrected gyro integration
        gyro = estimate(f.rec, f.exp, "gyro", rest=f.rest, events=f.events)
        t_end = _flight_end_s(f)
        a_def, a_pap, a_gyr = (
            _angle_at(a, t_end) for a in (atts[DEFAULT_FILTER], atts["complementary"], gyro)
        )
        rows.append(
            (
                f.name,
                f"{a_def[0]:.1f} / {a_def[1]:.1f} / {a_def[2]:.1f}",
                f"{a_pap[0]:.1f} / {a_pap[1]:.1f} / {a_pap[2]:.1f}",
                f"{a_gyr[0]:.1f} / {a_gyr[1]:.1f} / {a_gyr[2]:.1f}",
            )
        )
        figures.append(
            demo.figure(
                f"attitude-{f.name}.png",
                _attitude_figure(f, atts, DEFAULT_FILTER),
                f"{f.name}: attitude against time, {DEFAULT_FILTER} (default) and the paper's "
                "complementary filter",
            )
        )
    demo.results["attitude"] = out
    demo.results["default_filter"] = DEFAULT_FILTER
    table = markdown_table(
        (
            "recording",
            f"{DEFAULT_FILTER} (default): roll / pitch / yaw before landing (deg)",
            "paper's complementary filter (deg)",
            "gyro integration only (deg)",
        ),
        rows,
    )
    demo.sections.append(
        Section(
            "Attitude",
            (
                f"The default filter ({DEFAULT_FILTER}) beside the seed paper's complementary filter "
                "(alpha = 0.96), which trusts the accelerometer even in free flight, where it reads about "
                "0 g. Angles are ZYX, roll and yaw unwrapped, at the last sample before the landing impact; "
                "the bias-corrected gyro integration alone (no accelerometer) is a third opinion over a "
                "flight this short.",
            ),
            (table,),
            tuple(figures),
        )
    )


def _attitude_figure(f: LabFlip, atts: dict, default: str):
    from kickflip.planner.plots.attitude import attitude_figure

    others = [a for name, a in atts.items() if name != default]
    return attitude_figure(atts[default], others, f.events, f.rec, title=f"{f.name}: attitude against time")


def _need(demo: Demo, key: str, why: str):
    if key not in demo.results:
        raise StageNotRun(f"needs {why}")
    return demo.results[key]


# ----------------------------------------------------------------------------- stage 3: diagnose


def stage_diagnose(demo: Demo) -> None:
    from kickflip.planner.diagnosis import diagnose
    from kickflip.planner.fit import FitSession
    from kickflip.planner.output import write_json
    from kickflip.planner.plots.diagnose import diagnosis_figure

    flips = _need(demo, "lab", "the lab recordings, which did not load")
    out: dict = {}
    sessions = demo.results.setdefault("fit_sessions", {})
    rows, figures = [], []
    for f in flips:
        t0 = time.perf_counter()
        twin = next((g for g in flips if g.name in out and same_samples(f, g)), None)
        if twin is not None:
            # the raw int16 log of a flip already diagnosed: the same samples (to the CSV's rounding,
            # far below the noise) and experiment give the same fits, so the diagnosis is reused
            progress(f"    {f.name}: the same samples as {twin.name}; its diagnosis applies")
            d = out[twin.name]
            sessions[f.name] = sessions[twin.name]
            note = f"same samples as {twin.name} (max difference {_max_difference(f, twin):.1g} deg/s)"
        else:
            # one fit session per recording (its NLP built once), reused by the calibration
            session = FitSession(f.rec, f.exp, "rigid", f.rest, f.events)
            sessions[f.name] = session
            d = diagnose(
                f.rec, f.exp, "rigid", candidates=demo.candidates, progress=_indented, session=session
            )
            note = ""
        seconds = time.perf_counter() - t0
        out[f.name] = d
        if twin is None:
            write_json(demo.out / f"diagnose-{f.name}.json", d.to_json())
        ph, ax, xn = d.base_misfit.worst()
        worst = f"{ph.replace('_', ' ')}, axis {ax} ({xn:.0f}x noise)" if ph else "-"
        unclear = "; ".join(
            f"{a} / {b}: collect {c.collect}" for c in d.not_identifiable for a, b in [c.effects]
        )
        rows.append(
            (
                f.name,
                f"{d.noise_dps:.2f}",
                f"{d.baseline_rms_dps:.2f}",
                worst,
                ", ".join(d.causes) or "none",
                f"{d.extended_rms_dps:.2f}",
                f"{100 * d.gain:.1f} %",
                unclear or "-",
                f"{seconds:.1f}" + (f"; {note}, its diagnosis applies" if note else ""),
            )
        )
        if twin is not None:
            continue  # its figure is the twin's
        figures.append(
            demo.figure(
                f"diagnose-{f.name}.png",
                diagnosis_figure(d),
                f"{f.name}: measured vs simulated rates before (base) and after (extended) the causes are "
                "added, residuals, and every candidate's score",
            )
        )
    demo.results["diagnose"] = out
    table = markdown_table(
        (
            "recording",
            "noise (deg/s)",
            "base rms (deg/s)",
            "base misses most",
            "causes",
            "extended rms (deg/s)",
            "gain",
            "not identifiable",
            "time (s)",
        ),
        rows,
    )
    demo.sections.append(
        Section(
            "Diagnosis: what the simulation gets wrong, and why",
            (
                "The base rigid-body model (flick force magnitude and sub-sample timing fitted as nuisances) "
                "is fitted to each recording's gyro rates over the flight; then every candidate effect of "
                "the library is fitted and scored (noise-aware BIC), and causes are added by forward "
                "selection until none improves the score decisively or the residual reaches the noise "
                "floor. The JSON of each diagnosis is beside this report (`diagnose-NAME.json`; "
                "`kickflip report diagnose-NAME.json` redraws its figure).",
            ),
            (table,),
            tuple(figures),
        )
    )


def _max_difference(f: LabFlip, g: LabFlip) -> float:
    return float(np.max(np.abs(f.rec.gyro_dps - g.rec.gyro_dps)))


def same_samples(f: LabFlip, g: LabFlip) -> bool:
    """Whether two recordings hold the same flip: same experiment, sample times and force, and
    gyro and accelerometer readings equal to within half an MPU6050 count (e.g. a CSV and the
    raw int16 log it was converted from)."""
    a, b = f.rec, g.rec
    if a.n != b.n or f.exp.board != g.exp.board or f.exp.flick != g.exp.flick or f.exp.sensor != g.exp.sensor:
        return False
    if (a.force_N is None) != (b.force_N is None):
        return False
    sensor = f.exp.sensor
    return bool(
        np.allclose(a.time_s, b.time_s, rtol=0, atol=1e-9)
        and np.all(np.abs(a.gyro_dps - b.gyro_dps) <= 0.5 / sensor.gyro_lsb_per_dps)
        and np.all(np.abs(a.acc_g - b.acc_g) <= 0.5 / sensor.accel_lsb_per_g)
        and (a.force_N is None or np.allclose(a.force_N, b.force_N, rtol=0, atol=1e-9))
    )


def _indented(message: str) -> None:
    progress("    " + message)


# ----------------------------------------------------------------------------- stage 4: calibrate


def stage_calibrate(demo: Demo) -> None:
    from kickflip.planner.fit import fit_recording
    from kickflip.planner.output import write_json
    from kickflip.planner.plots.fit import fit_figure

    flips = {f.name: f for f in _need(demo, "lab", "the lab recordings, which did not load")}
    diag = _need(demo, "diagnose", "the diagnosis, which did not succeed")
    if CALIBRATION_RECORDING not in flips or CALIBRATION_RECORDING not in diag:
        raise StageNotRun(f"needs the recording {CALIBRATION_RECORDING} (not among --recordings)")
    f = flips[CALIBRATION_RECORDING]
    causes = tuple(diag[f.name].causes)
    session = demo.results.get("fit_sessions", {}).get(f.name)
    if session is not None:
        r = session.fit(causes)  # the diagnosis' NLP, base model already fitted
    else:
        r = fit_recording(f.rec, f.exp, causes, model="rigid", rest=f.rest, events=f.events)
    path = write_json(demo.out / f"fit-{f.name}.json", r.to_json())
    demo.results["calibration"] = (f, r, path)
    rows = [
        (name, f"{value:.5g}", f"{r.stderr.get(name, float('nan')):.2g}", "yes" if name in r.at_bound else "")
        for name, value in r.params.items()
    ]
    table = markdown_table(("parameter", "value", "standard error", "at bound"), rows)
    fig = demo.figure(
        f"fit-{f.name}.png",
        fit_figure(r),
        f"{f.name}: measured, base-model and calibrated rates, with the residuals",
    )
    notes = [f"Warning: {w}" for w in r.warnings]
    demo.sections.append(
        Section(
            f"Calibration of the board on {f.name}",
            (
                f"The causes named for {f.name} ({', '.join(causes) or 'none'}) fitted together: residual "
                f"{r.rms_dps:.2f} deg/s, {100 * r.rms_relative_to_peak:.2f} % of the peak roll rate "
                f"{r.peak_roll_dps:.0f} deg/s (base model {r.baseline_rms_dps:.1f} deg/s; the seed paper "
                f"tuned its two extensions by hand to within 5 %). IPOPT: {r.status}, {r.iterations} "
                f"iterations, {r.solve_time_s:.2f} s. Saved as `{path.name}` "
                "(what the planner's `--calibration` reads).",
                *notes,
            ),
            (table,),
            (fig,),
        )
    )


# ----------------------------------------------------------------------------- stage 5: plan

#: the seed paper's flight: target 0.300 s after the flick start (flick at 0.029 s, target 0.329 s)
PAPER_TARGET_AFTER_START_S = 0.300


def stage_plan(demo: Demo) -> None:
    from kickflip.planner.commands.report import plan_trajectories
    from kickflip.planner.output import write_json
    from kickflip.planner.plan.problem import DEFAULT_VARY, PlanProblem, load_calibration
    from kickflip.planner.plan.solve import plan_report, solve_plan
    from kickflip.planner.plots.plan import plan_figure

    f, fit, fit_path = _need(demo, "calibration", "the calibration, which did not succeed")
    values = load_calibration(str(fit_path), "rigid")
    ev = f.events
    # plan on the recording's own clock and flick timing: fitted times (the table release) are
    # times of that clock, so the plan keeps the rider's flick start and duration
    exp = f.exp.with_flick(start_s=ev.flick_start_s, duration_s=ev.flick_end_s - ev.flick_start_s)
    target = ev.flick_start_s + PAPER_TARGET_AFTER_START_S
    problem = PlanProblem(exp, "rigid", DEFAULT_VARY, "peak-pitch", values, target_time_s=target)
    sizes = {k: v for k, v in (("n_screen", demo.plan_starts), ("n_local", demo.plan_local)) if v}
    result = solve_plan(problem, progress=_indented, **sizes)
    rep = plan_report(result)
    rep["meta"] = str(f.toml_path)
    path = write_json(demo.out / "plan.json", rep)
    trajs = plan_trajectories(problem, rep, str(path))
    demo.results["plan"] = (problem, result, rep, trajs)
    fig = demo.figure(
        "plan.png",
        plan_figure(
            trajs,
            problem,
            title=f"plan for the board calibrated on {f.name} (rigid + {', '.join(fit.effects) or 'none'})",
        ),
        "the plan's roll and pitch against time beside the seed paper's two plans in the same physics",
    )
    rows = [_plan_row("plan (least peak pitch)", rep)]
    for name, p in rep["paper_plans"].items():
        rows.append(_plan_row(name.replace("_", " "), p))
    table = markdown_table(
        (
            "flick",
            "force (N)",
            "point (mm)",
            "direction",
            f"roll at {PAPER_TARGET_AFTER_START_S:.3f} s after the flick start (deg)",
            "peak |pitch| (deg)",
        ),
        rows,
    )
    demo.sections.append(
        Section(
            "The perfect flip for the calibrated board",
            (
                f"Target: roll {problem.target_deg:.0f} deg {PAPER_TARGET_AFTER_START_S:.3f} s after the "
                f"flick starts, with the least peak |pitch| over the flight; the flick starts and lasts as "
                f"in {f.name} ({ev.flick_start_s:.3f} s, "
                f"{1e3 * (ev.flick_end_s - ev.flick_start_s):.0f} ms); "
                f"force, point and direction free within the experiment's [plan] bounds. "
                f"{result.n_screened} starts screened in one batched evaluation, "
                f"{' / '.join(sorted({s.solver.upper() for s in result.locals}))} from the best "
                f"{len(result.locals)}: {result.total_s:.1f} s. Saved as `plan.json`.",
                *_release_note(values, trajs),
            ),
            (table,),
            (fig,),
        )
    )


def _release_note(values: dict, trajs: dict) -> tuple[str, ...]:
    """With a fitted table release: the yaw rate each flick leaves when the table lets go of the
    pitch (the gyroscopic term turns it into pitch afterwards), which is what the plan avoids."""
    t_rel = values.get("table_contact.release_s")
    if t_rel is None or t_rel < 0:
        return ()
    yaw = {
        name.replace("_", " "): float(np.interp(t_rel, tr.time_s, tr.rates_dps[:, 2]))
        for name, tr in trajs.items()
    }
    listed = ", ".join(f"{name} {r:.1f} deg/s" for name, r in yaw.items())
    return (
        f"The calibrated table edge holds the pitch until it releases the board at {t_rel:.3f} s; "
        f"the yaw rate left at that moment ({listed}) is what the gyroscopic term turns into pitch "
        "afterwards, so the least-pitch flick is the one that leaves none.",
    )


def _plan_row(name: str, p: dict) -> tuple:
    d = p["direction"]
    tilt = np.degrees(np.arccos(min(1.0, -d[2])))
    return (
        name,
        f"{p['force_N']:.2f}",
        f"[{1e3 * p['point_m'][0]:.1f}, {1e3 * p['point_m'][1]:.1f}]",
        f"{tilt:.1f} deg from straight down",
        f"{p['roll_deg']:.1f}",
        f"{p['max_abs_pitch_deg']:.1f}",
    )


# ----------------------------------------------------------------------------- stage 6: filmstrip


def stage_filmstrip(demo: Demo) -> None:
    from kickflip.planner.plots.filmstrip import Flip, filmstrip_figure

    rows, missing = [], []
    flips = {f.name: f for f in demo.results.get("lab", [])}
    atts = demo.results.get("attitude", {})
    default = demo.results.get("default_filter", "")
    f = flips.get(CALIBRATION_RECORDING)
    if f is not None and f.name in atts:
        att = atts[f.name][default]
        keep = att.time_s <= _flight_end_s(f)
        t0 = f.events.flick_start_s
        end = "before landing" if f.events.landing_s is not None else "end of recording"
        rows.append(
            Flip(
                f"measured {f.name}\n({default} estimate)",
                att.time_s[keep] - t0,
                att.quat[keep],
                end_label=end,
            )
        )
    else:
        missing.append(f"the measured flip (attitude of {CALIBRATION_RECORDING})")
    if "plan" in demo.results:
        from kickflip.planner.plan.solve import trajectory_of

        problem, result, _, _ = demo.results["plan"]
        t0 = problem.experiment.flick.start_s
        # a little past the target, so that the -360 deg moment is inside the trajectory
        tr = trajectory_of(problem, result.z, problem.target_s + 0.05)
        rows.append(Flip("planned\n(simulated)", tr.time_s - t0, tr.quat, tr.euler_deg[:, 0]))
    else:
        missing.append("the planned flip (plan)")
    if not rows:
        raise StageNotRun("needs " + " and ".join(missing))
    board = (f.exp if f is not None else default_experiment()).board
    fig = filmstrip_figure(
        rows,
        board,
        title="the board when its roll passes -90, -180, -270, -360 deg (times from the flick start)",
    )
    ref = demo.figure(
        "filmstrip.png",
        fig,
        "the board at the moments its roll passes -90, -180, -270 and -360 deg: "
        "measured (top) and planned (bottom), the seed paper's Figure 6 view",
    )
    demo.sections.append(
        Section(
            "Filmstrip: the measured and the planned flip",
            (
                "As in the seed paper's Figure 6: the board at the moments its roll passes -90, -180, -270 "
                "and -360 deg; each frame gives the time since the flick started and the pitch and yaw "
                "there.",
            ),
            (),
            (ref,),
        )
    )
    if missing:
        raise StagePartial("drawn without " + " and ".join(missing))


# ----------------------------------------------------------------------------- the run


STAGES: tuple[tuple[str, Callable[[Demo], None]], ...] = (
    ("simulate the paper's flick", stage_simulate),
    ("load the lab recordings", stage_load),
    ("estimate attitude", stage_attitude),
    ("diagnose each recording", stage_diagnose),
    ("calibrate the board", stage_calibrate),
    ("plan the perfect flip", stage_plan),
    ("draw the filmstrip", stage_filmstrip),
)


def summary(demo: Demo) -> str:
    """The summary: one row per recording (attitude, diagnosis), then the calibration and the plan."""
    flips = demo.results.get("lab", [])
    atts = demo.results.get("attitude", {})
    diags = demo.results.get("diagnose", {})
    default = demo.results.get("default_filter", "default")
    rows = []
    for f in flips:
        row = [f.name]
        if f.name in atts:
            t_end = _flight_end_s(f)
            r_def = _angle_at(atts[f.name][default], t_end)[0]
            r_pap = _angle_at(atts[f.name]["complementary"], t_end)[0]
            row.append(f"{r_def:.1f} / {r_pap:.1f}")
        else:
            row.append("not estimated")
        if f.name in diags:
            d = diags[f.name]
            row += [
                f"{d.baseline_rms_dps:.2f}",
                ", ".join(d.causes) or "none",
                f"{d.extended_rms_dps:.2f}",
                f"{100 * d.gain:.1f} %",
            ]
        else:
            row += ["not diagnosed"] + [""] * 3
        rows.append(tuple(row))
    parts = []
    if rows:
        parts.append(
            markdown_table(
                (
                    "recording",
                    f"roll before landing, {default} / paper filter (deg)",
                    "base model rms (deg/s)",
                    "causes",
                    "extended rms (deg/s)",
                    "gain",
                ),
                rows,
            )
        )
    if "calibration" in demo.results:
        f, r, _ = demo.results["calibration"]
        parts.append(
            f"- Calibrated on {f.name} with {', '.join(r.effects) or 'no effects'}: residual "
            f"{r.rms_dps:.2f} deg/s = {100 * r.rms_relative_to_peak:.2f} % of the peak roll rate "
            f"(base model {r.baseline_rms_dps:.1f} deg/s)."
        )
    if "plan" in demo.results:
        _, _, rep, _ = demo.results["plan"]
        paper = ", ".join(
            f"{name.replace('_', ' ')} {p['max_abs_pitch_deg']:.1f} deg (roll {p['roll_deg']:.0f})"
            for name, p in rep["paper_plans"].items()
        )
        _, force, point, direction, roll, peak = _plan_row("", rep)
        parts.append(
            f"- Plan: {force} N at {point} mm, {direction}: roll {roll} deg at the target, peak |pitch| "
            f"{peak} deg; the paper's plans in the same physics: peak |pitch| {paper}."
        )
    bad = [st for st in demo.stages if st.status != "ok"]
    for st in bad:
        parts.append(f"- Stage '{st.name}' {st.status.upper()}: {st.detail}")
    return "\n\n".join(parts)


def run_demo(out: Path, names: tuple[str, ...] = (), **options) -> tuple[Report, str, Path]:
    """Run every stage into ``out`` and write ``out/report.md``: ``(report, summary, path)``.

    ``names`` selects lab recordings (default: all); ``options`` are `Demo`'s reduction knobs.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the output folder ({exc.strerror})") from None
    demo = Demo(out, names, **options)
    t0 = time.perf_counter()
    for name, fn in STAGES:
        _run_stage(demo, name, fn)
    total = time.perf_counter() - t0
    text = summary(demo)
    command = f"kickflip demo --out {out}" + (f" --recordings {','.join(names)}" if names else "")
    if options:
        command += " (reduced: " + ", ".join(f"{k}={v}" for k, v in options.items()) + ")"
    report = Report(
        title="kickflip demo",
        lead=(
            f"Produced by `{command}` in {total:.0f} s on the lab recordings embedded in the package: "
            "attitude, diagnosis, calibration and a plan for the calibrated board."
        ),
        summary=text,
        stages=tuple(demo.stages),
        sections=tuple(demo.sections),
    )
    return report, text, write_report(out, report)


def _check_names(names: tuple[str, ...]) -> None:
    """Refuse unknown recording names before any work (when the lab data can be listed at all)."""
    try:
        from kickflip.sensing.data import lab_names
    except ModuleNotFoundError:
        return  # the load stage reports the missing module
    available = lab_names()
    for n in names:
        if n not in available:
            raise InputError(f"--recordings: unknown lab recording {n!r}; choose from {', '.join(available)}")


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    names = tuple(n.strip() for n in args.recordings.split(",") if n.strip()) if args.recordings else ()
    if args.recordings is not None and not names:
        raise InputError("--recordings: give at least one recording name")
    _check_names(names)
    t0 = time.perf_counter()
    report, text, path = run_demo(out, names)
    print(text)
    print(f"\nreport: {path} ({time.perf_counter() - t0:.0f} s)")
    if not report.complete:
        progress(
            "kickflip demo: incomplete: "
            + "; ".join(f"{st.name} {st.status}: {st.detail}" for st in report.stages if st.status != "ok")
        )
    return 0 if report.complete else 1
