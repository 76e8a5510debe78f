"""The model-selection score and the confounding table (no fitting: fast)."""

from __future__ import annotations

import itertools

import numpy as np

from kickflip.planner.diagnosis.confounding import separating_measurement
from kickflip.planner.diagnosis.phases import phase_misfit
from kickflip.planner.diagnosis.scoring import FitStats, SelectionRule, lag1_autocorrelation, rivalry, score
from kickflip.planner.diagnosis.search import PAPER_CANDIDATES, RIGID_CANDIDATES

RULE = SelectionRule()


def test_score_is_the_bic_difference_for_white_residuals_at_the_noise() -> None:
    n = 300
    ref = FitStats(cost=420.0, n_params=2, n_residuals=n, chi2=420.0 / 298, rho=0.0)
    cand = FitStats(cost=295.0, n_params=4, n_residuals=n, chi2=295.0 / 296, rho=0.0)
    # chi2 < 1 and rho = 0: phi = 1, so the score is BIC(ref) - BIC(cand) with the measured sigma
    assert np.isclose(score(ref, cand, RULE), (420.0 - 295.0) - 2 * np.log(n))


def test_score_discounts_gains_on_autocorrelated_model_error() -> None:
    # the same 10 % cost reduction of a large, smooth (autocorrelated) misfit: a plain BIC would call
    # it decisive (thousands), the scaled score does not
    n = 240
    ref = FitStats(cost=24000.0, n_params=2, n_residuals=n, chi2=100.0, rho=0.9)
    cand = FitStats(cost=21600.0, n_params=5, n_residuals=n, chi2=21600.0 / 235, rho=0.9)
    plain = (ref.cost - cand.cost) - 3 * np.log(n)
    assert plain > 1000
    assert score(ref, cand, RULE) < RULE.decisive_score


def _stats(cost: float, k: int, n: int, rho: float) -> FitStats:
    return FitStats(cost=cost, n_params=k, n_residuals=n, chi2=cost / (n - k), rho=rho)


def test_two_equally_good_fits_are_rivals_even_when_their_scores_differ_by_hundreds() -> None:
    # both candidates (three parameters each) remove a large misfit (cost 6800 -> ~155); their residual
    # autocorrelations differ a little, so each score's own phi makes them hundreds apart: on the
    # better one's scale they differ by the cost difference only
    n = 300
    ref = _stats(6800.0, 3, n, 0.5)
    a = _stats(152.0, 6, n, 0.35)
    b = _stats(158.0, 6, n, 0.5)
    assert score(ref, a, RULE) - score(ref, b, RULE) > 100
    r = rivalry(a, b, RULE)
    assert np.isclose(r, (158.0 - 152.0) / a.phi(RULE))
    assert 0 < r < RULE.confound_margin
    # a simpler rival with the same cost is better by the parameter penalty, 2 ln N
    c = _stats(152.0, 4, n, 0.35)
    assert np.isclose(rivalry(c, a, RULE), 2 * np.log(n))


def test_a_poor_candidate_is_no_rival_however_smooth_its_residual() -> None:
    # the best reaches the noise (cost 450 of 300 samples); a poor candidate leaves a large, smooth
    # residual (phi in the hundreds): on its own scale the two would look alike, on the best's they
    # are thousands apart
    n = 300
    a = _stats(450.0, 6, n, 0.2)
    poor = _stats(9000.0, 4, n, 0.995)
    assert (poor.cost - a.cost) / poor.phi(RULE) < RULE.confound_margin
    assert rivalry(a, poor, RULE) > 100 * RULE.confound_margin


def test_far_above_the_floor_a_cause_removing_most_of_the_misfit_is_accepted() -> None:
    from kickflip.planner.diagnosis.search import _decisive, _explains_most_far_from_floor

    # a smooth misfit ~1400x the noise (rho 0.96: N (1-rho)/(1+rho) ~ 5 independent residuals); a
    # candidate cutting the cost by 65 % scores below the decisive threshold, yet it is the cause
    n = 261
    ref = _stats(363_000.0, 3, n, 0.964)
    good = _stats(127_000.0, 4, n, 0.956)
    weak = _stats(300_000.0, 4, n, 0.956)  # 17 % of the excess: not enough
    stats = {("a",): ref, ("a", "good"): good, ("a", "weak"): weak}
    s_good, s_weak = score(ref, good, RULE), score(ref, weak, RULE)
    assert 0 < s_good < RULE.decisive_score
    assert not _decisive(stats, ("a",), "good", s_good, RULE)
    assert _explains_most_far_from_floor(stats, ("a",), "good", s_good, RULE)
    assert not _explains_most_far_from_floor(stats, ("a",), "weak", s_weak, RULE)
    # near the floor the BIC threshold alone decides: the same 65 % share of a small excess is not enough
    near = {("a",): _stats(300.0, 3, n, 0.1), ("a", "good"): _stats(250.0, 4, n, 0.1)}
    s_near = score(near[("a",)], near[("a", "good")], RULE)
    assert not _explains_most_far_from_floor(near, ("a",), "good", s_near, RULE)


def test_lag1_autocorrelation() -> None:
    rng = np.random.default_rng(1)
    white = rng.normal(size=(4000, 3))
    assert abs(lag1_autocorrelation(white)) < 0.05  # 1/sqrt(12000) ~ 0.01 sampling spread
    ar = np.zeros((4000, 3))
    for k in range(1, 4000):
        ar[k] = 0.8 * ar[k - 1] + white[k]
    assert abs(lag1_autocorrelation(ar) - 0.8) < 0.05


def test_every_pair_has_a_separating_measurement() -> None:
    for a, b in itertools.combinations(PAPER_CANDIDATES, 2):
        text = separating_measurement(a, b)
        assert isinstance(text, str) and len(text) > 20
        assert separating_measurement(b, a) == text
    assert "gyroscopic_coupling" in PAPER_CANDIDATES and "gyroscopic_coupling" not in RIGID_CANDIDATES


def test_phase_misfit_splits_flick_contact_and_flight() -> None:
    t = np.arange(0.0, 0.5, 0.005)
    res = np.zeros((len(t), 3))
    res[(t >= 0.1) & (t <= 0.13), 0] = 2.0  # a roll miss during the flick only
    res[t > 0.2, 2] = -1.0  # a yaw bias in free flight
    m = phase_misfit(t, res, np.array([0.2, 0.2, 0.2]), 0.1, 0.13, 0.15)
    assert np.isclose(m.rms_dps["flick"]["x"], 2.0)
    assert np.isclose(m.x_noise["flick"]["x"], 10.0)
    assert m.rms_dps["contact"]["x"] == 0.0
    assert m.mean_dps["free_flight"]["z"] < -0.5
    assert m.worst()[:2] == ("flick", "x")
