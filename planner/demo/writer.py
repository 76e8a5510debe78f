"""The demo's report: one markdown section per stage result, its figures and saved results.

Each ``section_*`` function takes the output folder and a stage's result from
`planner.demo.pipeline`, saves that stage's figures (PNG) and results (JSON) beside
the report, and returns its `Section`; `summary` is the table at the top.  Nothing
here computes a result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kickflip.planner.demo.pipeline import (
    PAPER_TARGET_AFTER_START_S,
    Attitudes,
    Calibrated,
    Diagnoses,
    Filmstrip,
    LabFlip,
    Planned,
    Results,
    Simulated,
)
from kickflip.planner.output import save_figure, write_json
from kickflip.planner.report import FigureRef, Section, StageStatus, markdown_table


def figure(out: Path, name: str, fig, caption: str) -> FigureRef:
    """Save ``fig`` as ``out/name`` and refer to it from the report."""
    save_figure(out / name, fig)
    return FigureRef(name, caption)


def _angles_at(time_s: np.ndarray, euler_deg: np.ndarray, t: float) -> np.ndarray:
    return np.array([np.interp(t, time_s, euler_deg[:, k]) for k in range(3)])


def _triple(a: np.ndarray) -> str:
    return f"{a[0]:.1f} / {a[1]:.1f} / {a[2]:.1f}"


# ----------------------------------------------------------------------------- stage 1: simulate


def section_simulate(out: Path, sim: Simulated) -> Section:
    from kickflip.planner.plots.trajectory import trajectory_figure

    exp = sim.experiment
    fig = trajectory_figure(
        list(sim.trajectories),
        title="seed paper's flick (5 N at [89.5, 42.5] mm): rigid body (solid) vs paper model (dashed)",
        flick=(exp.flick.start_s, exp.flick.end_s),
    )
    # the rates panel's legend where no line runs (the roll rate sits near -850 deg/s in flight)
    fig.axes[1].legend(fontsize=8, ncol=2, loc="center right")
    ref = figure(out, "simulate.png", fig, "the seed paper's flick simulated with both models")
    t_target = exp.plan.target_time_s
    rows = []
    for tr in sim.trajectories:
        r, p, y = _angles_at(tr.time_s, tr.euler_deg, t_target)
        rows.append((tr.model, f"{r:.1f}", f"{p:.1f}", f"{y:.1f}"))
    table = markdown_table(("model", f"roll at {t_target:.3f} s (deg)", "pitch (deg)", "yaw (deg)"), rows)
    return Section(
        "Simulation of the seed paper's flick",
        (
            "The paper's model drops the gyroscopic term of Euler's equations and integrates body "
            "rates as Euler-angle rates; the rigid-body model keeps both.",
        ),
        (table,),
        (ref,),
    )


# ----------------------------------------------------------------------------- stage 2: the recordings


def section_lab(flips: tuple[LabFlip, ...]) -> Section:
    rows = []
    for f in flips:
        rec, ev, rest = f.flip.samples, f.flip.events, f.flip.rest
        land = f"{ev.landing_s:.3f}" if ev.landing_s is not None else "none"
        rows.append(
            (
                f.name,
                rec.n,
                f"{rec.fs_hz:.0f}",
                "yes" if rec.force_N is not None else "no",
                f"{ev.flick_start_s:.3f} - {ev.flick_end_s:.3f} ({ev.flick_source})",
                land,
                f"{np.max(rest.gyro_noise_dps):.2f}",
                f"{np.max(np.abs(rest.gyro_bias_dps)):.2f}",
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
    return Section(
        "The embedded lab recordings (simulated)",
        (
            "Simulated by an independent simulator, not this project's code. Each recording starts at "
            "rest (gyro bias, noise and initial tilt are measured there), then "
            "the flick (found from the force column), the free flight, and the landing impact, "
            "which is excluded from fitting.",
        ),
        (table,),
    )


# ----------------------------------------------------------------------------- stage 3: attitude


def section_attitude(out: Path, flips: tuple[LabFlip, ...], atts: Attitudes) -> Section:
    from kickflip.planner.plots.attitude import attitude_figure

    default = atts.default_filter
    rows, figures = [], []
    for f in flips:
        a = atts.flips[f.name]
        t_end = f.flight_end_s
        rows.append(
            (
                f.name,
                *(_triple(_angles_at(e.time_s, e.euler_deg, t_end)) for e in (a.default, a.paper, a.gyro)),
            )
        )
        fig = attitude_figure(
            a.default, [a.paper], f.flip.events, f.flip.samples, title=f"{f.name}: attitude against time"
        )
        caption = f"{f.name}: attitude against time, {default} (default) and the paper's complementary filter"
        figures.append(figure(out, f"attitude-{f.name}.png", fig, caption))
    table = markdown_table(
        (
            "recording",
            f"{default} (default): roll / pitch / yaw before landing (deg)",
            "paper's complementary filter (deg)",
            "gyro integration only (deg)",
        ),
        rows,
    )
    return Section(
        "Attitude",
        (
            f"The default filter ({default}) beside the seed paper's complementary filter "
            "(alpha = 0.96), which trusts the accelerometer even in free flight, where it reads about "
            "0 g. Angles are ZYX, roll and yaw unwrapped, at the last sample before the landing impact; "
            "the bias-corrected gyro integration alone (no accelerometer) is a third opinion over a "
            "flight this short.",
        ),
        (table,),
        tuple(figures),
    )


# ----------------------------------------------------------------------------- stage 4: diagnose


def section_diagnose(out: Path, flips: tuple[LabFlip, ...], diags: Diagnoses) -> Section:
    from kickflip.planner.plots.diagnose import diagnosis_figure

    rows, figures = [], []
    for f in flips:
        fd = diags.flips[f.name]
        d = fd.diagnosis
        note = ""
        if fd.twin is not None:
            note = f"same samples as {fd.twin} (max difference {fd.max_difference_dps:.1g} deg/s)"
        else:
            write_json(out / f"diagnose-{f.name}.json", d.to_json())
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
                f"{fd.seconds:.1f}" + (f"; {note}, its diagnosis applies" if note else ""),
            )
        )
        if fd.twin is not None:
            continue  # its figure is the twin's
        figures.append(
            figure(
                out,
                f"diagnose-{f.name}.png",
                diagnosis_figure(d),
                f"{f.name}: measured vs simulated rates before (base) and after (extended) the causes are "
                "added, residuals, and every candidate's score",
            )
        )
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
    return Section(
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


# ----------------------------------------------------------------------------- stage 5: calibrate


def section_calibrate(out: Path, cal: Calibrated) -> Section:
    from kickflip.planner.plots.fit import fit_figure

    name, r = cal.lab.name, cal.calibration.fit
    path = write_json(out / f"fit-{name}.json", cal.calibration.to_json())
    rows = [
        (k, f"{value:.5g}", f"{r.stderr.get(k, float('nan')):.2g}", "yes" if k in r.at_bound else "")
        for k, value in r.params.items()
    ]
    table = markdown_table(("parameter", "value", "standard error", "at bound"), rows)
    fig = figure(
        out,
        f"fit-{name}.png",
        fit_figure(r),
        f"{name}: measured, base-model and calibrated rates, with the residuals",
    )
    notes = [f"Warning: {w}" for w in r.warnings]
    return Section(
        f"Calibration of the board on {name}",
        (
            f"The causes named for {name} ({', '.join(cal.causes) or 'none'}) fitted together: residual "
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


# ----------------------------------------------------------------------------- stage 6: plan


def section_plan(out: Path, planned: Planned) -> Section:
    from kickflip.planner.commands.report import plan_trajectories
    from kickflip.planner.plots.plan import plan_figure

    p, cal = planned.plan, planned.calibrated
    f, ev = cal.lab, cal.lab.flip.events
    rep = p.to_json()
    rep["meta"] = str(f.toml_path)
    path = write_json(out / "plan.json", rep)
    trajs = plan_trajectories(p.problem, rep, str(path))
    fig = figure(
        out,
        "plan.png",
        plan_figure(
            trajs,
            p.problem,
            title=f"plan for the board calibrated on {f.name} "
            f"(rigid + {', '.join(cal.calibration.effects) or 'none'})",
        ),
        "the plan's roll and pitch against time beside the seed paper's two plans in the same physics",
    )
    rows = [plan_row("plan (least peak pitch)", rep)]
    for name, paper in rep["paper_plans"].items():
        rows.append(plan_row(name.replace("_", " "), paper))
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
    result = p.solution
    return Section(
        "The perfect flip for the calibrated board",
        (
            f"Target: roll {p.target_roll_deg:.0f} deg {PAPER_TARGET_AFTER_START_S:.3f} s after the "
            f"flick starts, with the least peak |pitch| over the flight; the flick starts and lasts as "
            f"in {f.name} ({ev.flick_start_s:.3f} s, "
            f"{1e3 * (ev.flick_end_s - ev.flick_start_s):.0f} ms); "
            f"force, point and direction free within the experiment's [plan] bounds. "
            f"{result.n_screened} starts screened in one batched evaluation, "
            f"{' / '.join(sorted({s.solver.upper() for s in result.locals}))} from the best "
            f"{len(result.locals)}: {result.total_s:.1f} s. Saved as `plan.json`.",
            *_release_note(planned.values, trajs),
        ),
        (table,),
        (fig,),
    )


def _release_note(values, trajs: dict) -> tuple[str, ...]:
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


def plan_row(name: str, p: dict) -> tuple:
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


# ----------------------------------------------------------------------------- stage 7: filmstrip


def section_filmstrip(out: Path, strip: Filmstrip) -> Section:
    from kickflip.planner.plots.filmstrip import filmstrip_figure

    fig = filmstrip_figure(
        list(strip.rows),
        strip.board,
        title="the board when its roll passes -90, -180, -270, -360 deg (times from the flick start)",
    )
    ref = figure(
        out,
        "filmstrip.png",
        fig,
        "the board at the moments its roll passes -90, -180, -270 and -360 deg: "
        "measured (top) and planned (bottom), the seed paper's Figure 6 view",
    )
    return Section(
        "Filmstrip: the measured and the planned flip",
        (
            "As in the seed paper's Figure 6: the board at the moments its roll passes -90, -180, -270 "
            "and -360 deg; each frame gives the time since the flick started and the pitch and yaw "
            "there.",
        ),
        (),
        (ref,),
    )


# ----------------------------------------------------------------------------- the summary


def summary(results: Results, stages: list[StageStatus]) -> str:
    """The summary: one row per recording (attitude, diagnosis), then the calibration and the plan."""
    atts = results.attitudes
    diags = results.diagnoses.flips if results.diagnoses is not None else {}
    default = atts.default_filter if atts is not None else "default"
    rows = []
    for f in results.lab or ():
        row = [f.name]
        if atts is not None and f.name in atts.flips:
            a, t_end = atts.flips[f.name], f.flight_end_s
            r_def = _angles_at(a.default.time_s, a.default.euler_deg, t_end)[0]
            r_pap = _angles_at(a.paper.time_s, a.paper.euler_deg, t_end)[0]
            row.append(f"{r_def:.1f} / {r_pap:.1f}")
        else:
            row.append("not estimated")
        if f.name in diags:
            d = diags[f.name].diagnosis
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
    if results.calibrated is not None:
        f, r = results.calibrated.lab, results.calibrated.calibration.fit
        parts.append(
            f"- Calibrated on {f.name} with {', '.join(r.effects) or 'no effects'}: residual "
            f"{r.rms_dps:.2f} deg/s = {100 * r.rms_relative_to_peak:.2f} % of the peak roll rate "
            f"(base model {r.baseline_rms_dps:.1f} deg/s)."
        )
    if results.planned is not None:
        rep = results.planned.plan.to_json()
        paper = ", ".join(
            f"{name.replace('_', ' ')} {p['max_abs_pitch_deg']:.1f} deg (roll {p['roll_deg']:.0f})"
            for name, p in rep["paper_plans"].items()
        )
        _, force, point, direction, roll, peak = plan_row("", rep)
        parts.append(
            f"- Plan: {force} N at {point} mm, {direction}: roll {roll} deg at the target, peak |pitch| "
            f"{peak} deg; the paper's plans in the same physics: peak |pitch| {paper}."
        )
    for st in stages:
        if st.status != "ok":
            parts.append(f"- Stage '{st.name}' {st.status.upper()}: {st.detail}")
    return "\n\n".join(parts)
