"""Fits to the noise floor: hidden cases fitted with exactly the right effects.

Fresh seeded cases from `kickflip.testing.hidden_effects` (seeds disjoint from the tests' and
the diagnosis study's): one hidden effect or a pair, sizes, flicks and sample rates drawn at
random, half of them with a smooth-onset flick pulse (`hidden_truth.SMOOTH_PULSE_SHAPES`), and a
share with the table edge holding the pitch through the flick and releasing the board 10-50 ms
after it (`draw_case(variant="late_release")`, what a real table does).  Each recording is fitted
through the public API (`kickflip.fit`) with exactly its hidden effects.

The residual is the weighted RMS in units of each sample's noise, ``sqrt(chi2)`` (the fit's
reduced chi-square: the gyro's rest noise combined with the millisecond time stamp's uncertainty
times the rate's slope, as the fit weighs the samples); a fit at the noise floor has 1.  The
unweighted RMS over the rest noise is listed too: in the flick, the time stamps alone put it
several times above 1 whatever the model.
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

TITLE = "Fitting: hidden cases with the right effects reach the noise floor (kickflip fit)"

#: first seed of the study's cases (tests use seeds below 1000, the diagnosis study 100 000 on;
#: the fit was developed on the cases from 300 000, so the study draws fresh ones)
SEED0 = 310_000
#: the misfit's phases: the flick, the first 50 ms after it (a table's late release), the flight
PHASES = ("flick", "50 ms after", "flight")
#: cases of a full run and of a quick one
N_FULL, N_QUICK = 80, 6
#: a fit reaches the noise floor when its weighted residual is at most this many times the noise
FLOOR_X_NOISE = 1.5
#: share of the cases whose table contact releases late (after the flick), of single effects and of pairs
SHARES = {"late_release": 0.3, "single": 0.4, "pair": 0.3}


@dataclass(frozen=True)
class Outcome:
    """One case: what was hidden and how well the right effects fit it."""

    seed: int
    effects: tuple[str, ...]
    variant: str | None
    shape: str
    fs_hz: float
    #: weighted residual, sqrt(reduced chi-square) (1 = the noise)
    ratio: float
    #: unweighted RMS over the rest noise
    rms_over_rest_noise: float
    #: the late release after the flick end, truth and fit, ms (None without table contact)
    release_after_end_ms: tuple[float, float] | None
    status: str
    time_s: float
    #: share of the weighted misfit (chi-square) on the x, y, z rates and in each of `PHASES`
    share_axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    share_phase: tuple[float, float, float] = (0.0, 0.0, 0.0)


def plan_cases(n: int, seed0: int = SEED0) -> list[tuple[int, tuple[str, ...], str | None, str]]:
    """(seed, hidden effects, variant, pulse family) of ``n`` cases, drawn from ``seed0``."""
    from kickflip.testing.hidden_effects import HIDEABLE

    rng = np.random.default_rng(seed0)
    kinds = list(SHARES)
    out = []
    for i in range(n):
        kind = kinds[int(rng.choice(len(kinds), p=list(SHARES.values())))]
        pulse = "smooth" if rng.random() < 0.5 else "any"
        if kind == "late_release":
            others = [e for e in HIDEABLE if e != "table_contact"]
            extra = (others[int(rng.integers(len(others)))],) if rng.random() < 0.5 else ()
            effects, variant = tuple(sorted(("table_contact", *extra))), "late_release"
        else:
            k = 1 if kind == "single" else 2
            effects, variant = tuple(sorted(str(e) for e in rng.choice(HIDEABLE, k, replace=False))), None
        out.append((seed0 + 1 + i, effects, variant, pulse))
    return out


def measure(seed: int, effects: tuple[str, ...], variant: str | None, pulse: str) -> Outcome:
    """Draw one case and fit it with its hidden effects through `kickflip.fit`."""
    import kickflip
    from kickflip.testing.hidden_effects import draw_case

    case = draw_case(seed, effects, variant=variant, pulse=pulse)
    flip = kickflip.RecordedFlip(case.recording, case.experiment, f"case-{seed}")
    t = time.perf_counter()
    cal = kickflip.fit(flip, case.effects, strict=False)
    elapsed = time.perf_counter() - t
    fit = cal.fit
    rest = float(np.sqrt(np.mean(np.square(fit.noise_dps))))
    release = None
    if case.truth.table_release_s is not None:
        end = case.flick.end_s
        release = (
            1e3 * (case.truth.table_release_s - end),
            1e3 * (fit.params["table_contact.release_s"] - end),
        )
    r2 = np.square((fit.fitted_dps - fit.measured_dps) / fit.sigma_dps)
    t, f = fit.time_s, case.flick
    phase = np.select([t <= f.end_s, t <= f.end_s + 0.05], [0, 1], 2)
    total = max(float(r2.sum()), 1e-300)
    return Outcome(
        seed=seed,
        effects=case.effects,
        variant=variant,
        shape=case.flick.shape,
        fs_hz=case.fs_hz,
        ratio=float(np.sqrt(fit.chi2)),
        rms_over_rest_noise=fit.rms_dps / rest,
        release_after_end_ms=release,
        status=fit.status,
        time_s=elapsed,
        share_axis=tuple(float(v) / total for v in r2.sum(axis=0)),
        share_phase=tuple(float(r2[phase == k].sum()) / total for k in range(len(PHASES))),
    )


def _share(xs: list[Outcome]) -> str:
    ok = sum(o.ratio <= FLOOR_X_NOISE for o in xs)
    return f"{ok}/{len(xs)} = {100 * ok / len(xs):.0f} %"


def _quantiles(v: np.ndarray) -> str:
    q = np.quantile(v, [0.5, 0.9, 0.95])
    return f"{q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f} / {v.max():.2f}"


def summarise(outcomes: list[Outcome]) -> str:
    """The study's tables: share at the floor, distribution, per effect and per kind of case."""
    ratios = np.array([o.ratio for o in outcomes])
    lines = [
        f"{len(outcomes)} cases (seeds {outcomes[0].seed}-{outcomes[-1].seed}), fitted through "
        "`kickflip.fit` with exactly the hidden effects (1 start).",
        "",
        f"- weighted residual <= {FLOOR_X_NOISE} x noise: **{_share(outcomes)}** (target >= 95 %)",
        f"- weighted residual / noise, median / 90 % / 95 % / max: {_quantiles(ratios)}",
        "- unweighted RMS / rest noise, median / 90 % / max: "
        + " / ".join(
            f"{v:.1f}"
            for v in (
                *np.quantile([o.rms_over_rest_noise for o in outcomes], [0.5, 0.9]),
                max(o.rms_over_rest_noise for o in outcomes),
            )
        ),
        f"- fit time (s), median / max: {np.median([o.time_s for o in outcomes]):.1f} / "
        f"{max(o.time_s for o in outcomes):.1f} (build of the NLP, base fit and the fit)",
        "",
        "| cases with | n | <= 1.5x noise | median | max |",
        "|---|---|---|---|---|",
    ]
    groups: dict[str, list[Outcome]] = defaultdict(list)
    for o in outcomes:
        for e in o.effects:
            groups[e].append(o)
        groups["late table release" if o.variant == "late_release" else "other"].append(o)
        groups["smooth pulse" if o.shape in ("raised_cosine", "gamma") else "other pulse"].append(o)
        groups["pairs" if len(o.effects) == 2 else "single effects"].append(o)
    for name in sorted(groups, key=lambda g: (g in ("other", "other pulse", "pairs", "single effects"), g)):
        xs = groups[name]
        r = np.array([o.ratio for o in xs])
        lines.append(f"| {name} | {len(xs)} | {_share(xs)} | {np.median(r):.2f} | {r.max():.2f} |")
    worst = sorted(outcomes, key=lambda o: -o.ratio)[:8]
    lines += [
        "",
        "Worst cases:",
        "",
        "| seed | effects | pulse | Hz | residual / noise | release after end truth / fit (ms) "
        "| misfit on x / y / z | in flick / 50 ms after / flight | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for o in worst:
        rel = "" if o.release_after_end_ms is None else "{:+.1f} / {:+.1f}".format(*o.release_after_end_ms)
        axes = " / ".join(f"{100 * v:.0f} %" for v in o.share_axis)
        phases = " / ".join(f"{100 * v:.0f} %" for v in o.share_phase)
        lines.append(
            f"| {o.seed} | {', '.join(o.effects)} | {o.shape} | {o.fs_hz:.0f} | {o.ratio:.2f} | {rel} "
            f"| {axes} | {phases} | {o.status} |"
        )
    return "\n".join(lines)


def run(quick: bool) -> str:
    outcomes = []
    plan = plan_cases(N_QUICK if quick else N_FULL)
    for i, (seed, effects, variant, pulse) in enumerate(plan):
        o = measure(seed, effects, variant, pulse)
        outcomes.append(o)
        print(
            f"[fitting] {i + 1}/{len(plan)} seed {seed} {', '.join(effects)} ({variant or 'drawn sizes'}, "
            f"{o.shape}): {o.ratio:.2f} x noise, {o.time_s:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    return summarise(outcomes)
