"""Ringing rebounds: hidden ringing decks, the fraction named ``rebound`` exactly, its fitted form.

Fresh seeded cases of `kickflip.testing.hidden_effects.draw_case` with
``variant="ringing_rebound"``: the rebound of the truth is a ringing deck
(`RINGING_FREQ_HZ`, `RINGING_CYCLES` cycles per decay time, a stretched
exponential damping law and a random phase at the flick end: not the tool's
exponential envelope), its size 3-10x the noise in its own signature, with
flicks, points, pulse shapes, sample rates and noise drawn at random.  Each is
diagnosed against every candidate; a case is right when the causes are
exactly ``rebound`` (no other cause, no not-identifiable pair).  The fitted
form and frequency of the rebound are compared with the truth's.
"""

from __future__ import annotations

import sys
import time

import numpy as np

TITLE = "Ringing rebounds: named rebound, and their fitted form"

#: first seed of the study's cases (disjoint from the tests' and the diagnosis study's)
SEED0 = 300_000


def run_case(seed: int) -> dict:
    import os
    import resource

    from kickflip.planner.diagnosis import diagnose
    from kickflip.testing.hidden_effects import draw_case

    def cpu_s(who: int) -> float:
        u = resource.getrusage(who)
        return u.ru_utime + u.ru_stime

    case = draw_case(seed, ("rebound",), variant="ringing_rebound")
    load0 = os.getloadavg()[0]
    t0, c0, k0 = time.perf_counter(), cpu_s(resource.RUSAGE_SELF), cpu_s(resource.RUSAGE_CHILDREN)
    d = diagnose(case.recording, case.experiment, "rigid")
    dt = time.perf_counter() - t0
    # CPU of this process and of the worker processes the diagnosis started and waited for
    cpu = cpu_s(resource.RUSAGE_SELF) - c0 + cpu_s(resource.RUSAGE_CHILDREN) - k0
    tr = case.truth
    freq = d.extended_params.get("rebound.freq_hz", float("nan"))
    return {
        "seed": seed,
        "found": list(d.causes),
        "confounded": [list(c.effects) for c in d.not_identifiable],
        "right": tuple(d.causes) == ("rebound",) and not d.not_identifiable,
        "form": d.forms.get("rebound", ""),
        "size_x_noise": case.signature_x_noise["rebound"],
        "true_freq_hz": tr.rebound_freq_hz,
        "true_decay_s": tr.rebound_decay_s,
        "true_power": tr.rebound_damping_power,
        "fitted_freq_hz": freq,
        "extended_chi2": d.extended_chi2,
        "fs_hz": case.fs_hz,
        "time_s": dt,
        "cpu_s": cpu,
        # the machine's 1-minute load average before and after the diagnosis (the wall time's context)
        "load": (load0, os.getloadavg()[0]),
    }


def collect(n: int) -> list[dict]:
    rows = []
    for i in range(n):
        r = run_case(SEED0 + i)
        rows.append(r)
        print(
            f"[ringing] {i + 1}/{n} seed {r['seed']}: {r['true_freq_hz']:.1f} Hz {r['size_x_noise']:.1f}x -> "
            f"{', '.join(r['found']) or 'none'} ({r['form']}) {'ok' if r['right'] else 'WRONG'} "
            f"{r['time_s']:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    return rows


def summarize(rows: list[dict]) -> str:
    """The markdown body (rows of several runs: one per seed, in seed order)."""
    rows = sorted({r["seed"]: r for r in rows}.values(), key=lambda r: r["seed"])
    n = len(rows)
    right = sum(r["right"] for r in rows)
    ringing = [r for r in rows if r["right"] and r["form"].startswith("ringing")]
    err = np.array([abs(r["fitted_freq_hz"] - r["true_freq_hz"]) / r["true_freq_hz"] for r in ringing])
    times = np.array([r["time_s"] for r in rows])
    chi2 = np.array([r["extended_chi2"] for r in rows])
    lines = [
        f"{n} fresh ringing-rebound cases (seeds {rows[0]['seed']}-{rows[-1]['seed']}; truth: "
        "`draw_case(seed, ('rebound',), variant='ringing_rebound')`).",
        "",
        "| measure | value |",
        "|---|---|",
        f"| named exactly `rebound` | {right}/{n} ({100 * right / n:.0f} %) |",
        f"| ... in its ringing form | {len(ringing)}/{right} |",
        (
            f"| fitted frequency, relative error median / max (ringing form) | "
            f"{100 * np.median(err):.2f} % / "
            f"{100 * np.max(err):.2f} % |"
            if len(err)
            else "| fitted frequency | no ringing form fitted |"
        ),
        f"| extended reduced chi-square, median / max | {np.median(chi2):.2f} / {np.max(chi2):.2f} |",
        f"| time per recording, median / max | {np.median(times):.1f} s / {times.max():.1f} s |",
    ]
    cpu = np.array([r["cpu_s"] for r in rows if "cpu_s" in r])
    if cpu.size:
        load = np.array([x for r in rows if "load" in r for x in r["load"]])
        lines.append(
            f"| CPU time per recording (this process and its worker processes), median / max ({cpu.size} "
            f"cases) | {np.median(cpu):.1f} s / {cpu.max():.1f} s |"
        )
        lines.append(
            f"| 1-minute load average at the cases' starts and ends, median (range) | {np.median(load):.1f} "
            f"({load.min():.1f}-{load.max():.1f}) |"
        )
    lines += [
        "",
        "| seed | truth f (Hz), decay (ms), power | size | named | form | right |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['seed']} | {r['true_freq_hz']:.1f}, {1e3 * r['true_decay_s']:.0f}, "
            f"{r['true_power']:.2f} | "
            f"{r['size_x_noise']:.1f}x | {', '.join(r['found']) or 'none'} | {r['form']} | "
            f"{'yes' if r['right'] else 'NO'} |"
        )
    return "\n".join(lines)


def run(quick: bool) -> str:
    return summarize(collect(8 if quick else 40))


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description="the ringing-rebound study alone")
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--start", type=int, default=0, help="first case (seed offset from SEED0)")
    ap.add_argument("--jsonl", default=None, help="append each row here")
    ap.add_argument("--summarize", default=None, help="only summarise the rows of this JSON-lines file")
    a = ap.parse_args()
    if a.summarize:
        with open(a.summarize, encoding="utf-8") as fh:
            print(summarize([json.loads(line) for line in fh if line.strip()]))
    else:
        rows = []
        for i in range(a.start, a.start + a.n):
            r = run_case(SEED0 + i)
            rows.append(r)
            if a.jsonl:
                with open(a.jsonl, "a", encoding="utf-8") as fh:
                    fh.write(json.dumps(r) + "\n")
            print(f"[ringing] {r['seed']}: {r['found']} {r['form']} {r['time_s']:.1f} s", file=sys.stderr)
        print(summarize(rows))
