"""Forward selection of the causes of a misfit, over the effect library of spec section 5.

`diagnose(rec, exp, baseline)` fits the base model (force nuisances only) with
the calibration NLP (`planner.fit.FitSession`: one NLP per recording, every
effect set reuses it), then repeats:

1. stop if the current model's residual is at the noise floor
   (reduced chi-square <= ``rule.floor_chi2``);
2. fit the current model plus each remaining candidate (in parallel worker
   processes) and score each against the current model (`scoring.score`);
3. stop if no score exceeds ``rule.decisive_score``;
4. if the runner-up improves on the current model too and explains the data
   about as well as the best (explains ``rule.min_excess_fraction`` of the
   excess misfit, and their score difference on the best's scale,
   `scoring.rivalry`, is below ``rule.confound_margin``), fit both together: when the pair adds
   nothing decisive over the best alone, or their parameters come out strongly
   correlated while the joint fit explains no decisive share of what the best
   leaves, the two are *not identifiable from this recording*: neither is
   named a cause, the pair is reported with the measurement that separates
   them (`confounding.separating_measurement`), and the best stands in for it
   in the model of the later rounds; otherwise the best is accepted (and the
   runner-up gets its chance next round);
5. accept the best as the next cause.

After the forward rounds a backward check drops a cause that later ones made
redundant; a confounded pair is judged again on the final model (a stand-in
that loses to its rival there is swapped, and the backward check runs again).
The extended model (all causes) is fitted last; ``gain = 1 - extended/baseline``
from the RMS residuals.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from kickflip.dynamics.effects import EFFECTS, effect_param_names, registry
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.planner.diagnosis.confounding import separating_measurement
from kickflip.planner.diagnosis.phases import PhaseMisfit, phase_misfit
from kickflip.planner.diagnosis.scoring import FitStats, SelectionRule, fit_stats, rivalry, score

#: the library's candidates against each baseline (spec section 5); the paper model also lacks the
#: gyroscopic term
RIGID_CANDIDATES: tuple[str, ...] = tuple(n for n, e in EFFECTS.items() if "rigid" in e.models)
PAPER_CANDIDATES: tuple[str, ...] = tuple(n for n, e in EFFECTS.items() if "paper" in e.models)


def candidates_for(baseline: str) -> tuple[str, ...]:
    """Every registered effect that applies to the baseline model, in registry order."""
    if baseline not in ("rigid", "paper"):
        raise InputError(f"unknown baseline {baseline!r}; choose rigid or paper")
    return tuple(e.name for e in registry().for_model(baseline))


@dataclass(frozen=True)
class Candidate:
    """One candidate effect as tried: first added to the base model alone (``rms_dps``,
    ``score``, ``params``, ``stderr``), and its score in every selection round it took part in."""

    effect: str
    rms_dps: float
    score: float
    params: dict[str, float]
    stderr: dict[str, float]
    status: str
    round_scores: tuple[float, ...] = ()


@dataclass(frozen=True)
class Confounded:
    """Two effects this recording cannot tell apart, and what to collect to separate them.
    ``score_difference``: how much better the first explains the data, on its scale
    (`scoring.rivalry`); ``joint_score``: the pair over the first alone."""

    effects: tuple[str, str]
    collect: str
    rms_dps: dict[str, float]
    score_difference: float
    joint_score: float
    max_correlation: float


@dataclass(frozen=True)
class Round:
    """One selection round: the model it started from, every candidate's score and fit
    statistics (cost, reduced chi-square, lag-1 autocorrelation, free parameters), the decision."""

    reference: tuple[str, ...]
    scores: dict[str, float]
    chosen: str | None
    decision: str
    stats: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class Diagnosis:
    """What `diagnose` found (spec section 6 JSON via `to_json`)."""

    source: str
    baseline: str
    causes: tuple[str, ...]
    baseline_rms_dps: float
    extended_rms_dps: float
    noise_dps: float
    noise_per_axis_dps: tuple[float, float, float]
    candidates: tuple[Candidate, ...]
    not_identifiable: tuple[Confounded, ...]
    rounds: tuple[Round, ...]
    stop_reason: str
    base_misfit: PhaseMisfit
    extended_misfit: PhaseMisfit
    base_chi2: float
    extended_chi2: float
    extended_params: dict[str, float]
    extended_stderr: dict[str, float]
    rule: SelectionRule
    n_fits: int
    elapsed_s: float
    #: plot data: sample times, measured, base and extended rates (deg/s, sensor axes)
    time_s: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    measured_dps: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    base_dps: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    extended_dps: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    phases_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def gain(self) -> float:
        return 1.0 - self.extended_rms_dps / self.baseline_rms_dps if self.baseline_rms_dps > 0 else 0.0

    def to_json(self) -> dict:
        return {
            "source": self.source,
            "baseline": self.baseline,
            "baseline_rms_dps": self.baseline_rms_dps,
            "causes": list(self.causes),
            "extended_rms_dps": self.extended_rms_dps,
            "gain": self.gain,
            "noise_dps": self.noise_dps,
            "noise_per_axis_dps": list(self.noise_per_axis_dps),
            "candidates": [
                {
                    "effect": c.effect,
                    "rms_dps": c.rms_dps,
                    "score": c.score,
                    "round_scores": list(c.round_scores),
                    "params": c.params,
                    "stderr": c.stderr,
                    "status": c.status,
                }
                for c in self.candidates
            ],
            "not_identifiable": [
                {
                    "effects": list(c.effects),
                    "collect": c.collect,
                    "rms_dps": c.rms_dps,
                    "score_difference": c.score_difference,
                    "joint_score": c.joint_score,
                    "max_correlation": c.max_correlation,
                }
                for c in self.not_identifiable
            ],
            "rounds": [
                {
                    "reference": list(r.reference),
                    "scores": r.scores,
                    "chosen": r.chosen,
                    "decision": r.decision,
                    "stats": r.stats,
                }
                for r in self.rounds
            ],
            "stop_reason": self.stop_reason,
            "misfit": {"baseline": self.base_misfit.to_json(), "extended": self.extended_misfit.to_json()},
            "baseline_chi2": self.base_chi2,
            "extended_chi2": self.extended_chi2,
            "extended_params": self.extended_params,
            "extended_stderr": self.extended_stderr,
            "selection": {
                "score": "(cost_ref - cost)/phi - (k - k_ref) ln N, phi = max(1, chi2) (1+rho)/(1-rho)",
                "decisive_score": self.rule.decisive_score,
                "floor_chi2": self.rule.floor_chi2,
                "confound_margin": self.rule.confound_margin,
                "confound_test": (
                    "the best and a candidate with a positive score explaining min_excess_fraction of the "
                    "excess whose score difference on the best's scale phi is below confound_margin, and "
                    "whose joint fit adds nothing "
                    "decisive (or their parameters correlate above strong_correlation while the joint fit "
                    "explains no decisive share)"
                ),
                "min_excess_fraction": self.rule.min_excess_fraction,
                "strong_correlation": self.rule.strong_correlation,
            },
            "n_fits": self.n_fits,
            "elapsed_s": self.elapsed_s,
        }


# --------------------------------------------------------------------------- fitting many sets

_SESSION = None  # the session a forked worker inherits


def _fit_one(effects: tuple[str, ...]):
    try:
        # strict=False: a fit IPOPT did not prove optimal still has a consistent cost (its parameters
        # integrated in one piece), which is all the score needs; only a fit with no usable cost fails
        return _SESSION.fit(list(effects), strict=False)  # type: ignore[union-attr]
    except SolverError as exc:
        return exc


def _fit_many(session, sets: Sequence[tuple[str, ...]], workers: int) -> list:
    """Fit every effect set; a failed fit comes back as its `SolverError`."""
    global _SESSION
    _SESSION = session
    try:
        if workers <= 1 or len(sets) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
            return [_fit_one(s) for s in sets]
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(min(workers, len(sets))) as pool:
            return pool.map(_fit_one, list(sets), chunksize=1)
    finally:
        _SESSION = None


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


# --------------------------------------------------------------------------- the search


def _max_corr(result, a: str, b: str) -> float:
    names = list(result.correlation_names)
    ia = [names.index(n) for n in EFFECTS[a].param_names if n in names]
    ib = [names.index(n) for n in EFFECTS[b].param_names if n in names]
    if not ia or not ib:
        return 0.0
    c = np.asarray(result.correlation, float)[np.ix_(ia, ib)]
    c = c[np.isfinite(c)]
    return float(np.max(np.abs(c))) if c.size else 1.0


#: IPOPT iteration cap of the candidate fits.  Converged candidate fits take 7-20 Gauss-Newton
#: iterations; a candidate still iterating after 60 is far from its optimum, and its cost there
#: (consistent: its parameters integrated in one piece) only under-states its gain, which errs on
#: the side of naming no cause.  The calibration default (200) made one stuck candidate cost 30 s.
#: (Set through ``FitSession(ipopt=...)``, for this session only.)
CANDIDATE_MAX_ITER = 60


def _decisive(
    stats: dict[tuple[str, ...], FitStats],
    current: tuple[str, ...],
    c: str,
    score_c: float,
    rule: SelectionRule,
) -> bool:
    """Candidate ``c`` on top of ``current``: a decisive score, and a decisive share of the excess
    misfit of ``current`` (its cost above the noise expectation N - k) explained."""
    if not score_c > rule.decisive_score or current + (c,) not in stats:
        return False
    explained, excess = _excess_explained(stats, current, c)
    return explained >= rule.min_excess_fraction * excess


def _explains_most_far_from_floor(
    stats: dict[tuple[str, ...], FitStats],
    current: tuple[str, ...],
    c: str,
    score_c: float,
    rule: SelectionRule,
) -> bool:
    """Far above the noise floor (``rule.far_chi2``): candidate ``c`` has a positive score and
    explains ``rule.far_min_excess_fraction`` of the excess misfit of ``current`` (`SelectionRule`)."""
    if not (stats[current].chi2 > rule.far_chi2 and score_c > 0 and current + (c,) in stats):
        return False
    explained, excess = _excess_explained(stats, current, c)
    return explained >= rule.far_min_excess_fraction * excess


def _excess_explained(
    stats: dict[tuple[str, ...], FitStats], current: tuple[str, ...], c: str
) -> tuple[float, float]:
    """``(cost removed by adding c, excess misfit of current)``; the excess is the cost above the
    noise expectation N - k of ``current``."""
    ref = stats[current]
    return ref.cost - stats[current + (c,)].cost, ref.cost - (ref.n_residuals - ref.n_params)


def _key(current: tuple[str, ...], causes: list[str], results: dict) -> tuple[str, ...]:
    """The fitted model holding every cause (and any stand-ins), as a key of ``results``."""
    if current in results:
        return current
    return tuple(causes)


def diagnose(
    rec,
    exp: Experiment,
    baseline: str = "rigid",
    rule: SelectionRule | None = None,
    candidates: Sequence[str] | None = None,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
    session=None,
) -> Diagnosis:
    """Find which effects of the library the base model lacks on this recording (module doc)."""
    from kickflip.planner.fit import FitSession

    t_start = time.perf_counter()
    rule = rule or SelectionRule()
    say = progress or (lambda _m: None)
    cands = tuple(candidates) if candidates is not None else candidates_for(baseline)
    for c in cands:
        if baseline not in EFFECTS[c].models:
            raise InputError(f"effect {c!r} does not apply to baseline {baseline!r}")
    workers = default_workers() if workers is None else workers
    if session is None:
        say(f"diagnose: building the fit of {getattr(rec, 'source', 'the recording')} ({baseline} model)")
        session = FitSession(rec, exp, baseline, ipopt={"max_iter": CANDIDATE_MAX_ITER})
    sigma_dps = np.degrees(session.data.sigma_rps)
    say("diagnose: fitting the base model (force nuisances only)")
    # the base fit may stop at the iteration cap far from a good fit (the paper model on rigid-body
    # data): its cost is still consistent, and the candidates start from it
    base = session.base(strict=False)
    n_fits = 1
    stats: dict[tuple[str, ...], FitStats] = {(): fit_stats(base, sigma_dps)}
    results: dict[tuple[str, ...], object] = {(): base}
    say(f"diagnose: base model rms {base.rms_dps:.3f} deg/s, reduced chi-square {stats[()].chi2:.2f}")

    def fit_set(key: tuple[str, ...]) -> object:
        """The fit of the effect set ``key`` (fitted once, then kept with its statistics), or the
        exception its fit raised."""
        nonlocal n_fits
        if key in results:
            return results[key]
        r = _fit_many(session, [key], 1)[0]
        n_fits += 1
        if not isinstance(r, Exception):
            results[key] = r
            stats[key] = fit_stats(r, sigma_dps)
        return r

    current: tuple[str, ...] = ()
    causes: list[str] = []
    confounded: list[Confounded] = []
    rounds: list[Round] = []
    first: dict[str, object] = {}
    round_scores: dict[str, list[float]] = {c: [] for c in cands}
    dropped: set[str] = set()
    stop = "every candidate tried"
    while True:
        cur_stats = stats[current]
        if cur_stats.chi2 <= rule.floor_chi2:
            stop = (
                f"residual at the noise floor (reduced chi-square {cur_stats.chi2:.2f} <= {rule.floor_chi2})"
            )
            break
        remaining = [c for c in cands if c not in current and c not in dropped]
        if not remaining:
            break
        sets = [current + (c,) for c in remaining]
        say(f"diagnose: round {len(rounds) + 1}: trying {', '.join(remaining)}")
        fits = _fit_many(session, sets, workers)
        n_fits += len(sets)
        scores: dict[str, float] = {}
        for c, s, r in zip(remaining, sets, fits, strict=True):
            if isinstance(r, Exception):
                scores[c] = float("-inf")
                if not current:
                    first[c] = r
                continue
            results[s] = r
            stats[s] = fit_stats(r, sigma_dps)
            scores[c] = score(cur_stats, stats[s], rule)
            if not current:
                first[c] = r
        round_stats = {}
        for c, s in zip(remaining, sets, strict=True):
            round_scores[c].append(scores[c])
            if s in stats:
                st = stats[s]
                round_stats[c] = {"cost": st.cost, "chi2": st.chi2, "rho": st.rho, "n_params": st.n_params}
        round_stats["<reference>"] = {
            "cost": cur_stats.cost,
            "chi2": cur_stats.chi2,
            "rho": cur_stats.rho,
            "n_params": cur_stats.n_params,
        }
        # a candidate that cannot lower even the plain BIC (raw cost, no model-error scaling) now
        # will not later either: it is not refitted in later rounds (saves fits, changes no decision
        # unless a later cause makes it relevant, which a plain-BIC loss here makes implausible)
        # A fit left at the reference (no start moved it: its effect held at neutral, e.g. a force
        # lag or table release whose start sat in a flat spot of the cost while another cause
        # dominated the misfit) is no evidence against it: it is tried again next round
        for c, s in zip(remaining, sets, strict=True):
            if s in stats and stats[s].cost >= cur_stats.cost * (1 - 1e-9):
                continue
            if s not in stats or cur_stats.cost - stats[s].cost <= (
                stats[s].n_params - cur_stats.n_params
            ) * np.log(stats[s].n_residuals):
                dropped.add(c)
        order = sorted(remaining, key=lambda c: scores[c], reverse=True)
        best = order[0]
        say(
            "diagnose:   scores " + ", ".join(f"{c} {scores[c]:.1f}" for c in order if np.isfinite(scores[c]))
        )

        decisive = _decisive(stats, current, best, scores[best], rule)
        far = not decisive and _explains_most_far_from_floor(stats, current, best, scores[best], rule)
        if not (far or decisive):
            rounds.append(Round(current, scores, None, "no candidate improves decisively", round_stats))
            stop = (
                f"no candidate improves the score by more than {rule.decisive_score:g} while explaining "
                f"{100 * rule.min_excess_fraction:.0f} % of the excess misfit"
            )
            break
        rivals = [
            c
            for c in order[1:]
            # a rival need not be decisive on its own: it explains the data about as well as the
            # best (the best's score, 10.2, and a rival's, 9.9, straddle the threshold: picking the
            # best would be picking at random); it must improve on the reference at all
            if current + (c,) in stats
            and scores[c] > 0
            and _excess_explained(stats, current, c)[0]
            >= rule.min_excess_fraction * _excess_explained(stats, current, c)[1]
            and rivalry(stats[current + (best,)], stats[current + (c,)], rule) < rule.confound_margin
        ]
        decision = "accepted"
        if far:
            explained, excess = _excess_explained(stats, current, best)
            share = explained / excess
            decision = (
                f"accepted far above the noise floor (reduced chi-square {stats[current].chi2:.0f} > "
                f"{rule.far_chi2:g}): explains {100 * share:.0f} % of the excess misfit"
            )
            say(f"diagnose:   {best}: {decision}")
        if rivals:
            rival = rivals[0]
            pair = current + (best, rival)
            say(f"diagnose:   {best} and {rival} score alike; fitting both")
            joint = fit_set(pair)
            if isinstance(joint, Exception):
                joint_score, corr = float("-inf"), 1.0
            else:
                joint_score = score(stats[current + (best,)], stats[pair], rule)
                corr = _max_corr(joint, best, rival)
            # strongly correlated parameters make the pair interchangeable only when the joint fit
            # does not explain a decisive share of what the best leaves: when the data demand both
            # (seed 100007: both sensor errors hidden, joint score 3764), both act
            both_needed = not isinstance(joint, Exception) and _decisive(
                stats, current + (best,), rival, joint_score, rule
            )
            if joint_score <= rule.decisive_score or (corr >= rule.strong_correlation and not both_needed):
                info = Confounded(
                    effects=(best, rival),
                    collect=separating_measurement(best, rival),
                    rms_dps={
                        best: float(results[current + (best,)].rms_dps),
                        rival: float(results[current + (rival,)].rms_dps),
                    },
                    score_difference=rivalry(stats[current + (best,)], stats[current + (rival,)], rule),
                    joint_score=float(joint_score),
                    max_correlation=float(corr),
                )
                confounded.append(info)
                say(
                    f"diagnose:   not identifiable from this recording: {best} or {rival}; "
                    f"to separate them, collect {info.collect}"
                )
                rounds.append(
                    Round(current, scores, None, f"not identifiable: {best} / {rival}", round_stats)
                )
                # the best stands in for the pair in later rounds (it is not named a cause)
                current = current + (best,)
                cands = tuple(c for c in cands if c != rival)
                continue
            decision = f"accepted ({rival} adds {joint_score:.1f} on top: both kept for later rounds)"
        causes.append(best)
        current = current + (best,)
        rounds.append(Round(current[:-1], scores, best, decision, round_stats))
        say(f"diagnose:   cause {len(causes)}: {best} (score {scores[best]:.1f})")

    def backward() -> None:
        """Backward check: a cause that a later one made redundant (its removal costs nothing
        decisive) is dropped, the least needed first."""
        nonlocal current
        while len(causes) >= 2:
            keep_scores = {}
            full = _key(current, causes, results)
            for c in causes:
                without = tuple(x for x in full if x != c)
                if isinstance(fit_set(without), Exception):
                    continue
                keep_scores[c] = score(stats[without], stats[full], rule)
            if not keep_scores:
                break
            weakest = min(keep_scores, key=keep_scores.get)
            if keep_scores[weakest] > rule.decisive_score:
                break
            kept = keep_scores[weakest]
            say(f"diagnose:   {weakest} is redundant next to the other causes (score {kept:.1f})")
            causes.remove(weakest)
            current = tuple(x for x in full if x != weakest)
            rounds.append(Round(full, keep_scores, None, f"removed {weakest}: redundant"))

    backward()

    # a confounded pair judged while another cause still dominated the misfit is judged again on
    # the final model (stand-in plus the later causes): when swapping the stand-in for its rival
    # now costs more than the confounding margin, the better of the two is a cause after all
    for info in list(confounded):
        best, rival = info.effects
        full = _key(current, causes, results)
        if best not in full or len(full) < 2 or rival in full:
            continue
        swapped = tuple(rival if x == best else x for x in full)
        if isinstance(fit_set(swapped), Exception):
            continue
        diff = score(stats[swapped], stats[full], rule)
        winner, winner_key = (best, full) if diff > 0 else (rival, swapped)
        if abs(diff) < rule.confound_margin or stats[winner_key].chi2 > rule.floor_chi2:
            continue
        confounded.remove(info)
        causes.insert(0, winner)
        current = winner_key
        rounds.append(
            Round(full, {best: diff, rival: -diff}, winner, f"separated on the final model: {winner}")
        )
        say(
            f"diagnose:   on the final model {winner} beats "
            f"{best if winner == rival else rival} by {abs(diff):.1f}"
        )
        # a cause accepted while the stand-in held the wrong one of the pair may have soaked up
        # what the stand-in could not explain: with the winner in, it is checked again
        backward()

    final = tuple(causes)
    if final not in results:
        say(f"diagnose: fitting the extended model ({', '.join(final)})")
        r = fit_set(final)
        if isinstance(r, Exception):
            raise r
    ext = results[final]
    ev = session.events
    noise = np.asarray(base.noise_dps, float)
    # free flight starts when the board leaves every contact: the toe (events) and, when the
    # table edge is a cause, its fitted release time
    flight_s = float(ev.flight_start_s)
    release = ext.params.get("table_contact.release_s")
    if release is not None and np.isfinite(release) and release > flight_s:
        flight_s = float(release)
    misfit_base = phase_misfit(
        base.time_s, base.fitted_dps - base.measured_dps, noise, ev.flick_start_s, ev.flick_end_s, flight_s
    )
    misfit_ext = phase_misfit(
        ext.time_s, ext.fitted_dps - ext.measured_dps, noise, ev.flick_start_s, ev.flick_end_s, flight_s
    )
    cand_out = []
    for c in candidates_for(baseline) if candidates is None else tuple(candidates):
        r = first.get(c)
        if r is None or isinstance(r, Exception):
            cand_out.append(
                Candidate(
                    c,
                    float("nan"),
                    float("-inf"),
                    {},
                    {},
                    "failed" if r is not None else "not tried",
                    tuple(round_scores.get(c, ())),
                )
            )
            continue
        names = effect_param_names([c])
        cand_out.append(
            Candidate(
                effect=c,
                rms_dps=float(r.rms_dps),
                score=float(round_scores[c][0]) if round_scores.get(c) else float("nan"),
                params={k: float(r.params[k]) for k in names if k in r.params},
                stderr={k: float(r.stderr[k]) for k in names if k in r.stderr},
                status=str(r.status),
                round_scores=tuple(round_scores.get(c, ())),
            )
        )
    ext_names = effect_param_names(final)
    return Diagnosis(
        source=str(getattr(rec, "source", "")),
        baseline=baseline,
        causes=final,
        baseline_rms_dps=float(base.rms_dps),
        extended_rms_dps=float(ext.rms_dps),
        noise_dps=float(np.sqrt(np.mean(noise**2))),
        noise_per_axis_dps=tuple(float(v) for v in noise),
        candidates=tuple(cand_out),
        not_identifiable=tuple(confounded),
        rounds=tuple(rounds),
        stop_reason=stop,
        base_misfit=misfit_base,
        extended_misfit=misfit_ext,
        base_chi2=stats[()].chi2,
        extended_chi2=stats[final].chi2,
        extended_params={k: float(ext.params[k]) for k in ext.params if k in ext_names or "." in k},
        extended_stderr={k: float(ext.stderr[k]) for k in ext.stderr},
        rule=rule,
        n_fits=n_fits,
        elapsed_s=time.perf_counter() - t_start,
        time_s=np.asarray(base.time_s),
        measured_dps=np.asarray(base.measured_dps),
        base_dps=np.asarray(base.fitted_dps),
        extended_dps=np.asarray(ext.fitted_dps),
        phases_s=(float(ev.flick_start_s), float(ev.flick_end_s), flight_s),
    )
