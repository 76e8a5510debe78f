"""``kickflip plan --from REC --trick N`` on generated street tricks: wall time of the command and the
plan's landing in an independent integrator.

Each draw is a generated session (``kickflip.testing.street``: its own truth model, no code shared with
the tool) with two kickflips or two heelflips of one rider, 100-400 Hz, no force sensor, the IMU
off-centre and misoriented; seeds from `FIRST_SEED` on (the tests use seeds below 1000).  Every
trick goes through the command as a user runs it (a fresh process running ``kickflip plan --from CSV
--meta TOML --trick N --json J``), with ``--no-scatter`` (the one trick: its street
fit and its plan) and, for the session's first trick, with the rider's scatter (both tricks fitted,
the Monte Carlo of 2000 draws).  The first command of the study runs on an empty compile cache (cold:
every CasADi function of the path compiled, and Python's bytecode written), the rest on the warm caches.

Scored: the wall time of each command, the steps' times from its JSON (fit, plan, scatter), and the
plan re-simulated by ``kickflip.testing.street_plan_resim`` (DOP853) against its target roll.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TITLE = "Street plans: kickflip plan --from on generated street tricks (time, re-simulated landing)"
FIRST_SEED = 80_000
N_FULL = 5
N_QUICK = 2
RATES_HZ = (100.0, 200.0, 250.0, 400.0)
CLI = [
    sys.executable,
    "-c",
    "import sys; from kickflip.planner.cli import main; sys.exit(main(sys.argv[1:]))",
]


def _run(args: list[str], env: dict) -> tuple[float, float, int, str]:
    """Wall and CPU time (user + system of the child) of one command, its exit code and stderr."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(CLI + args, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, p.returncode, p.stderr


def session_of(seed: int, folder: Path):
    from kickflip.testing.street import generate_session

    rng = np.random.default_rng(seed)
    kind = ("kickflip", "heelflip")[seed % 2]
    rate = float(RATES_HZ[int(rng.integers(len(RATES_HZ)))])
    stance = ("regular", "goofy")[int(rng.integers(2))]
    s = generate_session(seed, duration_s=16.0, n_tricks=2, kinds=kind, stance=stance, rate_hz=rate)
    csv, toml = s.write(folder, f"s{seed}")
    return s, csv, toml, kind, rate, stance


def study(seeds: list[int], progress: bool = True) -> list[dict]:
    from kickflip.testing.street_plan_resim import street_plan_errors

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = {**os.environ, "KICKFLIP_CACHE_DIR": str(folder / "cache")}  # cold for the first command
        # Python's bytecode cache as a user's Python keeps it (an environment that turns it off would
        # compile every module of the tool in every command): in the study's folder
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(folder / "pycache")
        for seed in seeds:
            _, csv, toml, kind, rate, stance = session_of(seed, folder)
            for n in (1, 2):
                for scatter in (False, True) if n == 1 else (False,):
                    out = folder / f"p{seed}-{n}-{int(scatter)}.json"
                    args = [
                        "plan",
                        "--from",
                        str(csv),
                        "--meta",
                        str(toml),
                        "--trick",
                        str(n),
                        "--json",
                        str(out),
                    ]
                    if not scatter:
                        args.append("--no-scatter")
                    cold = not (folder / "cache").exists()
                    load = os.getloadavg()[0]
                    wall, cpu, rc, err = _run(args, env)
                    row = {"seed": seed, "trick": n, "kind": kind, "rate_hz": rate, "stance": stance}
                    row.update(scatter=scatter, cold=cold, wall_s=wall, cpu_s=cpu, rc=rc, load=load)
                    if rc != 0:
                        row["error"] = err.strip().splitlines()[-1] if err.strip() else f"exit {rc}"
                    else:
                        data = json.loads(out.read_text())
                        e = street_plan_errors(data)
                        sc = data["scatter"]
                        row.update(
                            planned=data["kind"],
                            detected=data["detected_kind"],
                            times=data["times_s"],
                            roll_error_deg=e["roll_error_deg"],
                            report_roll_deg=e["plan_report_roll_deg"],
                            peak_deg=data["max_abs_pitch_deg"],
                            rider_peak_deg=data["inferred"]["max_abs_pitch_deg"],
                            rider_roll_error_deg=data["inferred"]["roll_deg"] - data["target_roll_deg"],
                            sentence=data["change"]["sentence"],
                            landed=None if sc is None else sc["plan"]["landed_share"],
                            rider_landed=None if sc is None else sc["rider"]["landed_share"],
                            scatter_tricks=data["scatter_tricks"],
                        )
                    rows.append(row)
                    if progress:
                        what = row.get("error") or (
                            f"re-simulated roll error {row['roll_error_deg']:+.4f} deg, peak |pitch| "
                            f"{row['peak_deg']:.1f} deg (rider {row['rider_peak_deg']:.1f})"
                        )
                        print(
                            f"[plan_from] seed {seed} trick {n} {kind} {rate:.0f} Hz"
                            f"{' scatter' if scatter else ''}{' (cold)' if cold else ''}: "
                            f"{wall:.1f} s wall, {cpu:.1f} s CPU (load {load:.1f}); {what}",
                            file=sys.stderr,
                            flush=True,
                        )
    return rows


def _load() -> str:
    try:
        return ", ".join(f"{v:.1f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover
        return "unknown"


def report(rows: list[dict]) -> str:
    ok = [r for r in rows if r["rc"] == 0]
    bad = [r for r in rows if r["rc"] != 0]
    one = [r for r in ok if not r["scatter"] and not r["cold"]]
    sc = [r for r in ok if r["scatter"] and not r["cold"]]
    cold = [r for r in rows if r["cold"]]
    if not ok:
        return "No plan was made: " + "; ".join(r.get("error", "") for r in bad)
    err = np.array([abs(r["roll_error_deg"]) for r in ok])

    def med(rs, f, unit=" s"):
        v = np.array([f(r) for r in rs])
        return f"{np.median(v):.1f}{unit} ({v.min():.1f}-{v.max():.1f})" if len(v) else "-"

    lines = [
        f"{len({r['seed'] for r in rows})} generated sessions (seeds {rows[0]['seed']}-"
        f"{rows[-1]['seed']}, two kickflips or two heelflips of one rider each, 100-400 Hz, no force "
        "sensor, the IMU off-centre and "
        f"misoriented), {len({(r['seed'], r['trick']) for r in rows})} tricks, base model; "
        f"{len(ok)} of {len(rows)} commands planned"
        + (
            " (" + "; ".join(f"{r['seed']} trick {r['trick']}: {r['error']}" for r in bad) + ")"
            if bad
            else ""
        )
        + ".",
        "",
        "| measure | result |",
        "|---|---|",
        f"| re-simulated roll at the landing (DOP853) minus the target, max abs over {len(err)} plans | "
        f"{err.max():.2g} deg |",
        f"| within +-2 deg | {int(np.sum(err <= 2.0))}/{len(err)} |",
        "| wall time, `plan --from ... --trick N --no-scatter` (one trick: window, street fit, plan; warm "
        f"cache), median (range) over {len(one)} | {med(one, lambda r: r['wall_s'])} |",
        f"| CPU time of that command (user + system) | {med(one, lambda r: r['cpu_s'])} |",
        f"| of those within 5 s wall | {sum(r['wall_s'] <= 5.0 for r in one)}/{len(one)} |",
        "| load average (1 min) when those commands started, median (range) | "
        f"{med(one, lambda r: r['load'], '')} |",
        f"| of which the street fit (in the command) | {med(one, lambda r: r['times']['fit'])} |",
        f"| of which the plan (NLP: two starts) | {med(one, lambda r: r['times']['plan'])} |",
        f"| wall time with the rider's scatter (both tricks fitted, 2000 draws), over {len(sc)} | "
        f"{med(sc, lambda r: r['wall_s'])} |",
        f"| CPU time of that command | {med(sc, lambda r: r['cpu_s'])} |",
        f"| of which the scatter (the other trick's fit and the Monte Carlo) | "
        f"{med(sc, lambda r: r['times']['scatter'])} |",
        "| the first command, empty compile cache (cold) | "
        + (", ".join(f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU" for r in cold) or "-")
        + " |",
        "| peak pitch of the plan over the rider's flick (both in the model from the trick's start), "
        "median | "
        f"{np.median([r['peak_deg'] / r['rider_peak_deg'] for r in ok]):.2f} |",
        "",
        "| seed | trick | kind (stance) | Hz | scatter | wall (s) | CPU (s) | fit / plan / scatter (s) | "
        "roll err (deg) | peak pitch plan / rider (deg) | lands: plan / rider | change |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["rc"] != 0:
            lines.append(
                f"| {r['seed']} | {r['trick']} | {r['kind']} ({r['stance']}) | {r['rate_hz']:.0f} | "
                f"{'yes' if r['scatter'] else 'no'} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | - | - | - | - | "
                f"{r['error']} |"
            )
            continue
        t = r["times"]
        lands = "-" if r["landed"] is None else f"{100 * r['landed']:.0f} % / {100 * r['rider_landed']:.0f} %"
        lines.append(
            f"| {r['seed']} | {r['trick']} | {r['kind']} ({r['stance']}) | {r['rate_hz']:.0f} | "
            f"{'yes' if r['scatter'] else 'no'} | {r['wall_s']:.1f}{' (cold)' if r['cold'] else ''} | "
            f"{r['cpu_s']:.1f} | "
            f"{t['fit']:.1f} / {t['plan']:.1f} / {t['scatter']:.1f} | {r['roll_error_deg']:+.1e} | "
            f"{r['peak_deg']:.1f} / {r['rider_peak_deg']:.1f} | {lands} | {r['sentence']} |"
        )
    lines += ["", f"Load average at the end (1, 5, 15 min): {_load()} on 2 cores."]
    return "\n".join(lines)


def run(quick: bool) -> str:
    n = N_QUICK if quick else N_FULL
    return report(study(list(range(FIRST_SEED, FIRST_SEED + n))))


if __name__ == "__main__":
    if "--help" in sys.argv or "-h" in sys.argv:
        print(__doc__)
        sys.exit(0)
    print(run("--quick" in sys.argv))
