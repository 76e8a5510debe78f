"""Calibration (issue 4): the paper's story on the lab flips, calibrated uncertainty, fit time.

1. Lab flips: the base model's gyro residual, then the paper's two extensions
   (rebound, table_contact) fitted, relative to the peak roll rate (the paper
   claimed +-5 %), and one more effect for comparison.  Writes the figure
   ``benchmarks/figures/calibration_flip-5N.png``.
2. Calibrated uncertainty: seeded synthetic recordings (the fitting model as
   truth, half-sine flick force, recorded through `kickflip.testing.recorder`: noise,
   quantisation, millisecond time stamps with jitter, landing) with
   rebound + table_contact hidden; the share of fitted parameters whose truth
   lies within 3 standard errors, and the residual with the right effects.
3. Time: median of one fit (one effect set, warm NLP) and of a session
   (NLP build + base fit + fit), against one forward simulation of the same
   flip in the same process; the cost of 20 fits on one recording (what
   diagnosis does).

The BROAD dataset (`/work/shared/data/broad/`) holds IMU motions, not flips
with a known force: it has nothing to calibrate, so this study does not use it.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

TITLE = "Calibration: fitting the effect library to a recording (kickflip fit)"

FIGURE = Path(__file__).with_name("figures") / "calibration_flip-5N.png"


def _lab_section(quick: bool) -> str:
    from kickflip.planner.fit import FitSession
    from kickflip.sensing.data import lab_names, load_lab

    rows = [
        "| recording | effects | rms (deg/s) | % of peak roll | per axis x/y/z (deg/s) | reduced chi2 | "
        "rest noise (deg/s) | status |",
        "|---|---|---|---|---|---|---|---|",
    ]
    sets = [(), ("table_contact",), ("rebound", "table_contact")]
    sets_more = [] if quick else [("rebound",), ("rebound", "table_contact", "air_drag")]
    names = ["flip-5N"] if quick else [n for n in lab_names() if n != "flip-5N-raw"]
    params_text = []
    for name in names:
        rec, exp = load_lab(name)
        s = FitSession(rec, exp)
        for eff in sets + sets_more:
            r = s.fit(eff, strict=False)
            axes = "/".join(f"{v:.2f}" for v in r.rms_per_axis_dps)
            rows.append(
                f"| {name} | {', '.join(eff) or 'base model'} | {r.rms_dps:.2f} | "
                f"{100 * r.rms_relative_to_peak:.2f} | {axes} | {r.chi2:.1f} | "
                f"{max(r.noise_dps):.2f} | {r.status} |"
            )
            if name == "flip-5N" and eff == ("rebound", "table_contact"):
                from kickflip.planner.output import save_figure
                from kickflip.planner.plots.fit import fit_figure

                FIGURE.parent.mkdir(exist_ok=True)
                save_figure(FIGURE, fit_figure(r))
                params_text = [f"- `{k}` = {v:.5g} +- {r.stderr[k]:.2g}" for k, v in r.params.items()]
    return (
        "\n".join(rows)
        + "\n\nflip-5N, rebound + table_contact (figure `benchmarks/figures/calibration_flip-5N.png`):\n\n"
        + "\n".join(params_text)
    )


def _coverage_section(quick: bool) -> str:
    from kickflip.planner.fit import FitSession
    from kickflip.testing.synthetic import synthetic_case

    n = 3 if quick else 36
    inside = total = 0
    per: dict[str, list[float]] = {}
    rel, ratio, chi2 = [], [], []
    failed = 0
    for seed in range(1000, 1000 + n):
        case = synthetic_case(seed, ("rebound", "table_contact"))
        s = FitSession(case.recording, case.experiment)
        base = s.base(strict=False)
        r = s.fit(case.effects, strict=False)
        failed += r.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        rel.append(r.rms_relative_to_peak)
        ratio.append(r.rms_dps / base.rms_dps)
        chi2.append(r.chi2)
        for name, truth in case.truth.items():
            z = (r.params[name] - truth) / r.stderr[name]
            per.setdefault(name, []).append(z)
            inside += abs(z) <= 3
            total += 1
    lines = [
        f"{n} trials (seeds 1000-{999 + n}), rebound + table_contact hidden, gyro noise 0.3 deg/s, 200 Hz "
        "with 1 ms jitter and `millis()` stamps, FSR at 0.01 N; fitted with the right effects.",
        "",
        f"- truth within 3 standard errors: **{inside}/{total} = {100 * inside / total:.0f} %** of fitted "
        "parameters (target >= 90 %)",
    ]
    for name, zs in per.items():
        za = np.abs(np.asarray(zs))
        lines.append(
            f"  - `{name}`: {100 * np.mean(za <= 3):.0f} % within 3 SE, median |z| {np.median(za):.2f}, "
            f"mean z {np.mean(zs):+.2f}"
        )
    lines += [
        f"- residual with the right effects: median {100 * np.median(rel):.3f} % of the peak roll rate "
        f"(max {100 * np.max(rel):.3f} %; target < 1 %); median ratio to the base model "
        f"{np.median(ratio):.4f} (max {np.max(ratio):.4f}; target < 0.1)",
        f"- reduced chi-square (noise and time-stamp weights): median {np.median(chi2):.2f}",
        f"- fits that did not converge: {failed}/{n}",
    ]
    return "\n".join(lines)


def _timing_section(quick: bool) -> str:
    from kickflip.dynamics.simulate import simulate
    from kickflip.planner.fit import FitSession
    from kickflip.testing.synthetic import synthetic_case

    reps = 2 if quick else 7
    case = synthetic_case(2000, ("rebound", "table_contact"))
    sim_t, fit_t, session_t, fit_cpu = [], [], [], []
    for _ in range(reps):
        t = time.perf_counter()
        simulate(case.experiment, "rigid", (), t_end_s=0.45, fs_hz=200.0)
        sim_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        s = FitSession(case.recording, case.experiment)
        s.base(strict=False)
        t1, c1 = time.perf_counter(), time.process_time()
        s.fit(case.effects, strict=False)
        fit_t.append(time.perf_counter() - t1)
        fit_cpu.append(time.process_time() - c1)
        session_t.append(time.perf_counter() - t)
    from kickflip.planner.diagnosis.search import candidates_for

    lab = candidates_for("rigid")  # the lab's effects (the street's need a street trick)

    t, c = time.perf_counter(), time.process_time()
    s = FitSession(case.recording, case.experiment)
    build, build_cpu = time.perf_counter() - t, time.process_time() - c

    singles = [(e,) for e in lab]
    pairs = [("rebound", e) for e in lab if e != "rebound"]
    sets = (singles + pairs)[: 4 if quick else 19]
    t, c = time.perf_counter(), time.process_time()
    s.base(strict=False)
    statuses = [s.fit(eff, strict=False).status for eff in sets]
    many, many_cpu = time.perf_counter() - t + build, time.process_time() - c + build_cpu
    sim = statistics.median(sim_t)
    return "\n".join(
        [
            "| what | median wall time (s) | ratio to one forward simulation |",
            "|---|---|---|",
            f"| one forward simulation (`simulate`, VM) | {sim:.3f} | 1 |",
            f"| one fit, rebound + table_contact (warm session) | {statistics.median(fit_t):.3f} | "
            f"{statistics.median(fit_t) / sim:.0f} |",
            f"| session: build NLP + base fit + that fit | {statistics.median(session_t):.3f} | "
            f"{statistics.median(session_t) / sim:.0f} |",
            "",
            f"{reps} repetitions (target: one fit <= 1 s); CPU time of one fit (median) "
            f"{statistics.median(fit_cpu):.3f} s (the machine is shared: wall >= CPU).  "
            f"{len(sets) + 1} fits on one new recording (build + base + "
            f"{'single effects' if quick else 'every single effect + rebound pairs'}, as diagnosis does): "
            f"{many:.1f} s wall, {many_cpu:.1f} s CPU "
            f"({sum(st.startswith('Solve') for st in statuses)}/{len(sets)} converged).",
        ]
    )


def run(quick: bool) -> str:
    parts = [
        "### Lab flips: the paper's story\n\n" + _lab_section(quick),
        "### Calibrated uncertainty (synthetic, known effects)\n\n" + _coverage_section(quick),
        "### Time\n\n" + _timing_section(quick),
    ]
    return "\n\n".join(parts)
