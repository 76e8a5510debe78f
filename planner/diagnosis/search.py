"""Forward selection of the causes of a misfit, over the effect library of spec section 5.

`diagnose(rec, exp, baseline)` fits the base model (force nuisances only) with
the calibration NLP (`planner.fit.FitSession`: one NLP per recording, every
effect set reuses it), then repeats:

1. stop if the current model's residual is at the noise floor
   (reduced chi-square <= ``rule.floor_chi2``), after trying on top the
   candidates of the round that accepted the last cause which had, alone,
   explained nearly all of that round's excess too
   (`DiagnosisSearch.floor_rival`; `scoring` docstring, "The floor");
2. fit the current model plus each remaining candidate (in parallel worker
   processes) and score each against the current model (`scoring.score`);
3. stop if no score exceeds the round's threshold, ``rule.threshold(m)``:
   ``decisive_score`` plus ``2 ln m`` for the ``m`` candidates the round
   chooses from (the library's size counted: `scoring` module docstring),
   unless the round is stuck above the noise floor (``rule.floor_chi2``)
   with candidates that each explain a share of the excess: then the most
   explaining of them are fitted in pairs and the best pair is accepted when
   it scores above ``rule.pair_threshold(m)`` (``2 ln C(m, 2)`` for the pairs
   of the family) and each of the two is needed next to the other
   (`DiagnosisSearch.pair_round`; `scoring` docstring, "Pairs");
4. if the runner-up improves on the current model too and explains the data
   about as well as the best (explains ``rule.min_excess_fraction`` of the
   excess misfit, and their score difference on the best's scale,
   `scoring.rivalry`, is below ``rule.confound_margin``, or the gap of their
   excess misfits is within ``rule.separation_z`` of its noise standard
   deviation, `_separation`), fit both together (again from the two
   fits' values when that fit costs more than the better of them, and with
   the forms of their effects chosen next to each other: `_fit_joint`): when
   the pair adds nothing decisive over the best alone, or their parameters come out strongly
   correlated while the joint fit explains no decisive share of what the best
   leaves, the two are *not identifiable from this recording*: neither is
   named a cause, the pair is reported with the measurement that separates
   them (`confounding.separating_measurement`), and the best stands in for it
   in the model of the later rounds; otherwise the best is accepted (and the
   runner-up gets its chance next round);
5. accept the best as the next cause.

After the forward rounds a backward check drops a cause that later ones made
redundant (a cause is kept when it adds more than the forward threshold of the
round that would add it back, against the others refitted from the full
model's values: `DiagnosisSearch.refit_from`); a confounded pair is judged again
on the final model (a stand-in that loses to its rival there is swapped, and the
backward check runs again), and a pair whose stand-in is no cause is withdrawn
when neither of the two adds decisively to the final model
(`DiagnosisSearch.withdraw_unneeded_confounded`).

Then look-alikes (`DiagnosisSearch.swap_look_alikes`): the greedy order can
accept first a candidate that resembles a true cause and, with it in, another
true one; the model then sits at the noise floor with the look-alike in the
true cause's place, and the true cause adds nothing decisive on top of it.  Each
cause is tried replaced by each candidate not in the model (the same number of
causes: no further cause is named, so the library's size enters through the
backward check the swapped model must pass, as above; every candidate the
search has not ruled out by the plain BIC, `_drop_hopeless`: a cause's signal is
in the data from the first round on); the best such model
replaces the current one when its quasi-BIC is lower (`scoring.rivalry` > 0, on
the scale of the one with the lower cost), and the backward check runs again.
The swapped models are fitted from the current model's values, and the best
`SWAP_REFITS` of them again afresh (forms chosen again, the library's starts:
values fitted beside the look-alike can hold the true cause's partner away
from its optimum).  A model of two causes whose cost still fails the
chi-square test of white noise then has both replaced at once by the best
other pair when that is better by ``rule.confound_margin``
(`DiagnosisSearch.swap_pair`: the greedy order can take a wrong first cause
and a wrong second one that, with it, gets near the floor).  A refit from a
model's values keeps that model's forms (`DiagnosisSearch.refit_from`).

The extended model (all causes) is fitted last; ``gain = 1 - extended/baseline``
from the RMS residuals.  A cause accepted only far above the noise floor (step 3's
``rule.far_chi2`` branch, not decisive) is not named when the extended model stays far
above the floor; what the extended model leaves is described by
`planner.diagnosis.unexplained` (the Diagnosis's ``unexplained``).

`DiagnosisSearch` holds the state of one diagnosis (the fits by effect set, the
rounds, the causes) with one method per step; the fits are made in this process
or in worker processes (`planner.diagnosis.workers`), and a failed fit is a
recorded outcome with its reason.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import chdtri

from kickflip.dynamics.effect_library import BUILTIN_EFFECTS
from kickflip.dynamics.effects import EFFECTS, effect_param_names, registry
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.planner.diagnosis.confounding import separating_measurement
from kickflip.planner.diagnosis.phases import PhaseMisfit, phase_misfit
from kickflip.planner.diagnosis.scoring import FitStats, SelectionRule, fit_stats, rivalry, score
from kickflip.planner.diagnosis.workers import (
    FitOutcome,
    FormHint,
    LocalFits,
    SessionRecipe,
    WorkerFits,
    available_cpus,
)
from kickflip.planner.fit.covariance import IDENT_RTOL

#: the library's candidates against each baseline (spec section 5); the paper model also lacks the
#: gyroscopic term
RIGID_CANDIDATES: tuple[str, ...] = tuple(
    n for n, e in EFFECTS.items() if "rigid" in e.models and e.candidate and "lab" in e.applies_to
)
PAPER_CANDIDATES: tuple[str, ...] = tuple(
    n for n, e in EFFECTS.items() if "paper" in e.models and e.candidate and "lab" in e.applies_to
)


def candidates_for(baseline: str, setting: str = "lab") -> tuple[str, ...]:
    """The candidates of a diagnosis against ``baseline``: every registered candidate effect
    (`Effect.candidate`) that applies to the baseline model and to recordings of ``setting``
    (``"lab"``: a flip off the table with a force sensor; ``"street"``: one trick of a street
    session; `Effect.applies_to`), in registry order.

    Effects on the accelerometer's prediction (channel ``"accelerometer"``: the lever arm) are never
    candidates: the fits use the gyro rates only, which they do not change."""
    if baseline not in ("rigid", "paper"):
        raise InputError(f"unknown baseline {baseline!r}; choose rigid or paper")
    return tuple(
        e.name
        for e in registry().for_setting(baseline, setting)
        if e.candidate and e.channel != "accelerometer"
    )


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
    #: the score a candidate had to exceed (`SelectionRule.threshold`; NaN: not a forward round)
    threshold: float = float("nan")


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
    #: the fitted form of each cause with several forms (`Effect.forms`), e.g. ``{"rebound":
    #: "ringing, 38 Hz, decay 12 1/s"}``
    forms: dict[str, str] = field(default_factory=dict)
    #: what the extended model leaves unexplained (`planner.diagnosis.unexplained`); None: not analysed
    unexplained: object = None

    def named_causes(self) -> list[str]:
        """The causes, each with its form when it has several (``"rebound (ringing, 38 Hz, ...)"``)."""
        return [f"{c} ({self.forms[c]})" if self.forms.get(c) else c for c in self.causes]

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
                    "threshold": r.threshold,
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
                "threshold": "decisive_score + 2 library_weight ln m, m the candidates a round chooses from",
                "library_weight": self.rule.library_weight,
                "pair_threshold": (
                    "decisive_score + 2 library_weight ln C(m, 2): a pair of candidates fitted together when "
                    "a round is stuck above floor_chi2"
                ),
                "far_chi2": self.rule.far_chi2,
                "pair_candidates": self.rule.pair_candidates,
                "pair_min_excess_fraction": self.rule.pair_min_excess_fraction,
                "floor_chi2": self.rule.floor_chi2,
                "floor_rival_fraction": self.rule.floor_rival_fraction,
                "floor_rival_level": self.rule.floor_rival_level,
                "confound_margin": self.rule.confound_margin,
                "separation_z": self.rule.separation_z,
                "confound_test": (
                    "the best and a candidate with a positive score explaining min_excess_fraction of the "
                    "excess whose score difference on the best's scale phi is below confound_margin (or "
                    "whose excess misfits differ by less than separation_z noise standard "
                    "deviations of that difference), and whose joint fit adds nothing "
                    "decisive (or their parameters correlate above strong_correlation while the joint fit "
                    "explains no decisive share)"
                ),
                "min_excess_fraction": self.rule.min_excess_fraction,
                "strong_correlation": self.rule.strong_correlation,
            },
            "n_fits": self.n_fits,
            "elapsed_s": self.elapsed_s,
            "forms": dict(self.forms),
            **({} if self.unexplained is None else {"unexplained": self.unexplained.to_json()}),
        }


#: swapped models (`DiagnosisSearch.swap_look_alikes`) fitted again afresh, the best first
SWAP_REFITS = 3


def default_workers(n_candidates: int) -> int:
    """Processes fitting the candidates (this one and the rest worker processes): one per CPU this
    process may run on (`workers.available_cpus`, its affinity mask: a property of the machine, not
    of its load), at most one per candidate.  A caller that runs diagnoses side by side, one per
    CPU (the diagnosis study), asks for one each (``workers=1``)."""
    return max(1, min(available_cpus(), n_candidates))


# --------------------------------------------------------------------------- the search


def _max_corr(result, a: str, b: str) -> float:
    """The largest |correlation| between a parameter of ``a`` and one of ``b`` in the joint fit
    ``result``.  When none is finite (each of them trades off against another parameter, which
    may be a force nuisance: a force lag against the record's shift, an inertia scale against the
    record's scale), their correlation with the base model's nuisances held (`_held_nuisances`);
    NaN when that is not determined either."""
    names = list(result.correlation_names)
    ia = [names.index(n) for n in EFFECTS[a].param_names if n in names]
    ib = [names.index(n) for n in EFFECTS[b].param_names if n in names]
    if not ia or not ib:
        return 0.0
    c = np.asarray(result.correlation, float)[np.ix_(ia, ib)]
    c = c[np.isfinite(c)]
    if c.size:
        return float(np.max(np.abs(c)))
    # no finite correlation: with the nuisances held, the pair's own correlation; a parameter the
    # fit leaves undetermined even then (its correlations NaN) measures no trade-off between the
    # two, and is no evidence of one
    held = _held_nuisances(result, ia + ib)
    return float(np.max(np.abs(held[: len(ia), len(ia) :]))) if held is not None else float("nan")


def _separation(a: FitStats, b: FitStats, fitted_a_dps, fitted_b_dps, sigma_dps: np.ndarray) -> float:
    """How far beyond the measurement noise fit ``a`` explains the data better than fit ``b`` (two
    candidates on one reference; their fit statistics and fitted rates), in standard deviations:
    the difference of their excess misfits (cost above its noise expectation N - k) over its noise
    standard deviation.

    With white noise of the weights' sigma, the costs of two fits whose fitted rates differ by ``d``
    (weighted by sigma) differ by ``|d|^2 + 2 d.e`` around their expectations: a standard deviation of
    ``2 |d|``, whichever of the two is nearer the truth (the non-nested comparison of Vuong, 1989,
    Econometrica 57:307, with the noise known).  A difference within a few of these is what the
    noise alone could have made."""
    d = (np.asarray(fitted_a_dps) - np.asarray(fitted_b_dps)) / np.asarray(sigma_dps)
    spread = 2.0 * float(np.linalg.norm(d))
    gap = (b.cost - (b.n_residuals - b.n_params)) - (a.cost - (a.n_residuals - a.n_params))
    return float(gap / spread) if spread > 0 else 0.0


def _held_nuisances(result, idx: list[int]) -> np.ndarray | None:
    """The correlation matrix of the parameters ``idx`` (of ``result.correlation_names``) with every
    other free parameter held: from the sub-block of the fit's information (`FitResult.information`)
    over them.  None when that sub-block has a direction the recording does not determine (relative
    eigenvalue below `IDENT_RTOL`, as the covariance judges): then the parameters trade off among
    themselves, not only against the held ones (or the fit has no information)."""
    info = getattr(result, "information", None)
    if info is None or not idx:
        return None
    sub = np.asarray(info, float)[np.ix_(idx, idx)]
    d = np.sqrt(np.clip(np.diag(sub), 0.0, None))
    if np.any(d <= 1e-12 * max(float(d.max()), 1e-300)):
        return None
    unit = sub / np.outer(d, d)
    evals = np.linalg.eigvalsh(unit)
    if evals.min() < IDENT_RTOL * evals.max():
        return None
    cov = np.linalg.inv(unit)
    sd = np.sqrt(np.diag(cov))
    return cov / np.outer(sd, sd)


def _determined(result, effect: str, beside: Sequence[str] = ()) -> bool:
    """Whether the fit ``result`` determines any parameter of ``effect`` (a finite standard error):
    a fit whose every parameter of the effect has an infinite one trades it against another effect
    (or holds it at a bound), which is no evidence for it.

    An infinite standard error can come from a trade-off with a base-model nuisance alone (a
    force lag is a shift of the force record, a uniform inertia scale the inverse of the record's
    scale): the recording then still determines the effect apart from the other effects
    ``beside`` it in the fit.  So an effect is also determined when, with the nuisances held, its
    parameters add a direction of the information (`FitResult.information`) to those of the
    effects ``beside`` it (its rank grows; the same relative tolerance `IDENT_RTOL` as the
    covariance)."""
    se = [float(result.stderr.get(n, np.inf)) for n in EFFECTS[effect].param_names if n in result.params]
    if any(np.isfinite(v) and v > 0 for v in se):
        return True
    info = getattr(result, "information", None)
    if info is None:
        return False
    names = list(result.correlation_names)
    own = [names.index(n) for n in EFFECTS[effect].param_names if n in names]
    rest = [names.index(n) for o in beside if o != effect for n in EFFECTS[o].param_names if n in names]
    return bool(own) and _rank(np.asarray(info, float), own + rest) > _rank(np.asarray(info, float), rest)


def _adds_direction(result, effect: str) -> bool:
    """Whether the parameters of ``effect`` add a direction the recording determines to the other
    free parameters of the fit ``result`` (nuisances included: the rank of its information grows);
    True when the fit has no information to tell."""
    info = getattr(result, "information", None)
    if info is None:
        return True
    names = list(result.correlation_names)
    own = {names.index(n) for n in EFFECTS[effect].param_names if n in names}
    rest = [i for i in range(len(names)) if i not in own]
    info = np.asarray(info, float)
    return _rank(info, sorted(own) + rest) > _rank(info, rest)


def _rank(info: np.ndarray, idx: list[int]) -> int:
    """The number of directions of the information sub-block over ``idx`` that the recording
    determines (unit-diagonal scaling; relative eigenvalue at least `IDENT_RTOL`; a parameter the
    rates do not depend on counts none)."""
    if not idx:
        return 0
    sub = info[np.ix_(idx, idx)]
    d = np.sqrt(np.clip(np.diag(sub), 0.0, None))
    live = d > 1e-12 * max(float(d.max()), 1e-300)
    if not np.any(live):
        return 0
    unit = sub[np.ix_(live, live)] / np.outer(d[live], d[live])
    evals = np.linalg.eigvalsh(unit)
    return int(np.sum(evals >= IDENT_RTOL * evals.max()))


#: IPOPT iteration cap of the candidate fits.  Converged candidate fits take far fewer Gauss-Newton
#: iterations (their counts: the ``iterations`` of each fit, not recorded in benchmarks/RESULTS.md);
#: a candidate still iterating after 60 is far from its optimum, and its cost there (consistent: its
#: parameters integrated in one piece) only under-states its gain, which errs on the side of naming
#: no cause.  The calibration default (200) let one stuck candidate dominate a diagnosis's time
#: (the time per recording: benchmarks/RESULTS.md, "Diagnosis").
#: (Set through ``FitSession(ipopt=...)``, for this session only.)
CANDIDATE_MAX_ITER = 60


def _decisive(
    stats: dict[tuple[str, ...], FitStats],
    current: tuple[str, ...],
    c: str,
    score_c: float,
    rule: SelectionRule,
    threshold: float | None = None,
) -> bool:
    """Candidate ``c`` on top of ``current``: a score above ``threshold`` (default
    ``rule.decisive_score``: one candidate; a round's is `SelectionRule.threshold`), and a decisive
    share of the excess misfit of ``current`` (its cost above the noise expectation N - k) explained."""
    threshold = rule.decisive_score if threshold is None else threshold
    if not score_c > threshold or current + (c,) not in stats:
        return False
    explained, excess = _excess_explained(stats, current, c)
    return explained >= rule.min_excess_fraction * excess


def _explains_most_far_from_floor(
    stats: dict[tuple[str, ...], FitStats],
    current: tuple[str, ...],
    c: str,
    score_c: float,
    rule: SelectionRule,
    n_candidates: int = 1,
) -> bool:
    """Far above the noise floor (``rule.far_chi2``): candidate ``c`` has a score above the
    library's share of the threshold (`SelectionRule.library_penalty` of the ``n_candidates`` of
    the round; 0 for one) and explains ``rule.far_min_excess_fraction`` of the excess misfit of
    ``current`` (`SelectionRule`)."""
    floor = rule.library_penalty(n_candidates)
    if not (stats[current].chi2 > rule.far_chi2 and score_c > floor and current + (c,) in stats):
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


Key = tuple[str, ...]


class DiagnosisSearch:
    """The state of one diagnosis: the fits made so far (by effect set), the rounds, the causes.

    ``fits`` makes the fits (`workers.LocalFits` or `workers.WorkerFits`); the steps are
    `fit_base`, `forward_round` (until it says stop), `backward_check`, `rejudge_confounded` and
    `final_fit`, as in the module docstring.  A failed fit is a `FitOutcome` with its reason:
    it scores minus infinity, and the search goes on without it.
    """

    def __init__(
        self,
        fits: LocalFits | WorkerFits,
        rule: SelectionRule,
        candidates: Sequence[str],
        say: Callable[[str], None],
    ) -> None:
        self.fits = fits
        self.rule = rule
        self.candidates = tuple(candidates)
        self.say = say
        self.outcomes: dict[Key, FitOutcome] = {}
        self.stats: dict[Key, FitStats] = {}
        self.n_fits = 0
        self.current: Key = ()
        self.causes: list[str] = []
        self.confounded: list[Confounded] = []
        self.rounds: list[Round] = []
        #: each candidate's fit on top of the base model (the first round)
        self.first: dict[str, FitOutcome] = {}
        self.round_scores: dict[str, list[float]] = {c: [] for c in self.candidates}
        self.dropped: set[str] = set()
        #: the effect sets whose fit chose the forms of their effects with several (`form_hint`,
        #: `refit_forms`)
        self.forms_chosen: set[Key] = set()
        #: candidates tried on top of a model at the noise floor (`floor_rival`), once each
        self.floor_tried: set[str] = set()
        #: (set, source) pairs refitted from the values of a larger fitted model (`refit_from`)
        self.refitted: set[tuple[Key, Key]] = set()
        self.stop = "every candidate tried"
        self.base = None
        self.events = None
        self.sigma_dps: np.ndarray | None = None

    # ------------------------------------------------------------------ fits and their statistics
    def _record(self, outcome: FitOutcome) -> None:
        """Keep an outcome (a failed refit never replaces a good fit of the same set)."""
        key = outcome.effects
        if outcome.ok:
            self.outcomes[key] = outcome
            self.stats[key] = fit_stats(outcome.result, self.sigma_dps)
        elif key not in self.stats:
            self.outcomes[key] = outcome

    def _record_if_lower(self, outcome: FitOutcome) -> None:
        """Keep a refit's outcome when it succeeded and costs less than the set's fit so far (each
        fit is a local minimum from its start: the lower of the two is the set's)."""
        key = outcome.effects
        if outcome.ok and (key not in self.stats or float(outcome.result.cost) < self.stats[key].cost):
            self._record(outcome)

    def _white(self, key: Key) -> bool:
        """Whether the fit of ``key`` passes the chi-square test of white noise: its cost at most the
        upper ``rule.floor_rival_level`` point of chi-square(N - k) (scipy.special: importing
        scipy.stats would add to the start of every diagnosing process)."""
        st = self.stats[key]
        return st.cost <= chdtri(max(st.n_residuals - st.n_params, 1), self.rule.floor_rival_level)

    def result(self, key: Key):
        return self.outcomes[key].result

    def fit_set(self, key: Key) -> FitOutcome:
        """The outcome of the effect set ``key`` (fitted once, then kept)."""
        if key not in self.outcomes:
            self._record(self.fits.fit_many([key], [self.form_hint(key)])[0])
            self.n_fits += 1
        return self.outcomes[key]

    def form_hint(self, key: Key) -> FormHint | None:
        """The forms (`Effect.forms`) the fit of ``key`` keeps: each effect of it with several forms
        that the search has fitted before keeps the form of the fitted set sharing most effects with
        ``key`` (held, its values the start); one new to the search has its form chosen by the fit
        (`planner.fit.forms`).  None: ``key`` holds no effect with several forms."""
        multi = [e for e in key if EFFECTS[e].forms]
        if not multi:
            return None
        fixed: dict[str, float] = {}
        start: dict[str, float] = {}
        new = False
        for e in multi:
            fitted = [k for k, o in self.outcomes.items() if e in k and o.ok]
            if not fitted:
                new = True
                continue
            near = max(fitted, key=lambda k: (len(set(k) & set(key)), -len(set(k) ^ set(key))))
            params = self.outcomes[near].result.params
            held = EFFECTS[e].forms.get(EFFECTS[e].form_of(params), ())
            fixed.update({p.name: float(p.default) for p in EFFECTS[e].params if p.name in held})
            free = [n for n in EFFECTS[e].param_names if n not in held and n in params]
            start.update({n: float(params[n]) for n in free})
            if EFFECTS[e].form_of(params) != next(iter(EFFECTS[e].forms)):
                # a richer form's fit strays from typical starts of the other effects (a subset of
                # the model in the backward check): those ``near`` holds start at its values too
                others = effect_param_names([x for x in key if x != e and x in near])
                start.update({n: float(params[n]) for n in others if n in params and n not in start})
        if new:
            self.forms_chosen.add(tuple(key))
        return FormHint(fixed, start, new)

    def _full_key(self) -> Key:
        """The fitted model holding every cause (and any stand-ins)."""
        return self.current if self.current in self.outcomes else tuple(self.causes)

    # ------------------------------------------------------------------ the steps
    def fit_base(self) -> None:
        """The base model (force nuisances only).  It may stop at the iteration cap far from a good
        fit (the paper model on rigid-body data): its cost is still consistent, and the candidates
        start from it."""
        self.say("diagnose: fitting the base model (force nuisances only)")
        self.base, self.events = self.fits.base()
        self.sigma_dps = np.asarray(self.base.sigma_dps)
        self.n_fits = 1
        self._record(FitOutcome((), self.base))
        st = self.stats[()]
        self.say(f"diagnose: base model rms {self.base.rms_dps:.3f} deg/s, reduced chi-square {st.chi2:.2f}")

    def refit_forms(self, key: Key | None = None) -> None:
        """Choose again the forms of the effects of ``key`` (default: the current model) held in their
        simplest form: each form was chosen by the first fit of its effect, where a cause found later
        could still hold the residual the richer form follows.  When the model's residual after the
        flick end rings (`planner.fit.forms.rings`), the model is fitted again with those forms
        chosen by the fit (from its values), which keeps a richer form on a decisive score only."""
        from kickflip.planner.fit.forms import onset_residual, rings
        from kickflip.planner.fit.result import FitResult

        key = self.current if key is None else key
        if not key or key in self.forms_chosen or not self.outcomes.get(key, FitOutcome(key)).ok:
            return
        self.forms_chosen.add(key)
        params = self.outcomes[key].result.params
        simplest = [
            e for e in key if EFFECTS[e].forms and EFFECTS[e].form_of(params) == next(iter(EFFECTS[e].forms))
        ]
        result = self.outcomes[key].result
        if not simplest or not isinstance(result, FitResult) or not rings(onset_residual(result)):
            return
        hint = self.form_hint(key)
        free = {n for e in simplest for n in EFFECTS[e].param_names}
        # the current fit is the set's fit in its simplest forms (the same problem: those forms'
        # held parameters at neutral, the rest as fitted): the richer forms start from its values
        # (nuisances too, `planner.fit.forms`), and it is not fitted again from its own optimum
        fixed = {n: v for n, v in hint.fixed.items() if n not in free}
        hint = FormHint(fixed, {n: float(v) for n, v in params.items() if n not in fixed}, True, result)
        outcome = self.fits.fit_many([key], [hint])[0]
        self.n_fits += 1
        if outcome.ok and any(
            EFFECTS[e].form_of(outcome.result.params) != EFFECTS[e].form_of(params) for e in simplest
        ):
            forms = ", ".join(f"{e} ({outcome.result.forms.get(e, '')})" for e in simplest)
            self.say(f"diagnose: {' + '.join(key)} fitted again with the form of {forms}")
            self._record(outcome)

    def forward_round(self) -> bool:
        """One forward-selection round on the current model; False when the search stops."""
        self.refit_forms()
        rule, current = self.rule, self.current
        cur_stats = self.stats[current]
        if cur_stats.chi2 <= rule.floor_chi2:
            if self.floor_rival():
                return True
            self.stop = (
                f"residual at the noise floor (reduced chi-square {cur_stats.chi2:.2f} <= {rule.floor_chi2})"
            )
            return False
        remaining = [c for c in self.candidates if c not in current and c not in self.dropped]
        if not remaining:
            return False
        sets = [current + (c,) for c in remaining]
        self.say(f"diagnose: round {len(self.rounds) + 1}: trying {', '.join(remaining)}")
        outcomes = self.fits.fit_many(sets, [self.form_hint(k) for k in sets])
        self.n_fits += len(sets)
        scores: dict[str, float] = {}
        for c, s, outcome in zip(remaining, sets, outcomes, strict=True):
            if not current:
                self.first[c] = outcome
            if not outcome.ok:
                scores[c] = float("-inf")
                continue
            # a set fitted before (the joint fit of a pair judged last round) keeps its lower-cost fit:
            # each fit is a local minimum from its start
            if not (s in self.stats and float(outcome.result.cost) > self.stats[s].cost):
                self._record(outcome)
            scores[c] = score(cur_stats, self.stats[s], rule)
        round_stats = self._round_stats(remaining, sets, scores, cur_stats)
        self._drop_hopeless(remaining, sets, cur_stats)
        order = sorted(remaining, key=lambda c: scores[c], reverse=True)
        best = order[0]
        self.say(
            "diagnose:   scores " + ", ".join(f"{c} {scores[c]:.1f}" for c in order if np.isfinite(scores[c]))
        )
        # --- the threshold of this round: the library's size counted (`scoring` docstring)
        n_family = self.family_size(current)
        threshold = rule.threshold(n_family)
        decisive = _decisive(self.stats, current, best, scores[best], rule, threshold)
        far = not decisive and _explains_most_far_from_floor(
            self.stats, current, best, scores[best], rule, n_family
        )
        if not (far or decisive):
            pairs = self.pair_round(remaining, scores, round_stats, n_family, threshold)
            if pairs is None:
                return True
            self.rounds.append(
                Round(current, scores, None, "no candidate improves decisively", round_stats, threshold)
            )
            self.stop = (
                f"no candidate improves the score by more than {threshold:.1f} ({rule.decisive_score:g} + "
                f"2 ln {n_family} for the {n_family} candidates of the round) while explaining "
                f"{100 * rule.min_excess_fraction:.0f} % of the excess misfit{pairs}"
            )
            return False
        decision = "accepted"
        if far:
            explained, excess = _excess_explained(self.stats, current, best)
            decision = (
                f"accepted far above the noise floor (reduced chi-square {self.stats[current].chi2:.0f} > "
                f"{rule.far_chi2:g}): explains {100 * explained / excess:.0f} % of the excess misfit"
            )
            self.say(f"diagnose:   {best}: {decision}")
        rivals = self._rivals(best, order[1:], scores)
        if rivals:
            joint = self.confounded_pair(best, rivals[0], scores, round_stats)
            if joint is None:
                return True
            decision = joint
        self.causes.append(best)
        self.current = current + (best,)
        self.rounds.append(Round(current, scores, best, decision, round_stats, threshold))
        self.say(f"diagnose:   cause {len(self.causes)}: {best} (score {scores[best]:.1f})")
        return True

    def _share(self, reference: Key, c: str) -> float:
        """The share of the excess misfit of ``reference`` that adding ``c`` removes (NaN: not fitted,
        or no excess)."""
        if reference + (c,) not in self.stats:
            return float("nan")
        explained, excess = _excess_explained(self.stats, reference, c)
        return explained / excess if excess > 0 else float("nan")

    def pair_round(
        self,
        remaining: list[str],
        scores: dict[str, float],
        round_stats: dict[str, dict[str, float]],
        n_family: int,
        threshold: float,
    ) -> str | None:
        """A round stuck above the noise floor (module doc, `scoring` docstring "Pairs"): the
        candidates that each explain ``rule.pair_min_excess_fraction`` of the excess, or whose fit
        did not move from the current model (at most
        ``rule.pair_candidates``, the most explaining first) are each fitted in pairs with every
        other remaining candidate on the current model;
        the best pair is accepted (both causes, None returned) when it scores above
        `SelectionRule.pair_threshold` against the current model, explains a decisive share of its
        excess, and each of the two adds more than a forward round's threshold on top of the other.
        Otherwise the text the stop reason gets ("" when no pair was tried)."""
        rule, current, stats = self.rule, self.current, self.stats
        cur = stats[current]
        if cur.chi2 <= rule.floor_chi2:
            return ""
        share = {c: self._share(current, c) for c in remaining}
        # a candidate whose fit did not move from the current model is no evidence against it (its
        # start sat in a flat spot while another cause held the misfit, as in `_drop_hopeless`):
        # it is tried in the pairs too, first
        for c in remaining:
            if self._unmoved(current + (c,), current):
                share[c] = 1.0
        top = sorted(
            (c for c in remaining if share[c] >= rule.pair_min_excess_fraction),
            key=lambda c: share[c],
            reverse=True,
        )[: rule.pair_candidates]
        if not top:
            return ""
        # each of them with every other candidate: the second of a pair can explain nothing alone
        # while the first holds the misfit (seed 205456: a force lag of 25x the noise explained 44 %
        # of the excess alone, a toe friction of 7x none; the two together the whole of it)
        pairs = [(a, b) for i, a in enumerate(top) for b in top[i + 1 :]]
        pairs += [(a, b) for a in top for b in remaining if b not in top]
        if not pairs:
            return ""
        sets = [current + p for p in pairs]
        self.say(
            f"diagnose:   no candidate alone is decisive above the noise floor (reduced chi-square "
            f"{cur.chi2:.0f}); fitting pairs with {', '.join(top)}"
        )
        outcomes = self.fits.fit_many(sets, [self.form_hint(k) for k in sets])
        self.n_fits += len(sets)
        pair_scores: dict[str, float] = {}
        passing: list[tuple[float, tuple[str, str]]] = []
        pair_threshold = rule.pair_threshold(n_family)
        excess = cur.cost - (cur.n_residuals - cur.n_params)
        for p, key, outcome in zip(pairs, sets, outcomes, strict=True):
            self._record(outcome)
            if key not in stats:
                pair_scores[" + ".join(p)] = float("-inf")
                continue
            sc = score(cur, stats[key], rule)
            pair_scores[" + ".join(p)] = sc
            # each of the two must add, on top of the other, what a forward round would ask of it
            needed = all(
                score(stats[current + (other,)], stats[key], rule)
                > rule.threshold(self.family_size(current + (other,)))
                for other in p
            )
            # each of the two must have a parameter the joint fit determines (`_determined`)
            distinct = all(_determined(self.result(key), c, current + p) for c in p)
            explains = cur.cost - stats[key].cost >= rule.min_excess_fraction * excess
            if sc > pair_threshold and explains and needed and distinct:
                passing.append((sc, p))
        self.say("diagnose:   pair scores " + ", ".join(f"{k} {v:.1f}" for k, v in pair_scores.items()))
        if not passing:
            return (
                f"; no pair with {', '.join(top)} scores above {pair_threshold:.1f} "
                f"({rule.decisive_score:g} + 2 ln C({n_family}, 2)) with each of the two needed"
            )
        best_score, (a, b) = max(passing)
        self.rounds.append(
            Round(
                current,
                scores,
                None,
                "no candidate improves decisively alone: pairs tried",
                round_stats,
                threshold,
            )
        )
        for first, second, ref in ((a, b, current), (b, a, current + (a,))):
            decision = (
                f"accepted as a pair with {second} above the noise floor: the pair scores "
                f"{best_score:.1f} > {pair_threshold:.1f} ({rule.decisive_score:g} + 2 ln "
                f"C({n_family}, 2)) over the model without both"
            )
            self.rounds.append(Round(ref, pair_scores, first, decision, {}, pair_threshold))
        self.causes += [a, b]
        self.current = current + (a, b)
        self.say(
            f"diagnose:   causes {len(self.causes) - 1}-{len(self.causes)}: {a} and {b} "
            f"(pair score {best_score:.1f})"
        )
        return None

    def floor_rival(self) -> bool:
        """At the noise floor, before the search stops (`scoring` docstring, "The floor"): a candidate
        of the round that accepted the last cause which had, alone, explained
        ``rule.floor_rival_fraction`` of that round's excess and scored above its threshold (it
        reproduces nearly all the last cause did: the two may share the signal) is fitted on top of
        the current model and accepted when decisive by a forward round's test; only while the
        current cost fails the chi-square test of white noise at ``rule.floor_rival_level``.
        True: one was."""
        rule, current, stats = self.rule, self.current, self.stats
        last = next(
            (r for r in reversed(self.rounds) if r.chosen and current and r.chosen == current[-1]), None
        )
        if last is None or not np.isfinite(last.threshold) or last.reference not in stats:
            return False
        ref = last.reference
        cur = stats[current]
        if self._white(current):
            return False
        rivals = [
            c
            for c in self.candidates
            if c not in current
            and c not in self.dropped
            and c not in self.floor_tried
            and self._share(ref, c) >= rule.floor_rival_fraction
            and score(stats[ref], stats[ref + (c,)], rule) > last.threshold
        ]
        if not rivals:
            return False
        self.floor_tried.update(rivals)
        sets = [current + (c,) for c in rivals]
        self.say(
            f"diagnose:   at the noise floor; {', '.join(rivals)} explained nearly all the excess "
            f"{current[-1]} did: tried on top"
        )
        outcomes = self.fits.fit_many(sets, [self.form_hint(k) for k in sets])
        self.n_fits += len(sets)
        scores = {}
        for c, key, outcome in zip(rivals, sets, outcomes, strict=True):
            self._record(outcome)
            scores[c] = score(cur, stats[key], rule) if key in stats else float("-inf")
        n_family = self.family_size(current)
        threshold = rule.threshold(n_family)
        # a rival none of whose parameters the joint fit determines (every standard error infinite:
        # the last cause and it trade the same signal) is not a second cause
        distinct = [
            c
            for c in rivals
            if current + (c,) in stats and _determined(self.result(current + (c,)), c, current)
        ]
        best = max(distinct, key=lambda c: scores[c], default=None)
        if best is None or not _decisive(stats, current, best, scores[best], rule, threshold):
            self.rounds.append(
                Round(current, scores, None, "at the noise floor: no rival adds decisively", {}, threshold)
            )
            return False
        decision = (
            f"accepted at the noise floor (reduced chi-square {cur.chi2:.2f}): it had explained "
            f"{100 * self._share(ref, best):.0f} % of the excess {current[-1]} was accepted on"
        )
        self.causes.append(best)
        self.current = current + (best,)
        self.rounds.append(Round(current, scores, best, decision, {}, threshold))
        self.say(f"diagnose:   cause {len(self.causes)}: {best} (score {scores[best]:.1f}), {decision}")
        return True

    def family_size(self, model: Key) -> int:
        """The candidates a round on ``model`` chooses from: every candidate of the library not in
        it (those no longer refitted, `_drop_hopeless`, count: they were tried)."""
        return max(1, sum(c not in model for c in self.candidates))

    def _round_stats(
        self, remaining: list[str], sets: list[Key], scores: dict[str, float], cur_stats: FitStats
    ) -> dict[str, dict[str, float]]:
        """Each candidate's score history extended, and the fit statistics of the round."""
        round_stats = {}
        for c, s in zip(remaining, sets, strict=True):
            self.round_scores[c].append(scores[c])
            if s in self.stats:
                st = self.stats[s]
                round_stats[c] = {"cost": st.cost, "chi2": st.chi2, "rho": st.rho, "n_params": st.n_params}
        round_stats["<reference>"] = {
            "cost": cur_stats.cost,
            "chi2": cur_stats.chi2,
            "rho": cur_stats.rho,
            "n_params": cur_stats.n_params,
        }
        return round_stats

    def _drop_hopeless(self, remaining: list[str], sets: list[Key], cur_stats: FitStats) -> None:
        """A candidate that cannot lower even the plain BIC (raw cost, no model-error scaling) now
        will not later either: it is not refitted in later rounds (saves fits, changes no decision
        unless a later cause makes it relevant, which a plain-BIC loss here makes implausible).
        A fit left at the reference (no start moved it: its effect held at neutral, e.g. a force
        lag or table release whose start sat in a flat spot of the cost while another cause
        dominated the misfit) is no evidence against it: it is tried again next round.  Nor is a
        fit to which the candidate adds no direction the recording determines (`_adds_direction`:
        a force lag that the record's shift reproduces within its bound, the shift interior): its
        plain-BIC loss is only its parameter count, and a later cause can move the nuisance to
        where the candidate is needed."""
        stats = self.stats
        for c, s in zip(remaining, sets, strict=True):
            if self._unmoved(s, self.current):
                continue
            if s in stats and not _adds_direction(self.result(s), c):
                continue
            if s not in stats or cur_stats.cost - stats[s].cost <= (
                stats[s].n_params - cur_stats.n_params
            ) * np.log(stats[s].n_residuals):
                self.dropped.add(c)

    def _unmoved(self, key: Key, reference: Key) -> bool:
        """The fit of ``key`` was left at ``reference``'s cost (no start moved its added effects from
        neutral): no evidence against them (`_drop_hopeless`, `pair_round`)."""
        return key in self.stats and self.stats[key].cost >= self.stats[reference].cost * (1 - 1e-9)

    def _rivals(self, best: str, others: list[str], scores: dict[str, float]) -> list[str]:
        """Candidates that explain the data about as well as the best.  A rival need not be decisive
        on its own (the best's score, 10.2, and a rival's, 9.9, straddle the threshold: picking the
        best would be picking at random); it must improve on the reference at all."""
        current, stats, rule = self.current, self.stats, self.rule
        return [
            c
            for c in others
            if current + (c,) in stats
            and scores[c] > 0
            and _excess_explained(stats, current, c)[0]
            >= rule.min_excess_fraction * _excess_explained(stats, current, c)[1]
            and not self._separated(best, c)
        ]

    def _separated(self, best: str, c: str) -> bool:
        """Whether this recording tells the best from candidate ``c`` (both on the current model):
        the best is ahead by ``rule.confound_margin`` on its scale (`scoring.rivalry`, the number of
        parameters counted) and its fit is better by more than the noise could make it: the gap of
        their excess misfits at least ``rule.separation_z`` of its noise standard deviations
        (`_separation`: a one-sided test of the two non-nested fits, the noise known).
        The rivalry alone would let a difference of parameter counts (``2 ln N`` for two) separate two
        fits whose costs differ by less than the noise."""
        a, b = self.current + (best,), self.current + (c,)
        if rivalry(self.stats[a], self.stats[b], self.rule) < self.rule.confound_margin:
            return False
        z = _separation(
            self.stats[a], self.stats[b], self.result(a).fitted_dps, self.result(b).fitted_dps, self.sigma_dps
        )
        return z >= self.rule.separation_z

    def confounded_pair(
        self, best: str, rival: str, scores: dict[str, float], round_stats: dict[str, dict[str, float]]
    ) -> str | None:
        """Fit the best and its rival together.  When the pair adds nothing decisive over the best
        alone, or their parameters come out strongly correlated while the joint fit explains no
        decisive share of what the best leaves, the pair is not identifiable from this recording:
        it is recorded, the best stands in for it in later rounds (not named a cause) and None is
        returned; otherwise the decision of accepting the best with the rival kept for later."""
        current, stats, rule = self.current, self.stats, self.rule
        pair = current + (best, rival)
        self.say(f"diagnose:   {best} and {rival} score alike; fitting both")
        joint = self._fit_joint(best, rival)
        if joint.ok:
            joint_score = score(stats[current + (best,)], stats[pair], rule)
            corr = _max_corr(joint.result, best, rival)
        else:
            joint_score, corr = float("-inf"), 1.0
        # strongly correlated parameters make the pair interchangeable only when the joint fit
        # does not explain a decisive share of what the best leaves: when the data demand both
        # (seed 100007: both sensor errors hidden, joint score 3764), both act
        both_needed = joint.ok and _decisive(stats, current + (best,), rival, joint_score, rule)
        if not (joint_score <= rule.decisive_score or (corr >= rule.strong_correlation and not both_needed)):
            return f"accepted ({rival} adds {joint_score:.1f} on top: both kept for later rounds)"
        info = Confounded(
            effects=(best, rival),
            collect=separating_measurement(best, rival),
            rms_dps={
                best: float(self.result(current + (best,)).rms_dps),
                rival: float(self.result(current + (rival,)).rms_dps),
            },
            score_difference=rivalry(stats[current + (best,)], stats[current + (rival,)], rule),
            joint_score=float(joint_score),
            max_correlation=float(corr),
        )
        self.confounded.append(info)
        self.say(
            f"diagnose:   not identifiable from this recording: {best} or {rival}; "
            f"to separate them, collect {info.collect}"
        )
        self.rounds.append(Round(current, scores, None, f"not identifiable: {best} / {rival}", round_stats))
        self.current = current + (best,)
        self.candidates = tuple(c for c in self.candidates if c != rival)
        return None

    def _fit_joint(self, best: str, rival: str) -> FitOutcome:
        """The fit of the current model plus ``best`` and ``rival`` (`confounded_pair`).  The joint
        model holds each of the two alone (the other at its neutral value), so its optimum costs no
        more than the better of them; a joint fit from the library's default start that costs more
        stopped at another local minimum (an inertia change and a rebound torque each moving the
        rates far from where the other's fit has them), and its score against the best alone would
        be negative whatever the data say.  It is fitted again from the two fits' values
        (`refit_from`: the best's fit for its effects, the rival's for its own; the lower cost is
        kept).

        The joint fit holds each effect's form (`Effect.forms`) as its fit alone chose it, where the
        other's signature still dominated the residual (a slow ringing rebound beside an inertia
        change looks, alone, like a decaying one): its forms are chosen again next to each other
        (`refit_forms`), as the current model's are every round."""
        current = self.current
        pair = current + (best, rival)
        joint = self.fit_set(pair)
        alone = min(self.stats[current + (best,)].cost, self.stats[current + (rival,)].cost)
        if not joint.ok or self.stats[pair].cost > alone:
            self.say(f"diagnose:   the joint fit stopped above {best} alone; fitted again from the two fits")
            self.refit_from([pair], current + (best,))
        self.refit_forms(pair)
        return self.outcomes[pair]

    def backward_check(self) -> None:
        """A cause that a later one made redundant (its removal costs nothing decisive) is dropped,
        the least needed first."""
        while len(self.causes) >= 2:
            keep_scores = {}
            full = self._full_key()
            for c in self.causes:
                without = tuple(x for x in full if x != c)
                if self.fit_set(without).ok:
                    keep_scores[c] = self._keep_score(without, full)
            if not keep_scores:
                return
            weakest = min(keep_scores, key=keep_scores.get)
            kept = keep_scores[weakest]
            # the forward threshold of the round that would add it back: a cause kept needs the
            # evidence a new one needs
            if kept > self.rule.threshold(self.family_size(tuple(x for x in full if x != weakest))):
                return
            self.say(f"diagnose:   {weakest} is redundant next to the other causes (score {kept:.1f})")
            self.causes.remove(weakest)
            self.current = tuple(x for x in full if x != weakest)
            self.rounds.append(Round(full, keep_scores, None, f"removed {weakest}: redundant"))

    def _keep_score(self, without: Key, full: Key) -> float:
        """What the cause of ``full`` missing from ``without`` adds on top of the others
        (`scoring.score` of ``full`` against ``without``).  When that would keep it (above the
        forward threshold of the round that would add it back), ``without`` is first fitted again
        from ``full``'s values (`refit_from`): a cause is kept only for what the others, at their
        best fit, leave unexplained."""
        rule = self.rule
        kept = score(self.stats[without], self.stats[full], rule)
        if kept > rule.threshold(self.family_size(without)):
            self.refit_from([without], full)
            kept = score(self.stats[without], self.stats[full], rule)
        return kept

    def _start_values(self, key: Key, source: Key) -> dict[str, float]:
        """Start values of the effect parameters of ``key``: each effect ``source`` holds at its
        fitted value there, any other at its value in the fitted set sharing most effects with
        ``key`` (the lowest cost among those; not ``key``'s own fit, the optimum a refit replaces)."""
        out: dict[str, float] = {}
        for e in key:
            if e in source:
                params = self.result(source).params
            else:
                fitted = [k for k, o in self.outcomes.items() if e in k and o.ok and k != key]
                if not fitted:
                    continue
                near = max(fitted, key=lambda k: (len(set(k) & set(key)), -self.stats[k].cost))
                params = self.result(near).params
            out.update({n: float(params[n]) for n in EFFECTS[e].param_names if n in params})
        return out

    def refit_from(self, keys: Sequence[Key], source: Key) -> None:
        """Fit each set of ``keys`` (once per source) started from the fitted values of the model
        ``source`` (`_start_values`), keeping the lower-cost fit of each set.

        Why: a fit is a local minimum from its start.  A set fitted in a forward round starts from
        the library's default values, and an effect whose default sat in a flat spot of the cost
        (a table release far from the contact while another cause dominated the misfit) stays at
        neutral: the set's cost over-states what it leaves, so a look-alike accepted in its place
        seems needed next to it.  Started from a model that already holds the effect fitted, the
        same set reaches its better minimum; the lower cost of the two is the set's."""
        if source not in self.stats:
            return
        todo = [k for k in dict.fromkeys(keys) if (k, source) not in self.refitted]
        if not todo:
            return
        self.refitted.update((k, source) for k in todo)
        hints = []
        src = self.result(source).params
        for k in todo:
            hint = self.form_hint(k)
            fixed = dict(hint.fixed) if hint else {}
            # an effect ``source`` holds keeps the form it has there: its values are that form's
            # (seed 206167: a rebound ringing at 1.9 Hz beside a force lag, refitted alone in the
            # decaying form its first fit had, could not drop the lag it did not need)
            for e in (e for e in k if e in source and EFFECTS[e].forms):
                for p in EFFECTS[e].params:
                    fixed.pop(p.name, None)
                held = EFFECTS[e].forms.get(EFFECTS[e].form_of(src), ())
                fixed.update({p.name: float(p.default) for p in EFFECTS[e].params if p.name in held})
            start = {**(hint.start if hint else {}), **self._start_values(k, source)}
            start = {n: v for n, v in start.items() if n not in fixed}
            hints.append(FormHint(fixed, start, hint.choose_forms if hint else False))
        outcomes = self.fits.fit_many(todo, hints)
        self.n_fits += len(todo)
        for outcome in outcomes:
            self._record_if_lower(outcome)

    def _better_by(self, a: Key, b: Key) -> float:
        """How much better the fitted model ``a`` explains the data than ``b`` (> 0: ``a`` is better),
        on the scale of the one with the lower cost (`scoring.rivalry`: the better model's residual
        is the estimate of what is left unexplained; a poor model's own scale would shrink any
        difference to nothing)."""
        sa, sb = self.stats[a], self.stats[b]
        if sa.cost <= sb.cost:
            return rivalry(sa, sb, self.rule)
        return -rivalry(sb, sa, self.rule)

    def _swap_candidates(self, full: Key) -> list[str]:
        """The candidates not in ``full`` that may be a cause a look-alike stands in for: every one
        the search has not ruled out (`_drop_hopeless`: a fit that could not lower even the plain
        BIC).  A cause's signal is in the data from the first round on, so before its look-alike was
        accepted its fit explained a part of the misfit; but its round's score need not show it:
        the score divides the gain by the ``phi`` of a model still far from the floor (the gain in
        units of what another cause leaves), negative for a cause while its look-alike's residual
        dominates, and a fit held near its start by a nuisance it trades with (a force lag against
        the record's shift) moves the cost by nothing, which is no evidence against it either."""
        return [d for d in self.candidates if d not in full and d not in self.dropped]

    def swap_look_alikes(self) -> None:
        """The greedy order's look-alikes (module doc, "look-alikes"): for each cause and each of
        `_swap_candidates`, the model with the candidate in the cause's place (fitted from the
        current model's values, `refit_from`); the best of them replaces the current model when it
        explains the data better (`_better_by` above 0: the same number of causes, the lower
        quasi-BIC), and the backward check runs again.  One pass: a swapped model is not searched
        again."""
        full = self._full_key()
        if not self.causes or len(full) < 2 or full not in self.stats:
            return
        others = self._swap_candidates(full)
        swaps = {(c, d): tuple(d if x == c else x for x in full) for c in self.causes for d in others}
        self.refit_from([k for k in swaps.values() if k not in self.stats], full)
        diffs = {cd: self._better_by(k, full) for cd, k in swaps.items() if k in self.stats}
        if not diffs:
            return
        # started from the current model's values, a swapped set keeps what its other causes fitted
        # next to the cause it replaces (a rebound ringing at 4.8 Hz where, beside a table release,
        # it rings at 2.5 Hz: seed 206362); the best few are fitted again afresh (forms chosen again,
        # the library's starts, a switch time profiled), the lower cost kept
        fresh = sorted((cd for cd, v in diffs.items() if not v > 0), key=lambda cd: -diffs[cd])[:SWAP_REFITS]
        if fresh:
            keys = [swaps[cd] for cd in fresh]
            outcomes = self.fits.fit_many(keys, [FormHint({}, {}, True) for _ in keys])
            self.n_fits += len(keys)
            for outcome in outcomes:
                self._record_if_lower(outcome)
            diffs.update({cd: self._better_by(swaps[cd], full) for cd in fresh})
        (c, d), diff = max(diffs.items(), key=lambda kv: kv[1])
        self.say(
            "diagnose:   swaps "
            + ", ".join(f"{a}->{b} {v:.1f}" for (a, b), v in sorted(diffs.items(), key=lambda kv: -kv[1]))
        )
        if not diff > 0:
            return
        self.causes[self.causes.index(c)] = d
        self.current = swaps[(c, d)]
        decision = f"swapped {c} for {d}: the model with {d} in its place is better by {diff:.1f}"
        self.rounds.append(Round(full, {f"{a}->{b}": v for (a, b), v in diffs.items()}, d, decision))
        self.say(f"diagnose:   {decision}")
        self.backward_check()

    def swap_pair(self) -> None:
        """Both causes of a two-cause model replaced at once (module doc, "look-alikes"): the greedy
        order can accept a wrong first cause and then a wrong second one that, with it, gets near
        the floor, while each true cause swapped in alone is worse than the cause it replaces (seed
        206106: an inertia change of 7.7x the noise and a toe friction of 7.0x named
        gyro_misalignment and air_drag at a reduced chi-square of 1.66; inertia and toe friction
        together reach 0.99).  Only while the model's cost fails the chi-square test of white noise
        (``rule.floor_rival_level``, as at the floor): every pair of `_swap_candidates` is fitted
        (from the library's starts), and the best replaces the model when it is better by more than
        ``rule.confound_margin`` (`_better_by`: the same number of causes); the backward check runs
        again."""
        rule, full = self.rule, self._full_key()
        if len(self.causes) != 2 or full != tuple(self.causes) or full not in self.stats:
            return
        if self._white(full):
            return
        cur = self.stats[full]
        others = self._swap_candidates(full)
        pairs = [(a, b) for i, a in enumerate(others) for b in others[i + 1 :]]
        sets = [p for p in pairs if p not in self.stats]
        if sets:
            self.say(
                f"diagnose:   the two causes leave more than the noise (reduced chi-square {cur.chi2:.2f}): "
                f"{len(sets)} other pairs fitted in their place"
            )
            outcomes = self.fits.fit_many(sets, [self.form_hint(k) for k in sets])
            self.n_fits += len(sets)
            for outcome in outcomes:
                self._record(outcome)
        diffs = {p: self._better_by(p, full) for p in pairs if p in self.stats}
        if not diffs:
            return
        best, diff = max(diffs.items(), key=lambda kv: kv[1])
        if not diff > rule.confound_margin:
            return
        decision = (
            f"swapped {' and '.join(full)} for {' and '.join(best)}: the model with both in their place "
            f"is better by {diff:.1f} > {rule.confound_margin:g}"
        )
        scores = {" + ".join(p): v for p, v in diffs.items()}
        self.rounds += [Round(full, scores, c, decision) for c in best]
        self.causes = list(best)
        self.current = best
        self.say(f"diagnose:   {decision}")
        self.backward_check()

    def rejudge_confounded(self) -> None:
        """A confounded pair judged while another cause still dominated the misfit is judged again
        on the final model (stand-in plus the later causes): when swapping the stand-in for its
        rival now costs more than the confounding margin, the better of the two is a cause."""
        rule = self.rule
        for info in list(self.confounded):
            best, rival = info.effects
            full = self._full_key()
            if best not in full or len(full) < 2 or rival in full:
                continue
            swapped = tuple(rival if x == best else x for x in full)
            if not self.fit_set(swapped).ok:
                continue
            diff = score(self.stats[swapped], self.stats[full], rule)
            winner, winner_key = (best, full) if diff > 0 else (rival, swapped)
            if abs(diff) < rule.confound_margin or self.stats[winner_key].chi2 > rule.floor_chi2:
                continue
            self.confounded.remove(info)
            self.causes.insert(0, winner)
            self.current = winner_key
            self.rounds.append(
                Round(full, {best: diff, rival: -diff}, winner, f"separated on the final model: {winner}")
            )
            self.say(
                f"diagnose:   on the final model {winner} beats "
                f"{best if winner == rival else rival} by {abs(diff):.1f}"
            )
            # a cause accepted while the stand-in held the wrong one of the pair may have soaked up
            # what the stand-in could not explain: with the winner in, it is checked again
            self.backward_check()

    def withdraw_unneeded_confounded(self) -> None:
        """A confounded pair whose stand-in is not a cause and which the final model does not need is
        withdrawn: when neither of the two, added to the rest of the final model, passes a forward
        round's test (a score above `SelectionRule.threshold` and ``rule.min_excess_fraction`` of the
        excess explained, as `_decisive`), what the pair stood for is explained by the causes found
        after it (the pair was judged while they dominated the misfit, each of the two fitting a part
        of their signature), and the recording shows neither."""
        rule, stats = self.rule, self.stats
        for info in list(self.confounded):
            stand_in, rival = info.effects
            full = self._full_key()
            if stand_in not in full or stand_in in self.causes or rival in full:
                continue
            rest = tuple(x for x in full if x != stand_in)
            if not self.fit_set(rest).ok:
                continue
            threshold = rule.threshold(self.family_size(rest))
            ref = stats[rest]
            excess = ref.cost - (ref.n_residuals - ref.n_params)
            added: dict[str, float] = {}
            needed = False
            for e, key in ((stand_in, full), (rival, rest + (rival,))):
                if not self.fit_set(key).ok:
                    added[e] = float("-inf")
                    continue
                added[e] = score(ref, stats[key], rule)
                explains = ref.cost - stats[key].cost >= rule.min_excess_fraction * excess
                needed = needed or (added[e] > threshold and explains)
            if needed:
                continue
            self.confounded.remove(info)
            self.current = rest
            decision = (
                f"withdrawn {stand_in} / {rival}: neither adds decisively to the final model "
                f"(scores {', '.join(f'{e} {v:.1f}' for e, v in added.items())}; threshold {threshold:.1f})"
            )
            self.rounds.append(Round(full, added, None, decision, {}, threshold))
            self.say(f"diagnose:   {decision}")

    def drop_far_only_causes(self) -> bool:
        """A cause accepted only because the misfit was far above the noise floor (not decisive)
        is not named when the final model is still far above it (``rule.far_chi2``): it explained
        a share of a misfit that stays unexplained.  True when one was dropped (refit the model)."""
        final = tuple(self.causes)
        if final not in self.stats or self.stats[final].chi2 <= self.rule.far_chi2:
            return False
        far = [r.chosen for r in self.rounds if r.chosen and r.decision.startswith("accepted far above")]
        drop = [c for c in self.causes if c in far]
        for c in drop:
            self.causes.remove(c)
            self.current = tuple(x for x in self.current if x != c)
            decision = (
                f"removed {c}: accepted only far above the noise floor, and the final model stays far "
                f"above it (reduced chi-square {self.stats[final].chi2:.0f} > {self.rule.far_chi2:g})"
            )
            self.rounds.append(Round(final, {}, None, decision))
            self.say(f"diagnose:   {decision}")
        return bool(drop)

    def final_fit(self):
        """The extended model (every cause); a failed fit of it raises `SolverError`."""
        final = tuple(self.causes)
        if final not in self.outcomes:
            self.say(f"diagnose: fitting the extended model ({', '.join(final)})")
        outcome = self.fit_set(final)
        if not outcome.ok:
            raise SolverError(outcome.failure)
        return outcome.result

    # ------------------------------------------------------------------ the result
    def candidate_summary(self, listed: Sequence[str]) -> tuple[Candidate, ...]:
        """Each listed candidate as first tried on the base model."""
        out = []
        for c in listed:
            first = self.first.get(c)
            scores = tuple(self.round_scores.get(c, ()))
            if first is None or not first.ok:
                status = "failed" if first is not None else "not tried"
                out.append(Candidate(c, float("nan"), float("-inf"), {}, {}, status, scores))
                continue
            r = first.result
            names = effect_param_names([c])
            out.append(
                Candidate(
                    effect=c,
                    rms_dps=float(r.rms_dps),
                    score=float(scores[0]) if scores else float("nan"),
                    params={k: float(r.params[k]) for k in names if k in r.params},
                    stderr={k: float(r.stderr[k]) for k in names if k in r.stderr},
                    status=str(r.status),
                    round_scores=scores,
                )
            )
        return tuple(out)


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
    """Find which effects of the library the base model lacks on this recording (module doc).

    ``workers``: processes for the fits, this one among them (default `default_workers`; 1 fits in
    this process alone);
    ``session``: a `FitSession` of this recording to fit with (else one is built, with the
    candidate fits' iteration cap `CANDIDATE_MAX_ITER`)."""
    t_start = time.perf_counter()
    say = progress or (lambda _m: None)
    if session is None:
        say(f"diagnose: building the fit of {getattr(rec, 'source', 'the recording')} ({baseline} model)")
        session = SessionRecipe(rec, exp, baseline, {"max_iter": CANDIDATE_MAX_ITER})
    search, ext, listed = run_search(session, baseline, rule, candidates, workers, say)
    return _diagnosis(search, rec, baseline, listed, ext, time.perf_counter() - t_start)


def run_search(
    session,
    baseline: str,
    rule: SelectionRule | None,
    candidates: Sequence[str] | None,
    workers: int | None,
    say: Callable[[str], None],
) -> tuple[DiagnosisSearch, object, tuple[str, ...]]:
    """The whole search (module doc) on ``session`` (a `FitSession`, a `SessionRecipe`, or anything
    with their ``base``/``fit`` methods, such as a joint session of several recordings):
    ``(search, extended fit, candidates listed)``."""
    rule = rule or SelectionRule()
    listed = tuple(candidates) if candidates is not None else candidates_for(baseline)
    for c in listed:
        if baseline not in EFFECTS[c].models:
            raise InputError(f"effect {c!r} does not apply to baseline {baseline!r}")
    workers = default_workers(len(listed)) if workers is None else min(workers, max(1, len(listed)))
    if workers > 1 and registry().names() != tuple(e.name for e in BUILTIN_EFFECTS):
        # a worker process starts with the library's effects only: with effects registered in this
        # process (`register`, `extra_effects`) the fits are made here
        say("diagnose: effects registered in this process: the fits run here, not in worker processes")
        workers = 1
    # this process fits too, beside workers - 1 worker processes; the workers build their sessions
    # from the recipe (or the given session's pickle), this process builds the recipe here
    fits = WorkerFits(session, workers - 1, here=True) if workers > 1 else LocalFits(session)
    try:
        search = DiagnosisSearch(fits, rule, listed, say)
        search.fit_base()
        while search.forward_round():
            pass
        search.backward_check()
        search.rejudge_confounded()
        search.withdraw_unneeded_confounded()
        search.swap_look_alikes()
        search.swap_pair()
        ext = search.final_fit()
        if search.drop_far_only_causes():
            ext = search.final_fit()
    finally:
        fits.close()
    return search, ext, listed


def _diagnosis(search: DiagnosisSearch, rec, baseline: str, listed, ext, elapsed_s: float) -> Diagnosis:
    """The `Diagnosis` of a finished search whose extended fit is ``ext``."""
    base, ev = search.base, search.events
    final = tuple(search.causes)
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
    ext_names = effect_param_names(final)
    return Diagnosis(
        source=str(getattr(rec, "source", "")),
        baseline=baseline,
        causes=final,
        baseline_rms_dps=float(base.rms_dps),
        extended_rms_dps=float(ext.rms_dps),
        noise_dps=float(np.sqrt(np.mean(noise**2))),
        noise_per_axis_dps=tuple(float(v) for v in noise),
        candidates=search.candidate_summary(listed),
        not_identifiable=tuple(search.confounded),
        rounds=tuple(search.rounds),
        stop_reason=search.stop,
        base_misfit=misfit_base,
        extended_misfit=misfit_ext,
        base_chi2=search.stats[()].chi2,
        extended_chi2=search.stats[final].chi2,
        extended_params={k: float(ext.params[k]) for k in ext.params if k in ext_names or "." in k},
        extended_stderr={k: float(ext.stderr[k]) for k in ext.stderr},
        rule=search.rule,
        n_fits=search.n_fits,
        elapsed_s=elapsed_s,
        time_s=np.asarray(base.time_s),
        measured_dps=np.asarray(base.measured_dps),
        base_dps=np.asarray(base.fitted_dps),
        extended_dps=np.asarray(ext.fitted_dps),
        phases_s=(float(ev.flick_start_s), float(ev.flick_end_s), flight_s),
        forms={c: f for c, f in getattr(ext, "forms", {}).items() if c in final and f},
        unexplained=_unexplained(
            rec, ext, noise, (float(ev.flick_start_s), float(ev.flick_end_s), flight_s), search
        ),
    )


def _unexplained(rec, ext, noise: np.ndarray, phases_s: tuple[float, float, float], search: DiagnosisSearch):
    """What the extended fit ``ext`` leaves unexplained (`planner.diagnosis.unexplained`)."""
    from kickflip.dynamics.effects import LAYOUT
    from kickflip.planner.diagnosis.unexplained import describe_unexplained

    theta = np.asarray(ext.theta, float)
    inertia = {
        a: float(theta[LAYOUT.index[f"inertia_{a}_kgm2"]]) * float(ext.params.get(f"inertia.scale_{a}", 1.0))
        for a in ("x", "y", "z")
    }
    force = getattr(rec, "force_N", None)
    force_at = None if force is None else np.interp(ext.time_s, np.asarray(rec.time_s), np.asarray(force))
    return describe_unexplained(
        ext.time_s,
        ext.fitted_dps - ext.measured_dps,
        ext.sigma_dps,
        ext.measured_dps,
        noise,
        phases_s,
        search.rule.floor_chi2,
        inertia,
        force_at,
        int(ext.n_params),
    )
