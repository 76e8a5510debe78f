"""Diagnosis study: hidden-effect cases, confusion matrix, null false-alarm rate, time per recording.

Fresh seeded cases from `sensing.hidden_effects` (seeds disjoint from the
tests'): null recordings, one hidden effect (each effect equally often) and
pairs, each diagnosed by `planner.diagnosis.diagnose` against all candidates.
A case is right when the causes named are exactly the hidden set (no
`not_identifiable` entry, no false cause).  The confusion matrix counts, for
each hidden effect (rows, "none" for nulls), which effects were named
(columns, "none" when nothing was).  Time per recording is the whole
candidate search (base fit, every candidate, extended fit) on 2 cores.
"""

from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np

TITLE = "Diagnosis: hidden effects found (confusion matrix) and time per recording"

#: first seed of the benchmark's cases (the tests use seeds below 1000)
SEED0 = 100_000


def plan_cases(quick: bool) -> list[tuple[int, tuple[str, ...], str | None]]:
    """(seed, hidden effects, variant) of the study: nulls, every effect alone, pairs, and the
    confounded variant (roll-only drag on a short flight, `sensing.hidden_effects.draw_case`)."""
    from sensing.hidden_effects import HIDEABLE

    rng = np.random.default_rng(SEED0)
    if quick:
        plan = [
            ((), None),
            (("toe_friction",), None),
            (("gyro_misalignment",), None),
            (("air_drag",), "roll_drag"),
        ]
    else:
        plan = [((), None)] * 20
        for e in HIDEABLE:
            plan += [((e,), None)] * 9
        for _ in range(12):
            a, b = rng.choice(len(HIDEABLE), 2, replace=False)
            plan.append((tuple(sorted((HIDEABLE[a], HIDEABLE[b]))), None))
        plan += [(("air_drag",), "roll_drag")] * 4
        # interleave so that a partial run still covers every kind of case
        order = rng.permutation(len(plan))
        plan = [plan[i] for i in order]
    return [(SEED0 + 1 + i, e, v) for i, (e, v) in enumerate(plan)]


def is_right(hidden: tuple[str, ...], variant: str | None, found: tuple[str, ...], confounded: list) -> bool:
    """Exact set of causes; for the confounded variant either "not identifiable: rebound / air_drag"
    with no cause, or air_drag alone when the recording does separate them (never rebound)."""
    if variant == "roll_drag":
        pair = [set(c) for c in confounded]
        return (not found and pair == [{"rebound", "air_drag"}]) or (set(found) == {"air_drag"} and not pair)
    return set(found) == set(hidden) and not confounded


def run_case(seed: int, effects: tuple[str, ...], variant: str | None = None) -> dict:
    from planner.diagnosis import diagnose
    from sensing.hidden_effects import draw_case

    case = draw_case(seed, effects, variant=variant, size_x_noise=(3.0, 5.0) if variant else None)
    t0 = time.perf_counter()
    try:
        d = diagnose(case.recording, case.experiment, "rigid")
        found = tuple(d.causes)
        confounded = [tuple(c.effects) for c in d.not_identifiable]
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
        "right": is_right(tuple(sorted(effects)), variant, found, confounded) and not err,
        "time_s": dt,
        "n_fits": n_fits,
        "error": err,
        "sizes": dict(case.signature_x_noise),
    }


def confusion_table(rows: list[dict]) -> str:
    """Rows: the hidden effect of null and single-effect cases; columns: what was named."""
    from sensing.hidden_effects import HIDEABLE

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
    """Pairs and the confounded variant: hidden -> named (and not-identifiable reports)."""
    lines = ["| seed | hidden | named | not identifiable | right |", "|---|---|---|---|---|"]
    for r in rows:
        if len(r["hidden"]) < 2 and not r.get("variant"):
            continue
        hidden = " + ".join(r["hidden"]) + (f" ({r['variant']})" if r.get("variant") else "")
        conf = "; ".join(" / ".join(c) for c in r["confounded"])
        lines.append(
            f"| {r['seed']} | {hidden} | {', '.join(r['found']) or 'none'} | {conf} | "
            f"{'yes' if r['right'] else 'NO'} |"
        )
    return "\n".join(lines)


def run(quick: bool) -> str:
    return summarize(collect(plan_cases(quick)))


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


def summarize(rows: list[dict]) -> str:
    """The markdown body: rates, times, confusion matrix, wrong cases."""
    seeds = [r["seed"] for r in rows]
    n = len(rows)
    right = sum(r["right"] for r in rows)
    nulls = [r for r in rows if not r["hidden"]]
    null_ok = sum(r["right"] for r in nulls)
    singles = [r for r in rows if len(r["hidden"]) == 1 and not r.get("variant")]
    confounded_cases = [r for r in rows if r.get("variant")]
    pairs = [r for r in rows if len(r["hidden"]) == 2]
    times = np.array([r["time_s"] for r in rows])
    fits = np.array([r["n_fits"] for r in rows])
    wrong = [r for r in rows if not r["right"]]
    body = [
        f"{n} fresh hidden-effect cases (seeds {min(seeds)}-{max(seeds)}; sizes 3-10x the per-sample noise "
        "in each effect's own signature;",
        "effect shapes of the independent SciPy truth, not the fitted model's).",
        "",
        "| measure | value |",
        "|---|---|",
        f"| exact set of causes | {right}/{n} ({100 * right / n:.0f} %) |",
        f"| null recordings with no cause | {null_ok}/{len(nulls)} |",
        f"| single hidden effect found exactly | {sum(r['right'] for r in singles)}/{len(singles)} |",
        f"| pairs found exactly | {sum(r['right'] for r in pairs)}/{len(pairs)} |",
        f"| confounded variant (rebound / roll drag, short flight) right | "
        f"{sum(r['right'] for r in confounded_cases)}/{len(confounded_cases)} "
        f"({sum(1 for r in confounded_cases if r['confounded'])} reported not identifiable) |",
        f"| time per recording, median / max (2 cores) | {np.median(times):.1f} s / {times.max():.1f} s |",
        f"| fits per recording, median / max | {np.median(fits):.0f} / {fits.max():.0f} |",
        "",
        "Confusion matrix of the null and single-effect cases (rows: hidden; columns: named):",
        "",
        confusion_table(rows),
        "",
        "Pairs and the confounded variant:",
        "",
        pair_table(rows),
    ]
    if wrong:
        body += ["", "Wrong cases:", ""]
        for r in wrong:
            body.append(
                f"- seed {r['seed']}: hidden {', '.join(r['hidden']) or 'none'} "
                f"({', '.join(f'{k} {v:.1f}x' for k, v in r['sizes'].items())}) -> named "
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
    a = ap.parse_args()
    if a.summarize:
        with open(a.summarize, encoding="utf-8") as fh:
            rows = [json.loads(line) for line in fh if line.strip()]
        for r in rows:
            r["hidden"] = tuple(r["hidden"])
            r["found"] = tuple(r["found"])
        print(summarize(rows))
    else:
        print(summarize(collect(plan_cases(a.quick)[a.start : a.stop], a.jsonl)))
