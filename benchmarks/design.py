"""Design study: the recommended second recording of a confounded case, diagnosed jointly.

The confounded cases of the diagnosis study (`benchmarks.diagnosis.CONFOUNDED`: the same seeds,
redraws and 30 ms recordings): the first recording is diagnosed alone; for each pair it reports
not identifiable (or, when it names a cause instead, for the generator's own pair: the hidden
effect and its mimic) `planner.design.design_pair` designs the flick that separates the pair
within the experiment's ``[plan]`` bounds.  The hidden-effect generator then records that flick
on the same hidden board and sensor (`kickflip.testing.hidden_effects.another_flick`: the same
effects, amounts and sensor errors; a new noise draw, gyro bias and FSR calibration), as a
smooth pulse of the first flick's shape with the designed flick's impulse, duration, point and
direction, and the logger stops `benchmarks.diagnosis.SHORT_FLIGHT_S` after the flick as it did
the first time.  Both recordings are diagnosed jointly (`planner.diagnosis.joint.diagnose_joint`);
a case is resolved when the joint diagnosis names exactly the hidden effect and reports no pair.

Control: the same with the first recording's own flick repeated (a second recording of the same
flick, new noise): what a second recording gains without the design.
"""

from __future__ import annotations

import sys
import time

import numpy as np

TITLE = "Design: the recommended second recording of a confounded case, diagnosed jointly"

#: seed offset of the second recordings (disjoint from the first recordings' draws)
SECOND_SEED_STEP = 500_000
#: local solves of the design (from the best of its screen); the NLP's functions are not compiled
#: here (the first compile of a problem size takes minutes on a loaded machine)
DESIGN_LOCAL = 2


def confounded_cases(quick: bool) -> list[tuple[int, tuple[str, ...], str]]:
    """The confounded cases of the diagnosis study (two in the quick run)."""
    from benchmarks.diagnosis import CONFOUNDED, plan_cases

    cases = [c for c in plan_cases(False) if c[2] in CONFOUNDED]
    if quick:
        kinds = {}
        for c in cases:
            kinds.setdefault(c[2], c)
        return list(kinds.values())
    return cases


def truth_flick(designed, like):
    """The generator's flick for a designed (rectangular) flick: the shape of ``like`` (the first
    recording's `TruthFlick`), its start, and the designed impulse, duration, point and direction."""
    from dataclasses import replace

    unit = replace(like, force_N=1.0, duration_s=designed.duration_s)
    t = np.linspace(unit.start_s, unit.end_s, 4001)
    shape_impulse = float(np.trapezoid(unit.force(t), t))
    peak = designed.force_N * designed.duration_s / shape_impulse
    return replace(
        unit,
        force_N=float(peak),
        point_m=tuple(float(v) for v in designed.point_m),
        direction=tuple(float(v) for v in designed.direction),
    )


def second_recording(case, seed: int, flick):
    """Another recording of the case's hidden board with ``flick``, cut as the first one was."""
    from benchmarks.diagnosis import SHORT_FLIGHT_S, truncated
    from kickflip.testing.hidden_effects import another_flick

    other = another_flick(case, seed, flick=flick)
    return other, truncated(other.recording, flick.end_s + SHORT_FLIGHT_S)


def joint_outcome(recs, exps, hidden: tuple[str, ...]) -> dict:
    from kickflip.planner.diagnosis.joint import diagnose_joint

    t0 = time.perf_counter()
    try:
        j = diagnose_joint(recs, exps, "rigid")
        found, conf, err = tuple(j.causes), [tuple(c.effects) for c in j.not_identifiable], ""
    except Exception as exc:  # a failure is an unresolved case, reported
        found, conf, err = ("<failed>",), [], f"{type(exc).__name__}: {exc}"
    return {
        "found": found,
        "confounded": conf,
        "resolved": set(found) == set(hidden) and not conf and not err,
        "time_s": time.perf_counter() - t0,
        "error": err,
    }


def run_case(
    seed: int, effects: tuple[str, ...], variant: str, control: bool = False, first: bool = True
) -> dict:
    from benchmarks.diagnosis import CONFOUNDED, draw
    from kickflip.planner.design import design_pair
    from kickflip.planner.diagnosis import diagnose
    from kickflip.planner.diagnosis.search import CANDIDATE_MAX_ITER
    from kickflip.planner.fit import FitSession

    hidden, mimic = CONFOUNDED[variant][:2]
    case, rec, cosine = draw(seed, effects, variant)
    exp = case.experiment
    d1 = diagnose(rec, exp, "rigid") if first else None
    pairs = [tuple(c.effects) for c in d1.not_identifiable] if d1 is not None else []
    pair_from = "diagnosis"
    if not pairs:
        pairs, pair_from = [(hidden, mimic)], "generator"
    pair = next((p for p in pairs if hidden in p), pairs[0])
    causes = tuple(c for c in d1.causes if c not in pair) if d1 is not None else ()
    t0 = time.perf_counter()
    session = FitSession(rec, exp, "rigid", ipopt={"max_iter": CANDIDATE_MAX_ITER})
    design = design_pair(session, exp, pair, causes, seed=seed, local=DESIGN_LOCAL, compiled=False)
    design_s = time.perf_counter() - t0
    flick2 = truth_flick(design.designed, case.flick)
    other, rec2 = second_recording(case, seed + SECOND_SEED_STEP, flick2)
    designed = joint_outcome([rec, rec2], [exp, other.experiment], case.effects)
    if control:
        same, rec_same = second_recording(case, seed + 2 * SECOND_SEED_STEP, case.flick)
        repeated = joint_outcome([rec, rec_same], [exp, same.experiment], case.effects)
    else:
        repeated = None
    return {
        "seed": seed,
        "draw_seed": case.seed,
        "variant": variant,
        "hidden": case.effects,
        "size_x_noise": float(case.signature_x_noise[hidden]),
        "mimic": mimic,
        "cosine": cosine,
        "first": None
        if d1 is None
        else {"found": tuple(d1.causes), "confounded": [tuple(c.effects) for c in d1.not_identifiable]},
        "pair": pair,
        "pair_from": pair_from,
        "designed_flick": design.designed.to_json(),
        "current_flick": design.current.to_json(),
        "separation_chi2": design.designed_separation.chi2,
        "current_chi2": design.current_separation.chi2,
        "fixed_chi2": design.designed_separation.fixed,
        "second_size_x_noise": float(other.signature_x_noise.get(hidden, float("nan"))),
        "design_s": design_s,
        "joint": designed,
        "control": repeated,
    }


def collect(cases, jsonl: str | None = None, control: bool = False, first: bool = True) -> list[dict]:
    import json

    rows = []
    for i, (seed, effects, variant) in enumerate(cases):
        r = run_case(seed, effects, variant, control, first)
        rows.append(r)
        if jsonl:
            with open(jsonl, "a", encoding="utf-8") as f:
                f.write(json.dumps(r) + "\n")
        print(
            f"[design] {i + 1}/{len(cases)} seed {seed} [{variant}]: first {r['first']}; "
            f"pair {' / '.join(r['pair'])} ({r['pair_from']}): separation "
            f"{r['current_chi2']:.2f} -> {r['separation_chi2']:.1f} in {r['design_s']:.0f} s; joint "
            f"{','.join(r['joint']['found']) or 'none'} {r['joint']['confounded']} "
            f"{'resolved' if r['joint']['resolved'] else 'NOT resolved'}"
            + (
                ""
                if r["control"] is None
                else f"; control {'resolved' if r['control']['resolved'] else 'not resolved'}"
            ),
            file=sys.stderr,
            flush=True,
        )
    return rows


def _flick_text(f: dict) -> str:
    d = f["direction"]
    tilt = np.degrees(np.arccos(min(1.0, -d[2])))
    return (
        f"{f['force_N']:.1f} N x {1e3 * f['duration_s']:.0f} ms at ({1e3 * f['point_m'][0]:.0f}, "
        f"{1e3 * f['point_m'][1]:.0f}) mm, {tilt:.0f} deg off vertical"
    )


def pair_resolved(r: dict, which: str = "joint") -> bool:
    """The pair designed for is told apart: the hidden effect named, the other of the pair not, and
    no not-identifiable report holding either (other reports may remain: see ``resolved``)."""
    o = r[which]
    hidden = set(r["hidden"])
    other = set(r["pair"]) - hidden
    in_pairs = {e for c in o["confounded"] for e in c}
    return hidden <= set(o["found"]) and not (other & set(o["found"])) and not (set(r["pair"]) & in_pairs)


def summarize(rows: list[dict]) -> str:
    n = len(rows)
    resolved = sum(r["joint"]["resolved"] for r in rows)
    told_apart = sum(pair_resolved(r) for r in rows)
    controlled = [r for r in rows if r.get("control")]
    control = sum(r["control"]["resolved"] for r in controlled)
    from_diag = [r for r in rows if r["pair_from"] == "diagnosis"]
    sep = np.array([r["separation_chi2"] for r in rows])
    cur = np.array([r["current_chi2"] for r in rows])
    dt = np.array([r["design_s"] for r in rows])
    body = [
        f"{n} confounded cases of the diagnosis study (seeds {min(r['seed'] for r in rows)}-"
        f"{max(r['seed'] for r in rows)}, the same draws); "
        + (
            "the pair designed for is the one the first recording's diagnosis reports not identifiable, "
            "or, where it named a cause instead, the generator's pair (hidden effect and mimic). "
            if any(r.get("first") for r in rows)
            else "the pair designed for is the generator's (hidden effect and mimic), the first recording "
            "not diagnosed again here (`--no-first`; what its diagnosis said is the diagnosis study's "
            "table of confounded cases). "
        )
        + "Separation: chi-square over the new recording's "
        "samples by which the two explanations' predictions differ after both are refitted to each "
        "other (the smaller of a true and b true; `planner.design`). No control (the same flick recorded "
        "again) was run unless the table has its column filled: what a second recording gains "
        "without the design is not measured here.",
        "",
        "| measure | value |",
        "|---|---|",
        f"| resolved by the designed second recording (joint diagnosis names exactly the hidden effect, "
        f"no pair) | {resolved}/{n} |",
        f"| the pair told apart (hidden effect named, its mimic not, neither in a not-identifiable report; "
        f"other reports allowed) | {told_apart}/{n} |",
    ]
    if from_diag:
        body.append(
            f"| ... of the cases the first diagnosis (run here) reported not identifiable | "
            f"{sum(r['joint']['resolved'] for r in from_diag)}/{len(from_diag)} |"
        )
    if controlled:
        body.append(
            f"| control: a second recording of the same flick (new noise) | {control}/{len(controlled)} |"
        )
    body += [
        f"| separation of the designed flick, median (min) | {np.median(sep):.0f} ({sep.min():.0f}) |",
        f"| separation of the recording's own flick, median (max) | {np.median(cur):.2f} ({cur.max():.2f}) |",
        f"| design time per pair, median / max | {np.median(dt):.0f} s / {dt.max():.0f} s |",
        "",
        "| seed | hidden (size) | first recording | pair | designed flick | separation: own flick -> "
        "designed | joint diagnosis | control (same flick) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["first"] is None:
            first = "not diagnosed here"
        else:
            first = ", ".join(r["first"]["found"]) or "none"
        if r["first"] and r["first"]["confounded"]:
            first += "; not identifiable " + "; ".join(" / ".join(c) for c in r["first"]["confounded"])

        def outcome(o: dict) -> str:
            text = ", ".join(o["found"]) or "none"
            if o["confounded"]:
                text += "; not identifiable " + "; ".join(" / ".join(c) for c in o["confounded"])
            return f"{text} ({'resolved' if o['resolved'] else 'NOT resolved'})"

        body.append(
            f"| {r['seed']} ({r['draw_seed']}) | {r['hidden'][0]} ({r['size_x_noise']:.1f}x) | {first} | "
            f"{' / '.join(r['pair'])} ({r['pair_from']}) | {_flick_text(r['designed_flick'])} | "
            f"{r['current_chi2']:.2f} -> {r['separation_chi2']:.0f} | {outcome(r['joint'])} | "
            f"{outcome(r['control']) if r.get('control') else 'not run'} |"
        )
    return "\n".join(body)


def run(quick: bool) -> str:
    return summarize(collect(confounded_cases(quick)))


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description="the design study alone, rows appended to a JSON-lines file")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jsonl", default=None, help="append each case's row here (partial runs stay usable)")
    ap.add_argument("--summarize", default=None, help="only summarise the rows of this JSON-lines file")
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--stop", type=int, default=None)
    ap.add_argument("--control", action="store_true", help="also the same flick repeated (control)")
    ap.add_argument(
        "--no-first",
        action="store_true",
        help="design for the generator's pair without diagnosing the first recording here",
    )
    a = ap.parse_args()
    if a.summarize:
        with open(a.summarize, encoding="utf-8") as fh:
            print(summarize([json.loads(line) for line in fh if line.strip()]))
    else:
        cases = confounded_cases(a.quick)[a.start : a.stop]
        print(summarize(collect(cases, a.jsonl, a.control, not a.no_first)))
