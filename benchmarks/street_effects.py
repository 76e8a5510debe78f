"""Street flips with hidden street effects through the street fit: is the hidden effect the one that
explains the misfit, and none on the nulls?

Flips come from ``kickflip.testing.street_flip`` (its own truth forms, no code shared with the tool),
seeds from `FIRST_SEED` on; each is written as CSV + TOML, loaded as a user would
(``kickflip.load_recording``) and its trick fitted by the street fit (``kickflip.street_fit.fit_trick``)
with the base model and with each street candidate alone.  A candidate's score is the diagnosis'
noise-aware BIC against the base fit, ``(SSR_base - SSR) / max(1, chi2) - (k - k_base) ln N`` (SSR
weighted by the fit's in-flight noise); the best is "named" when its score exceeds
`DECISIVE_SCORE`.  This is one forward round of the diagnosis' rule over the street fit, not
``kickflip diagnose --trick N`` (which the street fit does not have yet).

The lever arm acts on the accelerometer only: a flip hiding it is a null for the gyro fit.

python -m benchmarks.street_effects [--first SEED] [--n N] [--tilt0] [--misalignment]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

TITLE = "Street flips: the hidden street effect against the street fit's candidates"
FIRST_SEED = 100
N_FULL = 30
DECISIVE_SCORE = 10.0
STREET = ("tail_contact", "foot_drag", "truck_inertia")
GYRO_SEEN = set(STREET)


def run_flip(seed: int, folder: Path, candidates: tuple[str, ...], **options) -> dict:
    """One flip: its truth and the fits' statistics (a row of the study)."""
    import numpy as np

    import kickflip
    from kickflip.street_fit import fit_trick
    from kickflip.testing.street_flip import generate_street_flip

    t0 = time.perf_counter()
    f = generate_street_flip(seed, **options)
    csv, toml = f.write(folder, f"flip{seed}")
    rec = kickflip.load_recording(csv, meta=toml)
    row: dict = {"seed": seed, "effects": f.flip["effects"], "kind": f.flip["kind"], "fits": {}}
    row["rate_hz"] = f.truth["sample_rate_hz"]
    try:
        for cand in ((), *((c,) for c in candidates)):
            fit = fit_trick(rec, 1, cand)
            r = (fit.fitted_dps - fit.measured_dps) / fit.sigma_dps
            row["fits"][",".join(cand) or "base"] = {
                "ssr": float(np.sum(r**2)),
                "n": int(r.size),
                "k": len(fit.names),
                "chi2": float(fit.chi2),
                "rms_dps": float(fit.rms_dps),
                "noise_dps": float(np.sqrt(np.mean(np.asarray(fit.sigma_dps) ** 2))),
            }
    except Exception as exc:  # a failed fit is a result of the study, with its reason
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["time_s"] = time.perf_counter() - t0
    return row


def judge(row: dict) -> dict:
    """The named effect of a row (or "none") and the hidden effect the gyro can see."""
    fits = row["fits"]
    base = fits["base"]
    truth = next((e for e in row["effects"] if e in GYRO_SEEN), "none")
    scores = {
        c: (base["ssr"] - f["ssr"]) / max(1.0, f["chi2"]) - (f["k"] - base["k"]) * math.log(base["n"])
        for c, f in fits.items()
        if c != "base"
    }
    best = max(scores, key=scores.get)
    named = best if scores[best] > DECISIVE_SCORE else "none"
    return {
        "truth": truth,
        "named": named,
        "scores": scores,
        "base_x_noise": base["rms_dps"] / base["noise_dps"],
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| seed | kind | rate (Hz) | hidden | base rms / noise | with the hidden effect | named | score |",
        "|---|---|---|---|---|---|---|---|",
    ]
    right = {}
    for r in rows:
        if "error" in r or "base" not in r["fits"]:
            hidden = ",".join(r["effects"]) or "none"
            lines.append(f"| {r['seed']} | {r['kind']} | | {hidden} | {r.get('error')} | | | |")
            continue
        j = judge(r)
        with_truth = r["fits"].get(j["truth"], r["fits"]["base"])
        lines.append(
            f"| {r['seed']} | {r['kind']} | {r['rate_hz']:.0f} | {','.join(r['effects']) or 'none'} | "
            f"{j['base_x_noise']:.1f} | {with_truth['rms_dps'] / with_truth['noise_dps']:.1f} | "
            f"{j['named']} | "
            f"{j['scores'].get(j['named'], float('nan')):.0f} |"
        )
        t = right.setdefault(j["truth"], [0, 0])
        t[0] += 1
        t[1] += j["named"] == j["truth"]
    lines.append("")
    lines.append(
        "Named right: "
        + ", ".join(f"{k} {v[1]}/{v[0]}" for k, v in sorted(right.items()))
        + " (none: nulls named none)"
    )
    return "\n".join(lines)


def run(quick: bool, first: int = FIRST_SEED, n: int | None = None, **options) -> str:
    candidates = STREET + (("gyro_misalignment",) if options.pop("misalignment", False) else ())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(first, first + (n or (3 if quick else N_FULL))):
            rows.append(run_flip(seed, Path(tmp), candidates, **options))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return table(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.street_effects", description=__doc__)
    ap.add_argument("--first", type=int, default=FIRST_SEED)
    ap.add_argument("--n", type=int, default=N_FULL)
    ap.add_argument("--tilt0", action="store_true", help="the sensor mounted without a tilt (a control)")
    ap.add_argument("--misalignment", action="store_true", help="gyro_misalignment among the candidates")
    args = ap.parse_args(argv)
    options = {"tilt_deg": (0.0, 0.0, 0.0)} if args.tilt0 else {}
    print(run(False, args.first, args.n, misalignment=args.misalignment, **options))
    return 0


if __name__ == "__main__":
    sys.exit(main())
