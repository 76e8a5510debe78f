"""Flick inference on generated street flips: coverage of the determined combination, edge, residual.

Each draw is a short generated session (``kickflip.testing.street``: its own truth model, no code
shared with the tool) with one kickflip or heelflip, 100-400 Hz, no force sensor, the IMU off-centre
and misoriented (signed axis permutation and an unstated tilt), the gyro with its own scale errors
and low-pass filter; seeds from `FIRST_SEED` on (the tests use seeds below 1000).  Each goes through
``kickflip.flick(rec, trick=1)`` (the path of ``kickflip flick REC.csv --trick 1``) with the base
model.

Truth: the generator's flick is a half-sine push of ``flick_N`` normal to the deck at
``(x_f, y_f)``: its roll impulse is ``-y_f flick_N (2 / pi) duration`` (N m s) and the roll-rate
change it gives ``that / I_x`` with the true board's roll inertia.  The tool knows only the street
preset's inertia, so the study compares the roll-rate change (what the gyro determines whatever the
inertia) and reports the roll impulse's error beside (it carries the preset's inertia error).

Scored: coverage (|fit - truth| <= 3 SE of the roll-rate change), the edge (heel/toe) right, the
residual over the free flight against the in-flight noise, the fit's time.

``--base-only`` runs only the base-model study (generated sessions' flips, no effect named);
``--right-only`` runs only the study with the right effects (single street flips with hidden street
effects, fitted with the hidden one named: see `right_one`); ``--diagnose`` runs ``kickflip.diagnose``
on the same flips; ``--quick`` takes `N_QUICK` draws; ``--first SEED`` and ``--count N`` take the
seeds from ``SEED`` (default each study's own first seed) and ``N`` of them.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TITLE = "Street flicks: kickflip flick on generated street flips (coverage, edge, residual)"
FIRST_SEED = 70_000
N_FULL = 30
N_QUICK = 6
KINDS = ("kickflip", "heelflip")


def truth_of(session) -> dict:
    """The true flick of the session's one trick: roll impulse, roll-rate change, edge, timing."""
    piece = session.pieces[0]
    plan, board = piece.plan, session.board
    xf, yf = plan.flick_point_m
    impulse = piece.flight.feet.flick_N * (2.0 / math.pi) * plan.flick_duration_s
    roll = -yf * impulse
    heel = (yf > 0) == (session.stance == "regular")
    return {
        "kind": plan.kind,
        "impulse_Ns": impulse,
        "roll_impulse_Nms": roll,
        "roll_rate_change_dps": math.degrees(roll / board.inertia_kgm2[0]),
        "point_m": (xf, yf),
        "edge": "heel" if heel else "toe",
        "onset_s": plan.flick_start_s,
        "duration_s": plan.flick_duration_s,
        "rate_hz": session.imu.rate_hz,
    }


def feet_rate_change_dps(session, start_s: float) -> float:
    """The true body-x rate's change from ``start_s`` (the model's start) to the feet leaving the
    board: the flick's and everything else the feet did to the roll (the scoop's push at deck height,
    the gyroscopic terms of the levelling), deg/s."""
    t, w = session.grid_time_s, session.grid_omega
    plan = session.pieces[0].plan
    return math.degrees(float(np.interp(plan.feet_off_s, t, w[:, 0]) - np.interp(start_s, t, w[:, 0])))


def draw(seed: int, folder: Path):
    """The session of ``seed`` written to ``folder`` (CSV + TOML), the session and its truth, or None
    when the generator cannot place the trick (listed by the study)."""
    from kickflip.testing.street import generate_session

    rng = np.random.default_rng(seed)
    kind = KINDS[int(rng.integers(len(KINDS)))]
    rate = float(rng.uniform(100.0, 400.0))
    try:
        session = generate_session(seed, duration_s=14.0, n_tricks=1, kinds=kind, rate_hz=rate)
    except ValueError:
        return None
    csv, toml = session.write(folder, f"flick-{seed}")
    return csv, toml, truth_of(session), session


def one(seed: int, folder: Path) -> dict | None:
    import kickflip

    drawn = draw(seed, folder)
    if drawn is None:
        return {"seed": seed, "skipped": "the generator could not place the trick"}
    csv, toml, truth, session = drawn
    rec = kickflip.load_recording(csv, toml)
    report = kickflip.find_tricks(rec)
    if len(report.tricks) != 1:
        return {"seed": seed, "skipped": f"{len(report.tricks)} tricks found (1 generated)", **truth}
    t0 = time.perf_counter()
    inf = kickflip.flick(rec, trick=1)
    wall = time.perf_counter() - t0
    fit = inf.fit
    d, se = fit.derived, fit.derived_stderr
    z = (d["roll_rate_change_dps"] - truth["roll_rate_change_dps"]) / se["roll_rate_change_dps"]
    costs = {e.edge: e.cost for e in fit.edges}
    feet = feet_rate_change_dps(session, fit.window.start_s)
    return {
        "seed": seed,
        **truth,
        "fit_rate_change_dps": d["roll_rate_change_dps"],
        "fit_rate_change_se_dps": se["roll_rate_change_dps"],
        "fit_roll_impulse_Nms": d["roll_impulse_Nms"],
        "z": z,
        "feet_rate_change_dps": feet,
        "z_feet": (d["roll_rate_change_dps"] - feet) / se["roll_rate_change_dps"],
        "edge_fit": fit.edge,
        "edge_cost_ratio": max(costs.values()) / min(costs.values()),
        "rms_flight_dps": fit.rms_flight_dps,
        "noise_dps": float(np.sqrt(np.mean(fit.sigma_dps**2))),
        "chi2": fit.chi2,
        "at_bound": [w for w in fit.warnings if "bound" in w],
        "time_s": wall,
    }


def study(seeds: list[int], progress: bool = True) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in seeds:
            r = one(s, Path(tmp))
            rows.append(r)
            if progress:
                if "skipped" in r:
                    print(f"[flick] seed {s}: skipped ({r['skipped']})", file=sys.stderr, flush=True)
                else:
                    print(
                        f"[flick] seed {s} {r['kind']} {r['rate_hz']:.0f} Hz: rate change "
                        f"{r['fit_rate_change_dps']:.1f} +- {r['fit_rate_change_se_dps']:.1f} vs "
                        f"{r['roll_rate_change_dps']:.1f} deg/s (z {r['z']:+.2f}); edge {r['edge_fit']} "
                        f"(true {r['edge']}); flight rms {r['rms_flight_dps']:.2f} deg/s; "
                        f"{r['time_s']:.1f} s",
                        file=sys.stderr,
                        flush=True,
                    )
    return rows


def report(rows: list[dict]) -> str:
    done = [r for r in rows if "skipped" not in r]
    skipped = [r for r in rows if "skipped" in r]
    if not done:
        return "No draw could be fitted."
    z = np.array([r["z"] for r in done])
    cover = float(np.mean(np.abs(z) <= 3.0))
    edge = float(np.mean([r["edge_fit"] == r["edge"] for r in done]))
    ratio = np.array([r["rms_flight_dps"] / r["noise_dps"] for r in done])
    rel = np.array([(r["fit_rate_change_dps"] / r["roll_rate_change_dps"] - 1.0) for r in done])
    imp = np.array([(r["fit_roll_impulse_Nms"] / r["roll_impulse_Nms"] - 1.0) for r in done])
    zf = np.array([r["z_feet"] for r in done])
    feet = np.array([r["feet_rate_change_dps"] / r["roll_rate_change_dps"] - 1.0 for r in done])
    times = np.array([r["time_s"] for r in done])
    lines = [
        f"{len(done)} generated street flips fitted (seeds {rows[0]['seed']}-{rows[-1]['seed']}, "
        "kickflips and heelflips, 100-400 Hz, no force sensor, the IMU off-centre and misoriented), "
        "base model, "
        f"`kickflip.flick(rec, trick=1)`; {len(skipped)} draws skipped"
        + (" (" + "; ".join(f"{r['seed']}: {r['skipped']}" for r in skipped) + ")" if skipped else "")
        + ".",
        "",
        "| measure | result |",
        "|---|---|",
        f"| roll-rate change within 3 SE of the truth | {100 * cover:.0f} % "
        f"({int(np.sum(np.abs(z) <= 3))}/{len(z)}) |",
        f"| within 1 SE | {100 * float(np.mean(np.abs(z) <= 1)):.0f} % |",
        "| the true roll-rate change from the model's start to the feet leaving, over the flick's own, "
        f"median (95th pct of abs) | {100 * np.median(feet):+.1f} % "
        f"({100 * np.percentile(np.abs(feet), 95):.1f} %) |",
        "| fitted roll-rate change within 3 SE of that feet-on change | "
        f"{100 * float(np.mean(np.abs(zf) <= 3)):.0f} % |",
        f"| error of the roll-rate change, median abs (95th pct) | {100 * np.median(np.abs(rel)):.2f} % "
        f"({100 * np.percentile(np.abs(rel), 95):.2f} %) |",
        f"| error of the roll impulse (N m s, the street preset's roll inertia), median abs | "
        f"{100 * np.median(np.abs(imp)):.1f} % |",
        f"| edge right (both edges fitted, the better kept) | {100 * edge:.0f} % |",
        "| wrong edge's cost over the right one's, median (min) | "
        f"{np.median([r['edge_cost_ratio'] for r in done]):.3g} "
        f"({min(r['edge_cost_ratio'] for r in done):.3g}) |",
        f"| residual over the free flight / in-flight noise, median (95th pct) | {np.median(ratio):.1f} "
        f"({np.percentile(ratio, 95):.1f}) |",
        f"| time per fit (in-process), median (max) | {np.median(times):.1f} s ({times.max():.1f} s) |",
        "",
        "The roll-rate change's standard error includes the gyro's 3 % sensitivity tolerance (the "
        "MPU6050 datasheet's; no one recording pins the scale down); the base model has no feet on the "
        "board (the front foot's levelling torque is a street effect), so its residual is far above the "
        "noise and the standard errors are widened by the square root of the reduced chi-square.",
    ]
    lines += [
        "",
        "What the base model attributes to the flick is every roll torque the feet exert while they are on "
        "(the generator's scoop pushes across the tail at deck height, above the centre of mass, and rolls "
        "the board too; the levelling foot's pitch, wrong in the base model, enters the roll through the "
        "gyroscopic terms): the rows above compare with both.",
        "",
        "| seed | kind | Hz | fitted (deg/s) | SE | flick's own | feet-on total | z | edge |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in done:
        lines.append(
            f"| {r['seed']} | {r['kind']} | {r['rate_hz']:.0f} | {r['fit_rate_change_dps']:.1f} | "
            f"{r['fit_rate_change_se_dps']:.1f} | {r['roll_rate_change_dps']:.1f} | "
            f"{r['feet_rate_change_dps']:.1f} | "
            f"{r['z']:+.2f} | {r['edge_fit']} ({r['edge']}) |"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the right effects
#
# Single street flips with hidden street effects (``kickflip.testing.street_flip``: its own truth
# forms, a quarter of the seeds nulls) fitted WITH the hidden effect named to the fit (the lever
# arm acts on the accelerometer only: none for the gyro fit).  Scored: the residual in units of each
# reading's noise (`StreetFit.noise_ratio`: the noise from the fit's residuals, and the time
# stamps' rounding), coverage of the flick's roll-rate change, roll impulse, onset and duration
# within 3 SE, the edge, the CPU time of the fit.

RIGHT_FIRST_SEED = 80_000
#: the effect named to the fit for each hidden one (the lever arm is not seen by the gyro)
RIGHT = {"tail_contact": ("tail_contact",), "foot_drag": ("foot_drag",), "truck_inertia": ("truck_inertia",)}


def right_effects(hidden) -> tuple[str, ...]:
    return tuple(e for h in hidden for e in RIGHT.get(h, ()))


def flip_truth(f) -> dict:
    """The generated flip's flick: roll impulse (the toe's push normal to the deck at ``(x, y)``:
    ``-y J``), the roll-rate change with the board's true roll inertia, onset, duration, edge."""
    fl = f.flip["flick"]
    roll = -fl["point_m"][1] * fl["impulse_Ns"]
    return {
        "hidden": f.flip["effects"],
        "kind": f.flip["kind"],
        "rate_hz": f.truth["sample_rate_hz"],
        "roll_impulse_Nms": roll,
        "roll_rate_change_dps": math.degrees(roll / f.flip["board"]["inertia_kgm2"][0]),
        "onset_s": fl["start_s"],
        "duration_s": fl["duration_s"],
        "edge": fl["edge"],
    }


def right_one(seed: int, folder: Path) -> dict:
    import kickflip
    from kickflip.street_fit import trick_window
    from kickflip.testing.street_flip import generate_street_flip

    f = generate_street_flip(seed)
    truth = flip_truth(f)
    csv, toml = f.write(folder, f"flip-{seed}")
    rec = kickflip.load_recording(csv, toml)
    effects = right_effects(truth["hidden"])
    try:
        kickflip.find_tricks(rec)
        trick_window(rec, 1)  # the detection and the attitude estimate (cached), timed apart
        t0 = time.process_time()
        inf = kickflip.flick(rec, trick=1, effects=effects)
        cpu = time.process_time() - t0
    except Exception as exc:  # a failed fit is a result of the study, with its reason
        return {"seed": seed, **truth, "effects": effects, "error": f"{type(exc).__name__}: {exc}"}
    fit = inf.fit
    d, se = fit.derived, fit.derived_stderr
    p, pse = fit.params, fit.stderr

    def z(value, sd, true):
        return (value - true) / sd if sd > 0 else math.inf

    return {
        "seed": seed,
        **truth,
        "effects": effects,
        "noise_ratio": fit.noise_ratio,
        "chi2": fit.chi2,
        "fit_rate_change_dps": d["roll_rate_change_dps"],
        "fit_rate_change_se_dps": se["roll_rate_change_dps"],
        "z_rate": z(d["roll_rate_change_dps"], se["roll_rate_change_dps"], truth["roll_rate_change_dps"]),
        "z_impulse": z(d["roll_impulse_Nms"], se["roll_impulse_Nms"], truth["roll_impulse_Nms"]),
        "z_onset": z(p["flick.onset_s"], pse["flick.onset_s"], truth["onset_s"]),
        "z_duration": z(p["flick.duration_s"], pse["flick.duration_s"], truth["duration_s"]),
        "edge_fit": fit.edge,
        "warnings": list(fit.warnings),
        "clipped_share": float(np.mean(fit.window.saturated.any(axis=1))),
        "cpu_s": cpu,
    }


def right_study(seeds: list[int], progress: bool = True) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in seeds:
            r = right_one(s, Path(tmp))
            rows.append(r)
            if progress:
                hidden = ",".join(r["hidden"]) or "none"
                if "error" in r:
                    print(f"[flick-right] seed {s} ({hidden}): {r['error']}", file=sys.stderr, flush=True)
                else:
                    print(
                        f"[flick-right] seed {s} {r['kind']} {r['rate_hz']:.0f} Hz hidden {hidden}: "
                        f"residual {r['noise_ratio']:.2f} x noise; "
                        f"rate change {r['fit_rate_change_dps']:.1f} "
                        f"+- {r['fit_rate_change_se_dps']:.1f} vs {r['roll_rate_change_dps']:.1f} deg/s "
                        f"(z {r['z_rate']:+.2f}); edge {r['edge_fit']} ({r['edge']}); {r['cpu_s']:.1f} s CPU",
                        file=sys.stderr,
                        flush=True,
                    )
    return rows


def right_report(rows: list[dict]) -> str:
    done = [r for r in rows if "error" not in r]
    failed = [r for r in rows if "error" in r]
    if not done:
        return "No draw could be fitted."
    ratio = np.array([r["noise_ratio"] for r in done])
    cpu = np.array([r["cpu_s"] for r in done])

    def cover(key: str) -> str:
        zz = np.array([r[key] for r in done])
        return f"{100 * float(np.mean(np.abs(zz) <= 3)):.0f} % ({int(np.sum(np.abs(zz) <= 3))}/{len(zz)})"

    by: dict[str, list[float]] = {}
    for r in done:
        by.setdefault(",".join(r["hidden"]) or "none", []).append(r["noise_ratio"])
    lines = [
        f"{len(done)} generated street flips (`kickflip.testing.street_flip`, seeds {rows[0]['seed']}-"
        f"{rows[-1]['seed']}, effects drawn: a quarter nulls, else one of tail_contact, foot_drag, "
        "truck_inertia, lever_arm; kickflips and heelflips, 100-400 Hz, no force sensor, the IMU off-centre "
        "and misoriented), each fitted by `kickflip.flick(rec, trick=1, effects=...)` with the hidden "
        "effect named (none for a null or the lever arm, which the gyro does not see)"
        + (f"; {len(failed)} failed (" + "; ".join(f"{r['seed']}: {r['error']}" for r in failed) + ")")
        + ".",
        "",
        "| measure | result |",
        "|---|---|",
        f"| residual / noise, median (max) | {np.median(ratio):.2f} ({ratio.max():.2f}) |",
        f"| fits within 2x the noise | {100 * float(np.mean(ratio <= 2)):.0f} % "
        f"({int(np.sum(ratio <= 2))}/{len(ratio)}) |",
        "| residual / noise by hidden effect, median (max) | "
        + "; ".join(f"{k} {np.median(v):.2f} ({max(v):.2f}, n={len(v)})" for k, v in sorted(by.items()))
        + " |",
        f"| roll-rate change within 3 SE | {cover('z_rate')} |",
        f"| roll impulse within 3 SE | {cover('z_impulse')} |",
        f"| flick onset within 3 SE | {cover('z_onset')} |",
        f"| flick duration within 3 SE | {cover('z_duration')} |",
        f"| edge right | {100 * float(np.mean([r['edge_fit'] == r['edge'] for r in done])):.0f} % |",
        f"| CPU time of the fit, median (max) | {np.median(cpu):.1f} s ({cpu.max():.1f} s) |",
        "",
        "The residual is the rms over the fitted readings of (fitted - measured) / each reading's standard "
        "deviation: the gyro noise estimated from the fourth differences of the fit's residuals over the "
        "free flight, and, where the logger rounded its time stamps to whole milliseconds, the rate's "
        "change over the unknown instant within that millisecond.",
        "",
        "Clipped: the share of the fitted window's samples with a gyro axis at full scale (those readings "
        "are left out of the fit, and the fit warns when one axis is at full scale on more than a quarter "
        "of the window).",
        "",
        "| seed | kind | Hz | hidden | clipped | residual / noise | rate change fitted (deg/s) | SE | true | "
        "z | z impulse | z onset | z duration | edge | CPU s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in done:
        lines.append(
            f"| {r['seed']} | {r['kind']} | {r['rate_hz']:.0f} | {','.join(r['hidden']) or 'none'} | "
            f"{100 * r['clipped_share']:.0f} % | {r['noise_ratio']:.2f} | {r['fit_rate_change_dps']:.1f} | "
            f"{r['fit_rate_change_se_dps']:.1f} | "
            f"{r['roll_rate_change_dps']:.1f} | {r['z_rate']:+.2f} | {r['z_impulse']:+.2f} | "
            f"{r['z_onset']:+.2f} | {r['z_duration']:+.2f} | {r['edge_fit']} ({r['edge']}) | "
            f"{r['cpu_s']:.1f} |"
        )
    return "\n".join(lines)


GYRO_SEEN = ("tail_contact", "foot_drag", "truck_inertia")


def diagnose_one(seed: int, folder: Path) -> dict:
    """``kickflip.diagnose(rec, trick=1)`` on the flip of ``seed``: the hidden effect the gyro can see
    (none for a null or the lever arm) and what the diagnosis named."""
    import kickflip
    from kickflip.testing.street_flip import generate_street_flip

    f = generate_street_flip(seed)
    csv, toml = f.write(folder, f"flip-{seed}")
    rec = kickflip.load_recording(csv, toml)
    truth = next((e for e in f.flip["effects"] if e in GYRO_SEEN), "none")
    t0 = time.process_time()
    try:
        d = kickflip.diagnose(rec, trick=1)
    except Exception as exc:  # a failed diagnosis is a result of the study, with its reason
        return {
            "seed": seed,
            "truth": truth,
            "named": f"error: {type(exc).__name__}: {exc}",
            "not_identifiable": "-",
            "implausible": "-",
            "cpu_s": 0.0,
        }
    named = ",".join(d.causes) or "none"
    undecided = "; ".join(" or ".join(c["effects"]) for c in d.not_identifiable) or "-"
    contact = "-"
    h = f.flip["hidden"].get("tail_contact")
    if h is not None:
        # the contact's jump, and the part of it after the model's start (the rest is in the measured
        # initial state), deg/s, nose-down positive
        iy = f.flip["board"]["inertia_kgm2"][1]
        inside = -f.pieces[0].flight.tail_pitch_impulse_after(d.base.window.start_s) / iy
        jump, over = h["pitch_rate_jump_dps"], h["jump_over_pop"]
        contact = f"{jump:.0f} ({over:.1f}x the pop) / {np.degrees(inside):.0f}"
    return {
        "seed": seed,
        "truth": truth,
        "named": named,
        "not_identifiable": undecided,
        "implausible": ",".join(d.implausible or {}) or "-",
        "cpu_s": time.process_time() - t0,
        "fits": d.n_fits,
        "contact": contact,
    }


def diagnose_report(seeds: list[int]) -> str:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in seeds:
            rows.append(diagnose_one(s, Path(tmp)))
            r = rows[-1]
            line = f"[flick-diagnose] seed {s}: hidden {r['truth']}, named {r['named']}"
            print(line, file=sys.stderr, flush=True)
    by: dict[str, list[int]] = {}
    for r in rows:
        t = by.setdefault(r["truth"], [0, 0])
        t[0] += 1
        t[1] += r["named"] == r["truth"]
    cpu = np.array([r["cpu_s"] for r in rows])
    lines = [
        f"`kickflip.diagnose(rec, trick=1)` on {len(rows)} of the same flips (seeds {seeds[0]}-{seeds[-1]}): "
        "named exactly the hidden effect the gyro can see (none for a null or the lever arm): "
        + ", ".join(f"{k} {v[1]}/{v[0]}" for k, v in sorted(by.items()))
        + f"; CPU per diagnosis median {np.median(cpu):.1f} s (max {cpu.max():.1f} s); "
        + "a hidden effect reported as not identifiable (not named): "
        + ", ".join(
            f"{k} {sum(r['truth'] == k and k in r['not_identifiable'] for r in rows)}/{v[0]}"
            for k, v in sorted(by.items())
            if k != "none"
        )
        + ".",
        "",
        "| seed | hidden (gyro) | named | not identifiable | left out as implausible | tail contact (truth): "
        "its pitch-rate jump, deg/s (against the pop's own change) / the part after the model's start |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['seed']} | {r['truth']} | {r['named']} | {r['not_identifiable']} | {r['implausible']} | "
        f"{r.get('contact', '-')} |"
        for r in rows
    ]
    return "\n".join(lines)


def run(
    quick: bool,
    right_only: bool = False,
    base_only: bool = False,
    first: int | None = None,
    count: int | None = None,
) -> str:
    """The studies; ``first``/``count`` move the seeds (each study's own first seed, `N_FULL` draws)."""
    n = count or (N_QUICK if quick else N_FULL)
    if base_only:
        return report(study(list(range(first or FIRST_SEED, (first or FIRST_SEED) + n))))
    r0 = first or RIGHT_FIRST_SEED
    right = right_report(right_study(list(range(r0, r0 + n))))
    if right_only:
        return right
    base = report(study(list(range(first or FIRST_SEED, (first or FIRST_SEED) + n))))
    return base + "\n\n### With the right effects (street flips with hidden street effects)\n\n" + right


def _flag(name: str) -> int | None:
    """The whole number after ``name`` on the command line (``--first 80100``), or None."""
    if name not in sys.argv:
        return None
    return int(sys.argv[sys.argv.index(name) + 1])


if __name__ == "__main__":
    if "--help" in sys.argv or "-h" in sys.argv:
        print(__doc__)
        sys.exit(0)
    if "--diagnose" in sys.argv:
        n = _flag("--count") or (N_QUICK if "--quick" in sys.argv else N_FULL)
        first = _flag("--first") or RIGHT_FIRST_SEED
        print(diagnose_report(list(range(first, first + n))))
    else:
        print(
            run(
                "--quick" in sys.argv,
                "--right-only" in sys.argv,
                "--base-only" in sys.argv,
                _flag("--first"),
                _flag("--count"),
            )
        )
