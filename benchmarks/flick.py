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


def run(quick: bool) -> str:
    n = N_QUICK if quick else N_FULL
    return report(study(list(range(FIRST_SEED, FIRST_SEED + n))))


if __name__ == "__main__":
    print(run("--quick" in sys.argv))
