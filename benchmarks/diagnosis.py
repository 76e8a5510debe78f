"""Diagnosis study: hidden-effect cases, confusion matrix, null false-alarm rate, time per recording.

Fresh seeded cases from `kickflip.testing.hidden_effects` (seeds disjoint from the
tests'): null recordings, one hidden effect (each effect equally often) and
pairs, each diagnosed by `planner.diagnosis.diagnose` against all candidates.
A case is right when the causes named are exactly the hidden set (no
`not_identifiable` entry, no false cause).  The confusion matrix counts, for
each hidden effect (rows, "none" for nulls), which effects were named
(columns, "none" when nothing was).

Confounded cases (`CONFOUNDED`): a recording that ends `SHORT_FLIGHT_S` after
the flick (the logger stopped, the board was caught), with an effect whose
signature another candidate reproduces over so short a flight: toe friction
(a yaw torque during the flick, proportional to the force) against a gyro
misalignment (the roll rate, which follows the same impulse, leaking into the
yaw axis), and a roll-only air drag against a slowly decaying rebound torque
(both a near-constant roll deceleration after the flick).  The two fitted
signatures are checked to be collinear (cosine, weighted by the noise); the
case is right when the tool reports the pair not identifiable (the hidden
effect in it, a separating measurement named) and names no cause outside it.

Time per recording is the whole candidate search (session build, base fit,
every candidate, extended fit) with the tool's own parallelism (2 worker
processes for the candidate fits of a round on 2 cores), cases one after
another; the lab flips are timed the same way.
"""

from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np

TITLE = "Diagnosis: hidden effects found (confusion matrix) and time per recording"

#: first seed of the benchmark's cases (the tests use seeds below 1000)
SEED0 = 100_000


#: the recording of a confounded case ends this long after the flick, s (at 50 ms the data begin to
#: separate toe friction from a misalignment: score differences of 10-13 on a common scale)
SHORT_FLIGHT_S = 0.03
#: confounded kinds: variant -> (hidden effect, the candidate that mimics it, `draw_case` variant,
#: size range x noise).  The generator sizes an effect over the whole flight: friction acts during
#: the flick, which the cut keeps (3-5x); the drag acts over the flight, which the cut removes, so
#: it is drawn in the upper part of the 3-10x range (5-10x) to stay detectable in 30 ms
CONFOUNDED: dict[str, tuple[str, str, str | None, tuple[float, float]]] = {
    "short_friction": ("toe_friction", "gyro_misalignment", None, (3.0, 5.0)),
    "short_roll_drag": ("air_drag", "rebound", "roll_drag", (5.0, 10.0)),
}


def plan_cases(quick: bool) -> list[tuple[int, tuple[str, ...], str | None]]:
    """(seed, hidden effects, variant) of the study: nulls, every effect alone, pairs, and the
    confounded cases (`CONFOUNDED`)."""
    from kickflip.testing.hidden_effects import HIDEABLE

    rng = np.random.default_rng(SEED0)
    if quick:
        plan = [
            ((), None),
            (("toe_friction",), None),
            (("gyro_misalignment",), None),
            (("toe_friction",), "short_friction"),
        ]
    else:
        plan = [((), None)] * 20
        for e in HIDEABLE:
            plan += [((e,), None)] * 9
        for _ in range(12):
            a, b = rng.choice(len(HIDEABLE), 2, replace=False)
            plan.append((tuple(sorted((HIDEABLE[a], HIDEABLE[b]))), None))
        # four slots of the interleaved plan (the seeds of every other case stay those of earlier
        # runs), then eight more confounded cases after it
        plan += [(("toe_friction",), "short_friction"), (("air_drag",), "short_roll_drag")] * 2
        order = rng.permutation(len(plan))
        plan = [plan[i] for i in order]
        plan += [(("toe_friction",), "short_friction"), (("air_drag",), "short_roll_drag")] * 4
    return [(SEED0 + 1 + i, e, v) for i, (e, v) in enumerate(plan)]


def is_right(hidden: tuple[str, ...], variant: str | None, found: tuple[str, ...], confounded: list) -> bool:
    """Exact set of causes; for a confounded case: a reported not-identifiable pair holding the
    hidden effect, and no cause named outside that pair."""
    if variant in CONFOUNDED:
        pairs = [set(c) for c in confounded if set(hidden) <= set(c)]
        return bool(pairs) and set(found) <= pairs[0]
    return set(found) == set(hidden) and not confounded


def truncated(rec, t_end_s: float):
    """The recording up to ``t_end_s`` (it ends in flight: no landing)."""
    from dataclasses import replace

    k = int(np.searchsorted(rec.time_s, t_end_s))
    cut = {f: getattr(rec, f)[:k] for f in ("time_s", "acc_g", "gyro_dps", "gyro_saturated", "acc_saturated")}
    cut["force_N"] = None if rec.force_N is None else rec.force_N[:k]
    return replace(rec, **cut)


#: a confounded case is kept when the two fitted signatures are at least this collinear; otherwise the
#: recording does separate them (it is not a confounded case) and another is drawn
COLLINEAR_COSINE = 0.95
#: ... and when the hidden effect's fitted signature in the short recording is at least this (RMS in
#: units of the noise; the generator sizes it over the whole flight, which the cut shortens: a roll
#: drag can drop below what any fit detects)
MIN_SIGNATURE_X_NOISE = 0.5
#: seed offset of the redraws of a confounded case
REDRAW_SEED_STEP = 10_000


def draw(seed: int, effects: tuple[str, ...], variant: str | None = None):
    """``(case, recording, cosine)`` of a planned case.  A confounded one ends `SHORT_FLIGHT_S` after
    the flick and is redrawn (seed + k `REDRAW_SEED_STEP`, up to 5 draws) until the two effects'
    fitted signatures have a cosine of at least `COLLINEAR_COSINE` and the hidden one a size of at
    least `MIN_SIGNATURE_X_NOISE` (``cosine`` None for the other cases)."""
    from kickflip.testing.hidden_effects import draw_case

    if variant in CONFOUNDED:
        hidden, mimic, base_variant, sizes = CONFOUNDED[variant]
        for k in range(5):
            case = draw_case(seed + k * REDRAW_SEED_STEP, (hidden,), variant=base_variant, size_x_noise=sizes)
            f = case.flick
            rec = truncated(case.recording, f.start_s + f.duration_s + SHORT_FLIGHT_S)
            cosine, size = signature_cosine(rec, case.experiment, hidden, mimic)
            if cosine >= COLLINEAR_COSINE and size >= MIN_SIGNATURE_X_NOISE:
                break
        return case, rec, cosine
    case = draw_case(seed, effects, variant=variant)
    return case, case.recording, None


def signature_cosine(rec, exp, a: str, b: str) -> tuple[float, float]:
    """``(cosine, size)``: the cosine between the fitted signatures of effects ``a`` and ``b`` (each
    fitted alone, change of the fitted rates from the base fit, weighted by the noise; 1 = the
    recording cannot tell them apart) and the RMS of ``a``'s signature in units of the noise."""
    from kickflip.planner.diagnosis.search import CANDIDATE_MAX_ITER
    from kickflip.planner.fit import FitSession

    s = FitSession(rec, exp, "rigid", ipopt={"max_iter": CANDIDATE_MAX_ITER})
    base = s.base(strict=False)
    sig = np.degrees(s.data.sigma_rps)
    va, vb = (((s.fit((e,), strict=False).fitted_dps - base.fitted_dps) / sig).ravel() for e in (a, b))
    den = float(np.linalg.norm(va) * np.linalg.norm(vb))
    return (float(va @ vb / den) if den > 0 else float("nan")), float(np.sqrt(np.mean(va**2)))


def run_case(seed: int, effects: tuple[str, ...], variant: str | None = None) -> dict:
    from kickflip.planner.diagnosis import diagnose

    case, rec, cosine = draw(seed, effects, variant)
    t0 = time.perf_counter()
    collect = []
    try:
        d = diagnose(rec, case.experiment, "rigid")
        found = tuple(d.causes)
        confounded = [tuple(c.effects) for c in d.not_identifiable]
        collect = [c.collect for c in d.not_identifiable]
        err = ""
        n_fits = d.n_fits
    except Exception as exc:  # a failure is a wrong answer, reported
        found, confounded, err, n_fits = ("<failed>",), [], f"{type(exc).__name__}: {exc}", 0
    dt = time.perf_counter() - t0
    return {
        "seed": seed,
        "hidden": tuple(sorted(effects)),
        "variant": variant,
        "found": found,
        "confounded": confounded,
        # a not-identifiable report must name the measurement that separates the pair
        "right": is_right(tuple(sorted(effects)), variant, found, confounded) and not err and all(collect),
        "time_s": dt,
        "n_fits": n_fits,
        "error": err,
        "sizes": dict(case.signature_x_noise),
        "collect": collect,
        "cosine": cosine,
        "draw_seed": case.seed,
    }


def confusion_table(rows: list[dict]) -> str:
    """Rows: the hidden effect of null and single-effect cases; columns: what was named."""
    from kickflip.testing.hidden_effects import HIDEABLE

    cols = ["none", *HIDEABLE, "not identifiable", "failed"]
    counts: dict[str, Counter] = {}
    n_cases: Counter = Counter()
    for r in rows:
        if len(r["hidden"]) > 1 or r.get("variant"):
            continue
        h = r["hidden"][0] if r["hidden"] else "none"
        n_cases[h] += 1
        c = counts.setdefault(h, Counter())
        named = [f for f in r["found"] if f != "<failed>"]
        if r["error"]:
            c["failed"] += 1
        elif not named and not r["confounded"]:
            c["none"] += 1
        for f in named:
            c[f] += 1
        if r["confounded"]:
            c["not identifiable"] += 1
    short = {e: e.replace("gyro_", "g_").replace("_", " ") for e in cols}
    lines = ["| hidden \\ named | cases | " + " | ".join(short[c] for c in cols) + " |"]
    lines.append("|---|---|" + "---|" * len(cols))
    for h in ["none", *HIDEABLE]:
        if h in counts:
            lines.append(
                f"| {h} | {n_cases[h]} | " + " | ".join(str(counts[h].get(c, 0) or "") for c in cols) + " |"
            )
    return "\n".join(lines)


def pair_table(rows: list[dict]) -> str:
    """Pairs: hidden -> named (and not-identifiable reports)."""
    lines = ["| seed | hidden | named | not identifiable | right |", "|---|---|---|---|---|"]
    for r in rows:
        if len(r["hidden"]) < 2 or r.get("variant"):
            continue
        conf = "; ".join(" / ".join(c) for c in r["confounded"])
        lines.append(
            f"| {r['seed']} | {' + '.join(r['hidden'])} | {', '.join(r['found']) or 'none'} | {conf} | "
            f"{'yes' if r['right'] else 'NO'} |"
        )
    return "\n".join(lines)


def confounded_table(rows: list[dict]) -> str:
    """Confounded cases: the hidden effect, its mimic, how collinear their fitted signatures are,
    what the tool said and the measurement it asked for."""
    lines = [
        "| seed (drawn) | hidden (size) | mimic | signature cosine | named | not identifiable | collect "
        "| right |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("variant") not in CONFOUNDED:
            continue
        hidden, mimic = CONFOUNDED[r["variant"]][:2]
        conf = "; ".join(" / ".join(c) for c in r["confounded"])
        size = r["sizes"].get(hidden, float("nan"))
        cos = r.get("cosine")
        collect = "; ".join(r.get("collect") or [])
        lines.append(
            f"| {r['seed']} ({r.get('draw_seed', r['seed'])}) | {hidden} ({size:.1f}x) | {mimic} | "
            f"{'' if cos is None else f'{cos:.4f}'} | {', '.join(r['found']) or 'none'} | {conf} | "
            f"{collect} | {'yes' if r['right'] else 'NO'} |"
        )
    return "\n".join(lines)


def lab_times() -> list[dict]:
    """`diagnose` on every lab flip (rigid baseline, default workers): causes, gain, time."""
    from kickflip.planner.diagnosis import diagnose
    from kickflip.sensing.data import lab_names, load_lab

    out = []
    for name in lab_names():
        rec, exp = load_lab(name)
        t0 = time.perf_counter()
        d = diagnose(rec, exp, "rigid")
        dt = time.perf_counter() - t0
        out.append(
            {
                "name": name,
                "causes": tuple(d.causes),
                "confounded": [tuple(c.effects) for c in d.not_identifiable],
                "gain": d.gain,
                "rms": (d.baseline_rms_dps, d.extended_rms_dps),
                "n_fits": d.n_fits,
                "time_s": dt,
            }
        )
        print(
            f"[diagnosis] lab {name}: {', '.join(d.causes) or 'none'} {dt:.1f} s", file=sys.stderr, flush=True
        )
    return out


def run(quick: bool) -> str:
    rows = collect(plan_cases(quick))
    return summarize(rows, lab_times())


def collect(cases, jsonl: str | None = None) -> list[dict]:
    """Diagnose every case (progress on stderr; each row appended to ``jsonl`` if given)."""
    import json

    rows = []
    for i, (seed, effects, variant) in enumerate(cases):
        r = run_case(seed, effects, variant)
        rows.append(r)
        if jsonl:
            with open(jsonl, "a", encoding="utf-8") as f:
                f.write(json.dumps(r) + "\n")
        conf = f" (not identifiable {r['confounded']})" if r["confounded"] else ""
        print(
            f"[diagnosis] {i + 1}/{len(cases)} seed {seed}: hidden {','.join(r['hidden']) or 'none'}"
            f"{' [' + variant + ']' if variant else ''} -> {','.join(r['found']) or 'none'}{conf}"
            f" {'ok' if r['right'] else 'WRONG'} {r['time_s']:.1f} s {r['error']}",
            file=sys.stderr,
            flush=True,
        )
    return rows


def summarize(rows: list[dict], lab: list[dict] | None = None) -> str:
    """The markdown body: rates, times, confusion matrix, confounded cases, lab flips, wrong cases.
    Rows with a ``name`` (from `lab_times`) are lab flips."""
    lab = list(lab or []) + [r for r in rows if "name" in r]
    rows = [r for r in rows if "seed" in r]
    seeds = [r["seed"] for r in rows]
    n = len(rows)
    right = sum(r["right"] for r in rows)
    nulls = [r for r in rows if not r["hidden"]]
    null_ok = sum(r["right"] for r in nulls)
    singles = [r for r in rows if len(r["hidden"]) == 1 and not r.get("variant")]
    conf_rows = [r for r in rows if r.get("variant") in CONFOUNDED]
    regular = [r for r in rows if not r.get("variant")]
    pairs = [r for r in rows if len(r["hidden"]) == 2]
    times = np.array([r["time_s"] for r in rows])
    reg_times = np.array([r["time_s"] for r in regular]) if regular else times
    fits = np.array([r["n_fits"] for r in rows])
    wrong = [r for r in rows if not r["right"]]
    cos = [r["cosine"] for r in conf_rows if r.get("cosine") is not None]
    reg_right = sum(r["right"] for r in regular)
    body = [
        f"{n} fresh hidden-effect cases (seeds {min(seeds)}-{max(seeds)}; sizes 3-10x the per-sample noise "
        "in each effect's own signature (confounded cases: `CONFOUNDED`);",
        "effect shapes of the independent SciPy truth, not the fitted model's).",
        "",
        "| measure | value |",
        "|---|---|",
        f"| exact set of causes, all cases | {right}/{n} ({100 * right / n:.0f} %) |",
        f"| exact set of causes, nulls + singles + pairs | {reg_right}/{len(regular)} "
        f"({100 * reg_right / max(len(regular), 1):.0f} %) |",
        f"| null recordings with no cause | {null_ok}/{len(nulls)} |",
        f"| single hidden effect found exactly | {sum(r['right'] for r in singles)}/{len(singles)} |",
        f"| pairs found exactly | {sum(r['right'] for r in pairs)}/{len(pairs)} |",
        f"| confounded cases reported not identifiable with a separating measurement, no false cause | "
        f"{sum(r['right'] for r in conf_rows)}/{len(conf_rows)}"
        + (f" (signature cosine {min(cos):.4f}-{max(cos):.4f})" if cos else "")
        + " |",
        f"| time per recording, median / max (cases one after another, 2 worker processes) | "
        f"{np.median(times):.1f} s / {times.max():.1f} s |",
        f"| ... nulls + singles + pairs only | {np.median(reg_times):.1f} s / {reg_times.max():.1f} s |",
        f"| fits per recording, median / max | {np.median(fits):.0f} / {fits.max():.0f} |",
    ]
    if lab:
        lt = np.array([r["time_s"] for r in lab])
        body.append(
            f"| lab flips, time per recording, median / max | {np.median(lt):.1f} s / {lt.max():.1f} s |"
        )
    body += [
        "",
        "Confusion matrix of the null and single-effect cases (rows: hidden; columns: named):",
        "",
        confusion_table(rows),
        "",
        "Pairs:",
        "",
        pair_table(rows),
    ]
    if conf_rows:
        body += [
            "",
            f"Confounded cases: the recording ends {1e3 * SHORT_FLIGHT_S:.0f} ms after the flick; the mimic "
            "is the candidate that reproduces the hidden effect's signature over so short a flight "
            f"(cosine of the two fitted signatures, noise-weighted; a draw below {COLLINEAR_COSINE} is not "
            f"confounded, and one whose effect leaves less than {MIN_SIGNATURE_X_NOISE}x the noise in the "
            "short recording is not detectable: both are drawn again, seed + 10000):",
            "",
            confounded_table(rows),
        ]
    if lab:
        body += [
            "",
            "Lab flips (`kickflip diagnose sensing/data/lab/NAME.csv`, rigid baseline, same timing):",
            "",
            "| recording | causes | not identifiable | rms base -> extended (deg/s) | gain | fits | time |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in lab:
            conf = "; ".join(" / ".join(c) for c in r["confounded"])
            body.append(
                f"| {r['name']} | {', '.join(r['causes']) or 'none'} | {conf} | {r['rms'][0]:.3f} -> "
                f"{r['rms'][1]:.3f} | {100 * r['gain']:.1f} % | {r['n_fits']} | {r['time_s']:.1f} s |"
            )
    if wrong:
        body += ["", "Wrong cases:", ""]
        for r in wrong:
            body.append(
                f"- seed {r['seed']}: hidden {', '.join(r['hidden']) or 'none'}"
                + (f" [{r['variant']}]" if r.get("variant") else "")
                + f" ({', '.join(f'{k} {v:.1f}x' for k, v in r['sizes'].items())}) -> named "
                f"{', '.join(r['found']) or 'none'}"
                + (f"; not identifiable {r['confounded']}" if r["confounded"] else "")
                + (f"; {r['error']}" if r["error"] else "")
            )
    return "\n".join(body)


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description="the diagnosis study alone, rows appended to a JSON-lines file")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jsonl", default=None, help="append each case's row here (partial runs stay usable)")
    ap.add_argument("--summarize", default=None, help="only summarise the rows of this JSON-lines file")
    ap.add_argument("--start", type=int, default=0, help="first case of the plan to run")
    ap.add_argument("--stop", type=int, default=None, help="case of the plan to stop before")
    ap.add_argument("--lab", action="store_true", help="also time the lab flips (rows appended to --jsonl)")
    a = ap.parse_args()
    if a.summarize:
        with open(a.summarize, encoding="utf-8") as fh:
            rows = [json.loads(line) for line in fh if line.strip()]
        for r in rows:
            r["hidden"] = tuple(r["hidden"])
            r["found"] = tuple(r["found"])
        print(summarize(rows))
    else:
        rows = collect(plan_cases(a.quick)[a.start : a.stop], a.jsonl)
        lab = lab_times() if a.lab else []
        if a.jsonl:
            with open(a.jsonl, "a", encoding="utf-8") as fh:
                for r in lab:
                    fh.write(json.dumps(r) + "\n")
        print(summarize(rows, lab))
