"""The model-selection score: a BIC with the measured noise, robust to model error.

For a fit with weighted residuals ``r_k = (model_k - measured_k) / sigma_k``
(``sigma_k`` from the rest noise, `planner.fit.data`), ``cost = sum r^2`` over
the ``N`` residuals (samples x 3 axes) and ``k`` free parameters (effect
parameters plus the base model's force nuisances), adding a candidate to a
reference model scores

    score = (cost_ref - cost_cand) / phi_cand - (k_cand - k_ref) ln N

with ``phi = max(1, chi2_red) (1 + rho) / (1 - rho)``, ``rho`` the lag-1
autocorrelation of the candidate fit's weighted residuals.

Why ``phi``.  With white residuals at the noise (``chi2_red`` = 1, ``rho`` = 0)
this is exactly the BIC difference with the measured sigma.  When the
candidate model still misses (residuals dominated by model error, smooth in
time), a plain BIC over-selects: any extra parameter that soaks up a few per
cent of a large, autocorrelated residual "wins" by thousands.  Dividing by the
remaining misfit (quasi-likelihood scale ``chi2_red``) and by the number of
samples per independent residual (``(1 + rho)/(1 - rho)`` for an AR(1)
process) measures the improvement in units of what is still unexplained,
sample correlations counted once.

The size of the library.  A round tries every remaining candidate and keeps the
best: with ``m`` candidates the chance that one of them passes a fixed threshold
by luck grows about as ``m`` (false discoveries grow with the library).  The
threshold of a round is therefore

    threshold(m) = decisive_score + 2 library_weight ln m

(`SelectionRule.threshold`, ``m`` the candidates the round may choose from: every
candidate of the library not yet in the model).  Two readings give this same
correction.  (1) Bonferroni on the per-candidate likelihood-ratio test: under
the null the gain ``(cost_ref - cost_cand)/phi`` is about chi-square with the
added parameters' degrees of freedom, whose tail falls as ``exp(-x/2)``; adding
``2 ln m`` to the threshold divides each candidate's chance of a false pass by
``m``, so the chance that the best of ``m`` passes stays that of one candidate
against ``decisive_score`` (Holm's first step, which is the only step a forward
round takes: it names at most one cause).  Exactly so for one or two added
parameters; the tail of ``q`` > 2 degrees of freedom carries a factor
``x^(q/2 - 1)``, so for ``q`` = 3 (air drag) the family's chance grows as
``sqrt(1 + 2 ln m / x)``, a few per cent per doubling of the library instead of
a factor 2.  (2) The extended BIC of Chen and
Chen (2008, Biometrika 95:759), which adds ``2 gamma ln C(m, k)`` for the number
of models of each size: one more effect chosen among ``m`` costs ``2 gamma ln m``
to first order, i.e. prior odds of ``1/m`` for each candidate, a fixed expected
number of causes spread over a growing library.  Chosen over a Bonferroni
p-value at a fixed level because it is the same scale as the score (a BIC,
``2 ln`` of a Bayes factor), needs no distribution for the quasi-likelihood
gain beyond its tail, and over a knockoff null because a knockoff of an effect
(a second simulated copy with the same correlations) would double every
round's fits.  ``library_weight`` = 1 is Bonferroni / EBIC with gamma = 1; the
false-discovery rate it gives, over a growing library too, is measured by
`benchmarks.diagnosis` and the test ``tests/test_diagnose_library_size.py``.

Pairs.  Above the noise floor a round can be stuck with the right causes
in it: with two effects hidden, each candidate fitted alone leaves the other's
smooth residual, so its ``phi`` is in the thousands (``chi2_red`` of tens,
``rho`` near 1) and even the right one, removing half the excess, scores
below the threshold, often below 0.  This happens below ``far_chi2`` too: two
effects of 4x the noise each leave a reduced chi-square of 15 together, and
each fitted alone scored below 0 (seed 201680 of `benchmarks.diagnosis`: the
pair then scored 2523).  What such a round does show is the shares
of the excess each candidate removes.  When it is stuck (no candidate
accepted) with the current reduced chi-square above ``floor_chi2``, the
candidates that each remove at least ``pair_min_excess_fraction`` of the
excess or whose fit did not move from the current model at all (a start in a
flat spot while the other cause holds the misfit: seeds 202131 and 202479,
whose hidden rebound stayed at its start alone and was found in a pair), at
most ``pair_candidates`` of them, the most removing first, are each fitted
in pairs with every other candidate (the second of a pair can remove nothing
alone while the first holds the misfit: seed 205456, a force lag of 25x the
noise removing 44 % of the excess alone and a toe friction of 7x none, the
two together all of it).  The default admits every candidate of the library, since the
threshold below already pays for all ``C(m, 2)`` pairs (with the top four
only, seed 201759's pair, removing 99 % of a reduced chi-square of 116, was
never fitted).  A pair is scored against the current model like one candidate (its
gain on its own ``phi``, the parameters of both counted in ``(k - k_ref) ln
N``).  The pair is chosen among the ``C(m, 2)`` pairs of the ``m`` candidates
the round chooses from (the screening by share is data-driven, so the family is
every pair, not only those fitted): by the Bonferroni / extended-BIC reading
above, its threshold is ``decisive_score + 2 library_weight ln C(m, 2)``
(`SelectionRule.pair_threshold`; 16.7 for 8 candidates, against 14.2 for
one), which keeps the chance of a false pair at a single candidate's.  The
best passing pair is accepted when it also removes ``min_excess_fraction`` of
the excess and each of the two adds more than a forward round's threshold on
top of the other (what the backward check asks of a cause kept), with a
parameter the joint fit determines (a finite standard error).  A null
recording never gets there (its base model is at the floor), so nulls cost no
pair fits.

The floor.  The floor stop (``floor_chi2``) takes the residual left at it to be
the form mismatch of the causes found (the truth's shapes are not the
library's).  It cannot tell that from a second effect that the first cause
absorbed: an inertia change and a table release each reproduce nearly all of
the other's signature, and the first accepted can land below the floor with
the second still in the data.  A candidate that, fitted alone in the round that
accepted the last cause, removed at least ``floor_rival_fraction`` of that
round's excess and scored above that round's threshold is such an alternative
explanation of nearly everything; before stopping at the floor, each such
candidate is fitted on top of the current model and accepted by a forward
round's test (``threshold(m)``, a decisive share of the current excess, a
parameter the joint fit determines).  This is done only while the current
model's cost fails the chi-square test of white noise at ``floor_rival_level``
(cost above the upper 1 % point of chi-square with ``N - k`` degrees of
freedom, about ``1 + 2.3 sqrt(2/(N - k))`` in reduced chi-square): a residual
at the noise leaves a rival nothing to explain, and a rival fitted on it only
soaks up noise and form mismatch.  A single cause whose round had no such
rival stops at the floor as before (the round's other candidates removed a
part of the excess only, their fits on top would soak up form mismatch).

Decisions (`SelectionRule`): a candidate is accepted when its score exceeds
``threshold(m)`` (``decisive_score`` = 10: "very strong" evidence on the
Kass-Raftery BIC scale, for one candidate) and it explains at least
``min_excess_fraction`` of the current excess misfit
(or, far above the noise floor, ``far_chi2``, where few independent residuals
are left, when its score exceeds the library's share ``threshold(m) -
decisive_score`` alone and it explains at least
``far_min_excess_fraction`` of the excess),
the search stops when the reduced chi-square of the current model is at most
``floor_chi2`` (the residual has reached the noise floor).  Both values are
checked against null simulations in `benchmarks.diagnosis` (hidden-effect
cases with no effect), where no candidate may pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SelectionRule:
    """Thresholds of the forward selection (dimensionless; see module docstring)."""

    #: a candidate must improve the score by more than this (Kass-Raftery "very strong": 10) when
    #: it is the only one tried; a round of m candidates adds `library_penalty` (m) to it
    decisive_score: float = 10.0
    #: stop when the current model's reduced chi-square is at or below this (noise floor).  Null
    #: recordings sit near 1 (timing noise is in the weights); after the right cause(s) the seeded
    #: cases sit a little above, highest where the truth's shape differs most from the candidate's
    #: (a ringing rebound); an effect of 3x the noise adds about 9 (3^2) to it.  The reduced
    #: chi-squares of the null and seeded cases of `benchmarks.diagnosis` are not recorded in
    #: benchmarks/RESULTS.md (its "Diagnosis" section has the causes found with this value)
    floor_chi2: float = 2.0
    #: ... and must explain at least this share of the current model's excess misfit (cost minus
    #: its noise expectation N - k).  A true effect of 3-10x the noise explains nearly all of the
    #: excess it leaves; a candidate that soaks up part of another cause's shape mismatch explains a
    #: small share (both shares: the seeded cases of `benchmarks.diagnosis`, not recorded in
    #: benchmarks/RESULTS.md)
    min_excess_fraction: float = 0.3
    #: far above the noise floor (current reduced chi-square above this) the residual is model error,
    #: smooth in time: N (1 - rho)/(1 + rho) leaves a handful of independent residuals (on a lab
    #: flip against the paper model), and even a cause that removes most of the misfit cannot reach
    #: ``decisive_score`` (the paper model's missing gyroscopic term after table_contact: most of the
    #: cost goes, yet the score stays below it; the selection rounds' costs and scores are in the
    #: ``kickflip diagnose`` report of that flip, not in benchmarks/RESULTS.md).  There, a candidate
    #: with a positive score that explains at least ``far_min_excess_fraction`` of the excess misfit
    #: is accepted.  The seeded cases are far below this once their causes are in (see
    #: ``floor_chi2``), so this never decides them at the floor
    far_chi2: float = 20.0
    far_min_excess_fraction: float = 0.5
    #: two candidates whose scores differ by less than this explain the data equally well
    confound_margin: float = 10.0
    #: ... and so do two whose excess misfits differ by less than this many noise standard
    #: deviations of that difference (`planner.diagnosis.search._separation`: a one-sided
    #: non-nested test with the noise known; 2 is its 2.3 % level).  It was sqrt(confound_margin),
    #: 3.16 (0.08 %), under which single effects that a rival explained at z 2.1-3.0 were reported
    #: not identifiable (benchmarks/RESULTS.md, "Diagnosis")
    separation_z: float = 2.0
    #: |correlation| between two effects' parameters in a joint fit that makes them confounded
    strong_correlation: float = 0.95
    #: largest lag-1 autocorrelation used in phi (keeps phi finite)
    max_rho: float = 0.98
    #: weight of the library-size term of the threshold, ``2 library_weight ln m`` (module
    #: docstring: 1 is Bonferroni on the per-candidate test, the extended BIC with gamma = 1)
    library_weight: float = 1.0
    #: a round stuck above the floor (``floor_chi2``) fits pairs of its candidates that each explain
    #: ``pair_min_excess_fraction`` of the excess, at most this many of them (the most explaining
    #: first): up to C(pair_candidates, 2) fits (module docstring, "Pairs"; 8 is the whole built-in
    #: library of the rigid model)
    pair_candidates: int = 8
    #: ... that each explain at least this share of the excess alone (module docstring, "Pairs")
    pair_min_excess_fraction: float = 0.1
    #: at the noise floor, a candidate of the round that accepted the last cause which, alone, had
    #: explained at least this share of that round's excess and was decisive there is tried on top
    #: before the search stops (module docstring, "The floor")
    floor_rival_fraction: float = 0.9
    #: ... and only while the current model's cost fails the chi-square test of white noise at this
    #: level (cost above the upper ``floor_rival_level`` quantile of chi-square with N - k degrees of
    #: freedom): a residual the noise explains leaves a rival nothing to explain
    floor_rival_level: float = 0.01

    def library_penalty(self, n_candidates: int) -> float:
        """``2 library_weight ln m``: what a round of ``m`` candidates adds to the threshold."""
        return 2.0 * self.library_weight * float(np.log(max(int(n_candidates), 1)))

    def threshold(self, n_candidates: int) -> float:
        """The score a candidate must exceed in a round choosing among ``n_candidates``."""
        return self.decisive_score + self.library_penalty(n_candidates)

    def pair_threshold(self, n_candidates: int) -> float:
        """The score a pair of candidates must exceed when chosen among the ``C(m, 2)`` pairs of the
        round's ``m`` candidates: ``decisive_score + 2 library_weight ln C(m, 2)``."""
        m = max(int(n_candidates), 2)
        return self.decisive_score + self.library_penalty(m * (m - 1) // 2)


@dataclass(frozen=True)
class FitStats:
    """What the score needs from one fit."""

    cost: float
    n_params: int
    n_residuals: int
    chi2: float
    rho: float

    def phi(self, rule: SelectionRule) -> float:
        rho = float(np.clip(self.rho, 0.0, rule.max_rho))
        return max(1.0, self.chi2) * (1.0 + rho) / (1.0 - rho)


def lag1_autocorrelation(weighted_residual: np.ndarray) -> float:
    """Lag-1 autocorrelation of (K, 3) weighted residuals, pooled over the axes (mean removed)."""
    r = np.asarray(weighted_residual, float)
    if r.shape[0] < 3:
        return 0.0
    r = r - r.mean(axis=0, keepdims=True)
    den = float(np.sum(r * r))
    if den <= 0:
        return 0.0
    return float(np.sum(r[1:] * r[:-1]) / den)


def fit_stats(result, sigma_dps: np.ndarray) -> FitStats:
    """`FitStats` of a `planner.fit.FitResult`; ``sigma_dps`` (K, 3) the per-sample weights."""
    res = (np.asarray(result.fitted_dps) - np.asarray(result.measured_dps)) / np.asarray(sigma_dps)
    n = res.size
    k = int(result.n_params)
    cost = float(result.cost)
    return FitStats(cost, k, n, cost / max(n - k, 1), lag1_autocorrelation(res))


def score(reference: FitStats, candidate: FitStats, rule: SelectionRule) -> float:
    """Score of ``candidate`` (a model with more parameters) against ``reference``: > 0 is better."""
    gain = (reference.cost - candidate.cost) / candidate.phi(rule)
    extra = candidate.n_params - reference.n_params
    return float(gain - extra * np.log(candidate.n_residuals))


def rivalry(a: FitStats, b: FitStats, rule: SelectionRule) -> float:
    """How much better model ``a`` (the best candidate) explains the data than model ``b`` (another
    candidate on the same reference): their score difference on the scale of ``a``,
    ``(cost_b - cost_a)/phi_a - (k_a - k_b) ln N`` (> 0: ``a`` is better).

    Why not the difference of their scores: each score divides the cost it removes by its own
    ``phi``; when both remove a large misfit, a small difference in ``phi`` (residual
    autocorrelation) makes a difference of hundreds between two candidates whose fits are
    equally good.  On one scale the comparison is the quasi-BIC difference of the two models.
    The scale is the better model's, as in a quasi-likelihood comparison (its residual is the
    best estimate of what is left unexplained): a poor candidate's own ``phi`` (hundreds, for a
    smooth residual it leaves) would shrink any difference to nothing."""
    phi = a.phi(rule)
    return float((b.cost - a.cost) / phi - (a.n_params - b.n_params) * np.log(a.n_residuals))


def bic(stats: FitStats, phi: float) -> float:
    """Quasi-BIC of one fit on the scale ``phi`` (lower is better): cost/phi + k ln N."""
    return float(stats.cost / phi + stats.n_params * np.log(stats.n_residuals))
