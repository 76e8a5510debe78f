"""Joint calibration: several recordings of one board in one fit (``kickflip fit A.csv B.csv ...``).

1. Coverage and the fall of the standard errors: for each of ``DRAWS`` boards (rebound torque and
   decay, air drag on three axes, drawn as `kickflip.testing.synthetic.draw_values` does; a sample
   rate and gyro noise per board, the same logger for its recordings), four recordings with their
   own flick (force, duration), force-sensor error and noise (`kickflip.testing.synthetic`: the
   fitting model as truth, recorded through `kickflip.testing.recorder`).  Fitted with the right
   effects: recording 0 alone (n = 1), recordings 0-1 jointly (n = 2), all four (n = 4).  Reported:
   the share of shared parameters whose truth lies within 2 standard errors, with its 95 % Wilson
   interval, per n and per parameter; the standard error against n (``SE_1 / SE_n``, sqrt(n) if
   every flick were equally informative) and against the information of the recordings
   (``1 / sqrt(sum 1/SE_r^2)`` from each recording alone); the time of a joint fit.
2. A pair one recording cannot tell apart: hidden-effect cases of the ``roll_drag`` variant (roll
   drag on a short flight, which a decaying rebound mimics: `kickflip.testing.hidden_effects`),
   diagnosed alone and jointly with a second flick of the same board with a longer flight
   (`kickflip.testing.hidden_effects.another_flick`).
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

TITLE = "Joint calibration: several recordings of one board (kickflip fit/diagnose A.csv B.csv ...)"

EFFECTS = ("rebound", "air_drag")
#: boards of the coverage study (full run / --quick)
DRAWS, QUICK_DRAWS = 100, 8
#: confounded cases diagnosed alone and jointly (full run / --quick)
PAIRS, QUICK_PAIRS = 4, 1
SEED0 = 61000
NS = (1, 2, 4)
#: every how many boards are also fitted with four recordings
FOUR_EVERY = 4


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a binomial proportion k/n."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (float(mid - half), float(mid + half))


def _board(k: int, n: int = 4):
    """Board ``k``: its true values, sample rate and noise, and its first ``n`` recordings."""
    from kickflip.testing.synthetic import draw_values, synthetic_case

    rng = np.random.default_rng(SEED0 + k)
    values = draw_values(EFFECTS, rng, 0.0)
    fs = float(rng.choice([200.0, 250.0, 400.0]))
    noise = float(rng.uniform(0.15, 0.35))
    seeds = [SEED0 * 10 + 4 * k + i for i in range(n)]
    cases = [synthetic_case(s, EFFECTS, noise_dps=noise, fs_hz=fs, values=values) for s in seeds]
    return values, fs, noise, cases


def ns_of(k: int) -> tuple[int, ...]:
    """The numbers of recordings board ``k`` is fitted with: 1 and 2, and 4 on every `FOUR_EVERY`-th
    board (the machine's time: a fit of four recordings costs about twice one of two)."""
    return NS if k % FOUR_EVERY == 0 else NS[:2]


def measure_board(k: int, starts: int = 1) -> dict:
    """Board ``k`` fitted alone (each recording) and jointly (`ns_of`): the z-scores and standard
    errors of every shared parameter, the consistency checks and the times; or the failure."""
    from kickflip.planner.fit import FitSession
    from kickflip.planner.fit.joint import JointFitSession

    ns = ns_of(k)
    values, _, _, cases = _board(k, max(ns))
    sessions = [FitSession(c.recording, c.experiment, fit_flick_end=True) for c in cases]
    out: dict = {"board": k, "z": {n: {} for n in ns}, "se": {n: {} for n in ns}, "alone_se": {}}
    try:
        alone, t_alone, cpu_alone = [], [], []
        for s in sessions:  # each recording alone (kept: the joint fits start from them)
            t0, c0 = time.perf_counter(), time.process_time()
            alone.append(JointFitSession([s])._alone(0, EFFECTS, starts, {}))
            t_alone.append(time.perf_counter() - t0)
            cpu_alone.append(time.process_time() - c0)
        fits, t_joint, cpu_joint = {}, {}, {}
        for n in ns[1:]:
            t0, c0 = time.perf_counter(), time.process_time()
            fits[n] = JointFitSession(sessions[:n]).fit(EFFECTS, starts=starts)
            t_joint[n] = time.perf_counter() - t0
            cpu_joint[n] = time.process_time() - c0
    except Exception as exc:  # a failed fit is a result of the study: counted, not hidden
        return {"board": k, "failed": f"board {k}: {type(exc).__name__}: {exc}"}
    for name, truth in values.items():
        out["z"][1][name] = (alone[0].params[name] - truth) / alone[0].stderr[name]
        out["se"][1][name] = alone[0].stderr[name]
        out["alone_se"][name] = [a.stderr[name] for a in alone]
        for n in ns[1:]:
            out["z"][n][name] = (fits[n].params[name] - truth) / fits[n].stderr[name]
            out["se"][n][name] = fits[n].stderr[name]
    out["disagree"] = {n: bool(fits[n].consistency and not fits[n].consistency.agree) for n in ns[1:]}
    out["t_alone"], out["t_joint"] = t_alone, t_joint
    out["cpu_alone"], out["cpu_joint"] = cpu_alone, cpu_joint
    return out


def coverage_table(records: list[dict], starts: int = 1) -> str:
    """The coverage section from the boards' records (`measure_board`)."""
    failed = [r["failed"] for r in records if "failed" in r]
    ok = [r for r in records if "failed" not in r]
    draws = len(records)
    names = list(ok[0]["z"][1]) if ok else []

    def zs(n: int, m: str) -> np.ndarray:
        return np.abs(np.array([r["z"][n][m] for r in ok if n in r["z"]], float))

    def having(n: int) -> list[dict]:
        return [r for r in ok if n in r["z"]]

    first, last = min(r["board"] for r in records), max(r["board"] for r in records)
    lines = [
        f"{draws} boards (seeds {SEED0 + first}-{SEED0 + last}), each recorded 2 times (every {FOUR_EVERY}th "
        f"board 4 times), each recording with its own flick force "
        f"3.5-6 N and duration 25-40 ms per recording; one sample rate of 200/250/400 Hz and gyro noise "
        f"0.15-0.35 deg/s per board, 1 ms jitter and `millis()` stamps); effects {', '.join(EFFECTS)} "
        f"fitted with {starts} start(s) per recording, the flick end fitted per recording; the truth is the "
        "fitting model (half-sine flick force, piecewise-linear FSR record in the fit).",
        "",
        "| n recordings | truth within 2 SE (all parameters) | 95 % interval | "
        + " | ".join(f"`{n}`" for n in names)
        + " |",
        "|---|---|---|" + "---|" * len(names),
    ]
    for n in NS:
        allz = np.concatenate([zs(n, m) for m in names]) if names else np.zeros(0)
        k_in, tot = int(np.sum(allz <= 2)), len(allz)
        lo, hi = _wilson(k_in, tot)
        per = []
        for m in names:
            zz = zs(n, m)
            a, b = _wilson(int(np.sum(zz <= 2)), len(zz))
            per.append(f"{100 * np.mean(zz <= 2):.0f} % ({100 * a:.0f}-{100 * b:.0f})")
        lines.append(
            f"| {n} ({len(having(n))} boards) | {k_in}/{tot} = **{100 * k_in / max(tot, 1):.1f} %** | "
            f"{100 * lo:.1f}-{100 * hi:.1f} % | " + " | ".join(per) + " |"
        )
    lines += [
        "",
        "Per parameter: coverage and its 95 % Wilson interval over the boards.  Target 90-98 %.",
        "",
        "Standard error against the number of recordings (medians over the boards, 10-90 % range in "
        "brackets: the flicks of a board are not equally informative):",
        "",
        "| parameter | SE_1/SE_2 (sqrt 2 = 1.41) | SE_1/SE_4 (sqrt 4 = 2) | SE_2 / info. sum | "
        "SE_4 / info. sum |",
        "|---|---|---|---|---|",
    ]
    for m in names:
        cells = []
        ratio = {n: np.array([r["se"][1][m] / r["se"][n][m] for r in having(n)]) for n in NS[1:]}
        info = {
            n: np.array(
                [r["se"][n][m] / np.sum(1 / np.array(r["alone_se"][m][:n]) ** 2) ** -0.5 for r in having(n)]
            )
            for n in NS[1:]
        }
        for table in (ratio, info):
            for n in NS[1:]:
                v = table[n]
                cells.append(f"{np.median(v):.2f} ({np.percentile(v, 10):.2f}-{np.percentile(v, 90):.2f})")
        lines.append(f"| `{m}` | {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} |")
    t_alone = [t for r in ok for t in r["t_alone"]]
    t_joint = {n: [r["t_joint"][n] for r in having(n)] for n in NS[1:]}
    t_total = {n: [r["t_joint"][n] + sum(r["t_alone"][:n]) for r in having(n)] for n in NS[1:]}
    disagree = {n: sum(r["disagree"][n] for r in having(n)) for n in NS[1:]}
    med = statistics.median
    timed = [r for r in ok if "cpu_alone" in r]
    cpu = ""
    if timed:
        c_alone = med([t for r in timed for t in r["cpu_alone"]])
        c_joint = {
            n: med([r["cpu_joint"][n] for r in timed if n in r["cpu_joint"]] or [float("nan")])
            for n in NS[1:]
        }
        cpu = (
            f"; CPU time (this process, less dependent on the load): own fit {c_alone:.2f} s, joint "
            f"part {c_joint[2]:.2f} s (n = 2), {c_joint[4]:.2f} s (n = 4)"
        )
    lines += [
        "",
        "`info. sum`: the joint SE over `1/sqrt(sum_r 1/SE_r^2)` from the recordings fitted alone (1 if the "
        "information of the flicks adds up exactly).",
        "",
        f"- consistency check (likelihood ratio of the joint fit against the recordings alone, p < 1e-3 "
        f"warns): {disagree[2]}/{len(having(2))} boards warned with n = 2, {disagree[4]}/{len(having(4))} "
        "with n = 4 "
        "(every board is one board: expected about 0.1 %)",
        f"- time: one recording's own fit median {med(t_alone):.2f} s; the joint part (NLP build, solve, "
        f"covariance) median {med(t_joint[2]):.2f} s (n = 2), {med(t_joint[4]):.2f} s (n = 4); a joint fit "
        f"with its recordings' own fits {med(t_total[2]):.2f} s (n = 2), {med(t_total[4]):.2f} s (n = 4) "
        f"(wall clock){cpu}"
        if ok
        else "- time: no board fitted",
        f"- failed boards: {len(failed)}" + "".join(f"\n  - {f}" for f in failed),
    ]
    return "\n".join(lines)


def _coverage_section(quick: bool) -> str:
    draws = QUICK_DRAWS if quick else DRAWS
    records = []
    for k in range(draws):
        print(f"[benchmarks] joint: board {k + 1}/{draws}", file=sys.stderr, flush=True)
        records.append(measure_board(k))
    return coverage_table(records)


def _pairs_section(quick: bool) -> str:
    import kickflip
    from kickflip.testing.hidden_effects import another_flick, draw_case

    n_pairs = QUICK_PAIRS if quick else PAIRS
    rows = [
        "| case | alone: causes / not identifiable | time (s) | jointly with a longer flight: causes / not "
        "identifiable | time (s) |",
        "|---|---|---|---|---|",
    ]
    seed, done = 62000, 0
    while done < n_pairs and seed < 62000 + 50:
        seed += 1
        try:
            case = draw_case(seed, ("air_drag",), variant="roll_drag")
        except RuntimeError:
            continue
        second = another_flick(case, seed + 500)
        a = kickflip.RecordedFlip(case.recording, case.experiment, f"case {seed}")
        b = kickflip.RecordedFlip(second.recording, second.experiment, f"case {seed}, second flick")
        t0 = time.perf_counter()
        d1 = kickflip.diagnose(a)
        t1 = time.perf_counter() - t0
        t0 = time.perf_counter()
        d2 = kickflip.diagnose([a, b])
        t2 = time.perf_counter() - t0

        def said(d) -> str:
            pairs = "; ".join(" or ".join(c.effects) for c in d.not_identifiable) or "-"
            return f"{', '.join(d.causes) or 'none'} / {pairs}"

        rows.append(f"| {case.describe()} | {said(d1)} | {t1:.0f} | {said(d2)} | {t2:.0f} |")
        done += 1
    return (
        "Hidden roll drag on a short flight (the `roll_drag` variant: the right answer alone is air_drag, "
        "or 'not identifiable' with rebound), then jointly with a second flick of the same board "
        "(`another_flick`: new flick, free flight 0.36-0.44 s).  Every case drawn in order from seed "
        "62001 is listed.\n\n" + "\n".join(rows)
    )


def run(quick: bool = False) -> str:
    return (
        "### Coverage and standard errors against the number of recordings\n\n"
        + _coverage_section(quick)
        + "\n\n### A pair one recording cannot tell apart, diagnosed with a second flick\n\n"
        + _pairs_section(quick)
    )
