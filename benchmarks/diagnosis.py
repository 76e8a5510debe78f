"""Diagnosis study: false discoveries, power per effect and size, exact causes, time per recording.

Fresh seeded hidden-effect cases (`kickflip.testing.hidden_effects`, seeds from
`SEED0`, disjoint from the tests' and from earlier runs of this study), each
diagnosed through the public path a user runs (`kickflip.diagnose` on a
`kickflip.RecordedFlip`, rigid baseline, every candidate of the library).  The
plan (`plan_cases`) draws each case's kind at random (`KINDS`: nulls, one
hidden effect, two, and confounded cases), the effects uniformly over
`hidden_effects.HIDEABLE`; the generator draws from the case's seed the
effect sizes (3-10x the noise in each effect's own signature), the flick
(force, point, duration, pulse shape), the sample rate, noise and bias.  The
plan of ``n`` cases is the first ``n`` of one seeded sequence, so a quick run
is a prefix of the full one.

What is measured (`summarize`, definitions in its output):

- the false-discovery rate: false causes named / all causes named, pooled over
  every case (a cause is false when it is not hidden in the case), with a
  one-sided 95 % Clopper-Pearson upper bound; and per case: the share of null
  recordings with any cause named, and of all cases with any false cause;
- power: per hidden effect and size bin (`SIZE_BINS`, the effect's signature
  in units of the noise), the fraction of the hidden effects named (single and
  pair cases);
- exact: the causes named are exactly the hidden set (no not-identifiable
  report, no false cause); a confounded case is right when the pair is
  reported not identifiable with a separating measurement and no cause outside
  it is named (`CONFOUNDED`);
- time per recording of `diagnose` (the whole search: session, base fit, every
  candidate, extended fit).  The cases run `jobs` at a time in separate
  processes (`collect`), each diagnosis in its own process (``workers=1``):
  on 2 cores, 2 diagnoses side by side.  The lab flips are timed after the
  cases, one after another, with the tool's own parallelism.

Confounded cases (`CONFOUNDED`): a recording that ends `SHORT_FLIGHT_S` after
the flick (the logger stopped, the board was caught), with an effect whose
signature another candidate reproduces over so short a flight: toe friction
(a yaw torque during the flick, proportional to the force) against a gyro
misalignment (the roll rate, which follows the same impulse, leaking into the
yaw axis), and a roll-only air drag against a slowly decaying rebound torque
(both a near-constant roll deceleration after the flick).  The two fitted
signatures are checked to be collinear (cosine, weighted by the noise).

``--extra-library`` diagnoses the cases with three more real effects registered
(`kickflip.testing.library_effects`, in no truth): every time one is named it is
a false discovery; the rows are kept apart in the summary (false discoveries
against the library's size).

``python -m benchmarks.diagnosis --cases N --jsonl FILE`` runs the study alone,
appending each case's row to FILE as it finishes (a partial run stays usable;
a rerun with the same FILE skips the cases already there); ``--summarize FILE``
writes the section from the rows.
"""

from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np

TITLE = "Diagnosis: false discoveries, power per effect and size, exact causes, time per recording"

#: first seed of the study's cases (the tests use seeds below 1000; the earlier runs of this study
#: used 100001-100116 and their redraws up to 150000)
SEED0 = 200_000
#: cases of the full study and of ``--quick`` (the first cases of the same plan)
N_CASES = 1000
N_QUICK = 12
#: kinds of case and their shares in the plan
KINDS: tuple[tuple[str, float], ...] = (
    ("null", 0.25),
    ("single", 0.45),
    ("pair", 0.25),
    ("confounded", 0.05),
)
#: size bins of the power table, RMS of the effect's signature in units of the noise (the generator
#: draws 3-10x and accepts up to 10 % outside)
SIZE_BINS: tuple[tuple[float, float], ...] = ((0.0, 5.0), (5.0, 7.5), (7.5, np.inf))
#: processes running cases side by side (one diagnosis each, in its own process)
JOBS = 2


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


def plan_cases(n: int) -> list[tuple[int, tuple[str, ...], str | None]]:
    """(seed, hidden effects, variant) of the first ``n`` cases of the study's seeded plan: each
    case's kind drawn with the shares of `KINDS`, its effects uniformly from ``HIDEABLE`` (a
    confounded case: one of `CONFOUNDED`, equally often)."""
    from kickflip.testing.hidden_effects import HIDEABLE

    rng = np.random.default_rng(SEED0)
    names, shares = zip(*KINDS, strict=True)
    variants = sorted(CONFOUNDED)
    plan = []
    for i in range(n):
        kind = names[int(rng.choice(len(names), p=np.asarray(shares) / sum(shares)))]
        variant = None
        if kind == "null":
            effects: tuple[str, ...] = ()
        elif kind == "single":
            effects = (HIDEABLE[int(rng.integers(len(HIDEABLE)))],)
        elif kind == "pair":
            a, b = rng.choice(len(HIDEABLE), 2, replace=False)
            effects = tuple(sorted((HIDEABLE[a], HIDEABLE[b])))
        else:
            variant = variants[int(rng.integers(len(variants)))]
            effects = (CONFOUNDED[variant][0],)
        plan.append((SEED0 + 1 + i, effects, variant))
    return plan


def kind_of(row: dict) -> str:
    """null, single, pair or confounded."""
    if row.get("variant") in CONFOUNDED:
        return "confounded"
    return {0: "null", 1: "single"}.get(len(row["hidden"]), "pair")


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


def run_case(
    seed: int, effects: tuple[str, ...], variant: str | None = None, extra_library: bool = False
) -> dict:
    """Draw and diagnose one case (`kickflip.diagnose`, one process); a failure is a row with its
    error (a draw the generator cannot make: ``skipped``)."""
    import kickflip

    base = {
        "seed": seed,
        "hidden": tuple(sorted(effects)),
        "variant": variant,
        "extra_library": extra_library,
    }
    try:
        case, rec, cosine = draw(seed, effects, variant)
    except RuntimeError as exc:  # no plausible draw of these effects from this seed
        return {**base, "skipped": str(exc)}
    import os
    import resource

    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    collect_ = []
    try:
        flip = kickflip.RecordedFlip(rec, case.experiment, f"hidden-{seed}")
        if extra_library:
            from kickflip.dynamics.effects import extra_effects
            from kickflip.testing.library_effects import extra_library as extras

            with extra_effects(*extras()):
                d = kickflip.diagnose(flip, workers=1)
        else:
            d = kickflip.diagnose(flip, workers=1)
        found = tuple(d.causes)
        confounded = [tuple(c.effects) for c in d.not_identifiable]
        collect_ = [c.collect for c in d.not_identifiable]
        err = ""
        n_fits = d.n_fits
        chi2 = (float(d.base_chi2), float(d.extended_chi2))
    except Exception as exc:  # a failure is a wrong answer, reported
        found, confounded, err, n_fits, chi2 = (), [], f"{type(exc).__name__}: {exc}", 0, (np.nan, np.nan)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    hidden = base["hidden"]
    return {
        **base,
        "found": found,
        "confounded": confounded,
        # a not-identifiable report must name the measurement that separates the pair
        "right": is_right(hidden, variant, found, confounded) and not err and all(collect_),
        "time_s": dt,
        # CPU time of this process (the fits run here: workers=1): the work itself, whatever the load
        "cpu_s": cpu,
        # ... and of the worker processes it started and waited for (none with workers=1)
        "cpu_children_s": (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime),
        # the machine's 1-minute load average before and after the diagnosis (the wall time's context)
        "load": (load0, os.getloadavg()[0]),
        "n_fits": n_fits,
        "chi2": chi2,
        "error": err,
        "sizes": dict(case.signature_x_noise),
        "collect": collect_,
        "cosine": cosine,
        "draw_seed": case.seed,
    }


def _run_case_args(args: tuple) -> dict:
    return run_case(*args)


#: cases a study worker process runs before it is replaced (its compiled sessions freed)
CASES_PER_WORKER = 40


def collect(cases, jsonl: str | None = None, jobs: int = JOBS, extra_library: bool = False) -> list[dict]:
    """Diagnose every case, ``jobs`` processes side by side (progress on stderr; each row appended to
    ``jsonl`` as it finishes; cases already in ``jsonl`` are read back, not run again)."""
    import json
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor, as_completed

    done: dict[int, dict] = {}
    if jsonl and os.path.exists(jsonl):
        for r in read_rows(jsonl):
            if "seed" in r and bool(r.get("extra_library")) == extra_library:
                done[r["seed"]] = r
    todo = [(s, e, v, extra_library) for s, e, v in cases if s not in done]
    rows = [done[s] for s, _e, _v in cases if s in done]
    if rows:
        print(f"[diagnosis] {len(rows)} cases read back from {jsonl}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()

    def finished(r: dict) -> None:
        r["jobs"] = jobs
        rows.append(r)
        if jsonl:
            with open(jsonl, "a", encoding="utf-8") as f:
                f.write(json.dumps(r) + "\n")
        named = [r2 for r2 in rows if "found" in r2]
        n_named = sum(len(x["found"]) for x in named)
        n_false = sum(len(set(x["found"]) - set(x["hidden"])) for x in named)
        k = len(rows) - (len(cases) - len(todo))
        eta = (time.perf_counter() - t0) / max(k, 1) * (len(todo) - k)
        what = (
            f"skipped ({r['skipped']})"
            if "skipped" in r
            else f"-> {','.join(r['found']) or 'none'}"
            + (f" (not identifiable {r['confounded']})" if r["confounded"] else "")
            + f" {'ok' if r['right'] else 'WRONG'} {r['time_s']:.1f} s {r['error']}"
        )
        print(
            f"[diagnosis] {len(rows)}/{len(cases)} seed {r['seed']}: hidden {','.join(r['hidden']) or 'none'}"
            f"{' [' + r['variant'] + ']' if r['variant'] else ''} {what} | false {n_false}/{n_named} named"
            f" | eta {eta / 60:.0f} min",
            file=sys.stderr,
            flush=True,
        )

    if jobs <= 1:
        for args in todo:
            finished(run_case(*args))
    else:
        # fresh interpreters (no fork of a process holding CasADi state); a new pool every
        # `CASES_PER_WORKER` cases a worker so that the compiled sessions of earlier recordings do not
        # pile up (`max_tasks_per_child` hangs the pool when it replaces a worker on Python 3.11: the
        # study stopped after 2 x 40 cases, no worker left)
        ctx = multiprocessing.get_context("spawn")
        batch = jobs * CASES_PER_WORKER
        for i in range(0, len(todo), batch):
            with ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
                futures = [pool.submit(_run_case_args, args) for args in todo[i : i + batch]]
                for fut in as_completed(futures):
                    finished(fut.result())
    order = {s: i for i, (s, _e, _v) in enumerate(cases)}
    return sorted(rows, key=lambda r: order[r["seed"]])


def read_rows(path: str) -> list[dict]:
    """The rows of a JSON-lines file of `collect` (tuples restored)."""
    import json

    rows = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.strip():
                r = json.loads(line)
                for k in ("hidden", "found"):
                    if k in r:
                        r[k] = tuple(r[k])
                if "confounded" in r:
                    r["confounded"] = [tuple(c) for c in r["confounded"]]
                rows.append(r)
    return rows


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


def upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound of a rate seen ``k`` times in ``n``."""
    from scipy.stats import beta

    if n <= 0:
        return float("nan")
    return 1.0 if k >= n else float(beta.ppf(confidence, k + 1, n - k))


def discoveries(rows: list[dict]) -> dict:
    """False-discovery counts of diagnosed rows (definitions: `summarize`)."""
    named = sum(len(r["found"]) for r in rows)
    false = sum(len(set(r["found"]) - set(r["hidden"])) for r in rows)
    nulls = [r for r in rows if not r["hidden"]]
    return {
        "named": named,
        "false": false,
        "cases": len(rows),
        "cases_false": sum(bool(set(r["found"]) - set(r["hidden"])) for r in rows),
        "nulls": len(nulls),
        "nulls_named": sum(bool(r["found"]) for r in nulls),
    }


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.1f} %)" if n else "0/0"


def power_table(rows: list[dict]) -> str:
    """Hidden effect x size bin -> fraction of the hidden effects named (single and pair cases)."""
    from kickflip.testing.hidden_effects import HIDEABLE

    hits: Counter = Counter()
    tries: Counter = Counter()
    for r in rows:
        if kind_of(r) not in ("single", "pair"):
            continue
        for e in r["hidden"]:
            size = float(r["sizes"].get(e, np.nan))
            b = next((i for i, (lo, hi) in enumerate(SIZE_BINS) if lo <= size < hi), None)
            if b is None:
                continue
            tries[e, b] += 1
            hits[e, b] += e in r["found"]
    heads = [
        f"{lo:g}-{hi:g}x" if np.isfinite(hi) and lo > 0 else (f"< {hi:g}x" if lo <= 0 else f">= {lo:g}x")
        for lo, hi in SIZE_BINS
    ]
    lines = ["| hidden effect | " + " | ".join(heads) + " | all sizes |", "|---|" + "---|" * (len(heads) + 1)]
    for e in [*HIDEABLE, None]:
        keys = [(e2, b) for e2 in (HIDEABLE if e is None else (e,)) for b in range(len(SIZE_BINS))]
        cells = []
        for b in range(len(SIZE_BINS)):
            k = sum(hits[x] for x in keys if x[1] == b)
            n = sum(tries[x] for x in keys if x[1] == b)
            cells.append(f"{k / n:.2f} ({k}/{n})" if n else "")
        k_all, n_all = sum(hits[x] for x in keys), sum(tries[x] for x in keys)
        cells.append(f"{k_all / n_all:.2f} ({k_all}/{n_all})" if n_all else "")
        lines.append(f"| {e or '**every effect**'} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def false_cause_table(rows: list[dict]) -> str:
    """Which effect was named falsely, and in which kind of case."""
    kinds = [k for k, _ in KINDS]
    count: dict[str, Counter] = {}
    for r in rows:
        for f in set(r["found"]) - set(r["hidden"]):
            count.setdefault(f, Counter())[kind_of(r)] += 1
    if not count:
        return "No false cause was named."
    lines = ["| named falsely | " + " | ".join(kinds) + " | all |", "|---|" + "---|" * (len(kinds) + 1)]
    for f in sorted(count, key=lambda x: -sum(count[x].values())):
        lines.append(
            f"| {f} | "
            + " | ".join(str(count[f].get(k, "")) for k in kinds)
            + f" | {sum(count[f].values())} |"
        )
    return "\n".join(lines)


def summarize(rows: list[dict], lab: list[dict] | None = None) -> str:
    """The markdown body: false discoveries, power, exact causes, times, confusion matrix, confounded
    cases, lab flips, wrong cases.  Rows with a ``name`` (from `lab_times`) are lab flips; rows of
    ``--extra-library`` are summarised apart."""
    from kickflip.testing.library_effects import EXTRA_EFFECTS

    lab = list(lab or []) + [r for r in rows if "name" in r]
    cases = [r for r in rows if "seed" in r]
    skipped = [r for r in cases if "skipped" in r]
    extra = [r for r in cases if "found" in r and r.get("extra_library")]
    rows = [r for r in cases if "found" in r and not r.get("extra_library")]
    if not rows:
        return "No case was diagnosed."
    seeds = [r["seed"] for r in rows]
    n = len(rows)
    by_kind = {k: [r for r in rows if kind_of(r) == k] for k, _ in KINDS}
    regular = [r for r in rows if kind_of(r) != "confounded"]
    right, reg_right = sum(r["right"] for r in rows), sum(r["right"] for r in regular)
    failed = [r for r in rows if r["error"]]
    fd = discoveries(rows)
    times = np.array([r["time_s"] for r in rows])
    side = "/".join(str(j) for j in sorted({r.get("jobs", JOBS) for r in rows}))
    fits = np.array([r["n_fits"] for r in rows])
    wrong = [r for r in rows if not r["right"]]
    conf_rows = by_kind["confounded"]
    cos = [r["cosine"] for r in conf_rows if r.get("cosine") is not None]
    body = [
        f"{n} fresh hidden-effect cases (seeds {min(seeds)}-{max(seeds)} of the seeded plan, "
        f"`benchmarks.diagnosis.plan_cases`; kinds drawn at random: "
        + ", ".join(f"{len(by_kind[k])} {k}" for k, _ in KINDS)
        + "; effects uniform over the 8 hideable ones, sizes 3-10x the per-sample noise in each effect's "
        "own signature, flick, pulse shape, sample rate, noise and bias drawn by the generator from the "
        "seed; effect shapes of the independent SciPy truth, not the fitted model's), each diagnosed by "
        "`kickflip.diagnose` (rigid baseline, the library's 8 candidates)"
        + (f"; {len(skipped)} planned seeds the generator could not draw, skipped" if skipped else "")
        + ".",
        "",
        "Definitions. A named cause is *false* when it is not hidden in the case (for a confounded case: "
        "not the hidden effect). **False-discovery rate** = false causes named / all causes named, pooled "
        "over every case; a not-identifiable report names no cause. Per case: the share of null recordings "
        "with any cause named, and the share of all cases with at least one false cause. Upper bounds: "
        "one-sided 95 % Clopper-Pearson.",
        "",
        "| measure | value |",
        "|---|---|",
        "| **false-discovery rate** (false causes / causes named, all cases) | "
        f"{_pct(fd['false'], fd['named'])}"
        f", 95 % upper bound {100 * upper_bound(fd['false'], fd['named']):.1f} % |",
        f"| null recordings with any cause named | {_pct(fd['nulls_named'], fd['nulls'])}, 95 % upper bound "
        f"{100 * upper_bound(fd['nulls_named'], fd['nulls']):.1f} % |",
        f"| cases with at least one false cause | {_pct(fd['cases_false'], fd['cases'])} |",
        f"| exact set of causes, all cases | {_pct(right, n)} |",
        f"| exact set of causes, nulls + singles + pairs | {_pct(reg_right, len(regular))} |",
    ]
    for k, _ in KINDS:
        if by_kind[k]:
            what = {
                "null": "nulls with no cause and no report",
                "single": "single hidden effect found exactly",
                "pair": "pairs found exactly",
                "confounded": "confounded cases reported not identifiable with a separating measurement, "
                "no false cause",
            }[k]
            body.append(
                f"| {what} | {_pct(sum(r['right'] for r in by_kind[k]), len(by_kind[k]))}"
                + (f" (signature cosine {min(cos):.4f}-{max(cos):.4f})" if k == "confounded" and cos else "")
                + " |"
            )
    body += [
        f"| diagnoses that failed (counted wrong) | {len(failed)} |",
        f"| wall time per recording, median / 90th percentile / max (one process each, {side} side by "
        "side) | "
        f"{np.median(times):.1f} s / {np.percentile(times, 90):.1f} s / {times.max():.1f} s |",
        f"| fits per recording, median / max | {np.median(fits):.0f} / {fits.max():.0f} |",
    ]
    cpu = np.array([r["cpu_s"] + r.get("cpu_children_s", 0.0) for r in rows if "cpu_s" in r])
    if cpu.size:
        body.append(
            f"| CPU time per recording (the diagnosis's own process and any child process it waited for), "
            f"median / 90th percentile / max ({cpu.size} cases) | {np.median(cpu):.1f} s / "
            f"{np.percentile(cpu, 90):.1f} s / {cpu.max():.1f} s |"
        )
    load = np.array([x for r in rows for x in r.get("load", ())])
    if load.size:
        body.append(
            f"| 1-minute load average of the machine at the cases' starts and ends, median (range) | "
            f"{np.median(load):.1f} ({load.min():.1f}-{load.max():.1f}) |"
        )
    if lab:
        lt = np.array([r["time_s"] for r in lab])
        body.append(
            f"| lab flips, time per recording, median / max (one after another, the tool's worker "
            f"processes) | {np.median(lt):.1f} s / {lt.max():.1f} s |"
        )
    if extra:
        fe = discoveries(extra)
        seeds_e = {r["seed"] for r in extra}
        same = [r for r in rows if r["seed"] in seeds_e]
        fs = discoveries(same)
        body += [
            "",
            f"A larger library: the same {len(extra)} cases diagnosed again with three more real effects "
            f"registered ({', '.join(EXTRA_EFFECTS)}: `kickflip.testing.library_effects`, in no truth; 11 "
            "candidates, so every round's threshold is 2 ln(11/8) higher):",
            "",
            "| library | false causes / causes named | nulls with a cause | cases with a false cause "
            "| exact |",
            "|---|---|---|---|---|",
            f"| 8 effects | {_pct(fs['false'], fs['named'])} | {_pct(fs['nulls_named'], fs['nulls'])} | "
            f"{_pct(fs['cases_false'], fs['cases'])} | {_pct(sum(r['right'] for r in same), len(same))} |",
            f"| 11 effects | {_pct(fe['false'], fe['named'])} | {_pct(fe['nulls_named'], fe['nulls'])} | "
            f"{_pct(fe['cases_false'], fe['cases'])} | {_pct(sum(r['right'] for r in extra), len(extra))} |",
        ]
    body += [
        "",
        "Power: the fraction of hidden effects named, by effect and size (signature RMS in units of the "
        "noise; single and pair cases; in brackets named/hidden):",
        "",
        power_table(rows),
        "",
        "False causes by the kind of case they were named in:",
        "",
        false_cause_table(rows),
        "",
        "Confusion matrix of the null and single-effect cases (rows: hidden; columns: named):",
        "",
        confusion_table(rows),
    ]
    if conf_rows:
        body += [
            "",
            f"Confounded cases: the recording ends {1e3 * SHORT_FLIGHT_S:.0f} ms after the flick; "
            + ", ".join(
                f"{sum(r['right'] for r in conf_rows if r['variant'] == v)}/"
                f"{sum(r['variant'] == v for r in conf_rows)} {v} "
                f"({CONFOUNDED[v][0]} against {CONFOUNDED[v][1]})"
                for v in sorted(CONFOUNDED)
            )
            + f" right (a draw whose fitted signatures have a cosine below {COLLINEAR_COSINE}, or whose "
            f"effect leaves less than {MIN_SIGNATURE_X_NOISE}x the noise in the short recording, is drawn "
            f"again, seed + {REDRAW_SEED_STEP}).",
        ]
    if lab:
        body += [
            "",
            "Lab flips (simulated recordings; `kickflip diagnose sensing/data/lab/NAME.csv`, rigid "
            "baseline):",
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
        body += ["", f"Wrong cases ({len(wrong)}):", ""]
        for r in wrong:
            body.append(
                f"- seed {r['seed']}: hidden {', '.join(r['hidden']) or 'none'}"
                + (f" [{r['variant']}]" if r.get("variant") else "")
                + (f" ({', '.join(f'{k} {v:.1f}x' for k, v in r['sizes'].items())})" if r["sizes"] else "")
                + f" -> named {', '.join(r['found']) or 'none'}"
                + (
                    "; not identifiable " + "; ".join(" / ".join(c) for c in r["confounded"])
                    if r["confounded"]
                    else ""
                )
                + (f"; {r['error']}" if r["error"] else "")
            )
    return "\n".join(body)


def run(quick: bool) -> str:
    rows = collect(plan_cases(N_QUICK if quick else N_CASES))
    return summarize(rows, lab_times())


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json

    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.diagnosis",
        description="the diagnosis study alone, rows appended to a JSON-lines file",
    )
    ap.add_argument("--quick", action="store_true", help=f"the first {N_QUICK} cases of the plan")
    ap.add_argument("--cases", type=int, default=None, help=f"cases of the plan (default {N_CASES})")
    ap.add_argument("--start", type=int, default=0, help="first case of the plan to run")
    ap.add_argument("--jobs", type=int, default=JOBS, help="cases side by side (processes)")
    ap.add_argument("--jsonl", default=None, help="append each case's row here (partial runs stay usable)")
    ap.add_argument("--summarize", default=None, help="only summarise the rows of this JSON-lines file")
    ap.add_argument("--lab", action="store_true", help="also time the lab flips (rows appended to --jsonl)")
    ap.add_argument("--extra-library", action="store_true", help="diagnose with three more real effects")
    a = ap.parse_args(argv)
    if a.summarize:
        print(summarize(read_rows(a.summarize)))
        return 0
    n = a.cases if a.cases is not None else (N_QUICK if a.quick else N_CASES)
    rows = collect(plan_cases(n)[a.start :], a.jsonl, a.jobs, a.extra_library)
    lab = lab_times() if a.lab else []
    if a.jsonl:
        with open(a.jsonl, "a", encoding="utf-8") as fh:
            for r in lab:
                fh.write(json.dumps(r) + "\n")
    print(summarize(rows, lab))
    return 0


if __name__ == "__main__":
    # the functions the worker processes run are pickled by module name: run them from the module,
    # not from __main__
    from benchmarks import diagnosis as _study

    sys.exit(_study.main())
