"""The search's tests of a confounded pair on made-up fits (no fitting: fast).

Each "fit" is a fitted rate curve on one simulated recording (a signal plus white noise of unit
sigma), its cost computed from it, as `planner.fit` would."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from kickflip.planner.diagnosis.scoring import SelectionRule, rivalry
from kickflip.planner.diagnosis.search import DiagnosisSearch, _excess_explained, _max_corr, _separation
from kickflip.planner.diagnosis.workers import FitOutcome

RULE = SelectionRule()
SAMPLES = 20  # 60 residuals: a recording that ends shortly after the flick


class _Fits:
    """Hands out pre-made fits by effect set (the search's `LocalFits` interface)."""

    def __init__(self, results: dict[tuple[str, ...], SimpleNamespace]) -> None:
        self.results = results

    def fit_many(self, keys, _hints):
        return [FitOutcome(k, self.results.get(k)) for k in keys]


def _fit(measured: np.ndarray, fitted: np.ndarray, n_params: int) -> SimpleNamespace:
    return SimpleNamespace(
        fitted_dps=fitted,
        measured_dps=measured,
        n_params=n_params,
        cost=float(np.sum((fitted - measured) ** 2)),
        correlation=np.zeros((0, 0)),
        correlation_names=(),
        params={},
        stderr={},
    )


def _search(results: dict, candidates: tuple[str, ...]) -> DiagnosisSearch:
    search = DiagnosisSearch(_Fits(results), RULE, candidates, lambda _m: None)
    search.sigma_dps = np.ones((SAMPLES, 3))
    for key, r in results.items():
        search._record(FitOutcome(key, r))
    return search


def _recording(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, SAMPLES)[:, None]
    signal = 4.0 * np.exp(-3.0 * t) * np.array([[1.0, -0.5, 0.3]])
    return signal, signal + rng.standard_normal((SAMPLES, 3))


def test_two_fits_apart_by_less_than_the_noise_are_rivals_whatever_their_parameter_counts() -> None:
    signal, measured = _recording(3)
    # toe_friction (1 parameter) fits the signal; gyro_misalignment (3) a curve 1.5 sigma away in all
    nudge = 1.5 / np.sqrt(signal.size) * np.ones_like(signal)
    base, a, b = (), ("toe_friction",), ("gyro_misalignment",)
    results = {
        base: _fit(measured, np.zeros_like(signal), 3),
        a: _fit(measured, signal, 4),
        b: _fit(measured, signal + nudge, 6),
    }
    search = _search(results, ("toe_friction", "gyro_misalignment"))
    scores = {c: 100.0 for c in ("toe_friction", "gyro_misalignment")}
    # the two parameters more alone put the rival beyond the margin (2 ln 60 = 8.2 plus the cost gap)
    assert rivalry(search.stats[a], search.stats[b], RULE) >= RULE.confound_margin
    z = _separation(search.stats[a], search.stats[b], signal, signal + nudge, search.sigma_dps)
    gap = (search.stats[b].cost - 54) - (search.stats[a].cost - 56)
    assert np.isclose(z, gap / (2 * 1.5))
    assert z < np.sqrt(RULE.confound_margin)
    assert search._rivals("toe_friction", ["gyro_misalignment"], scores) == ["gyro_misalignment"]


def test_a_fit_far_beyond_the_noise_from_the_best_is_no_rival() -> None:
    signal, measured = _recording(4)
    far = 0.2 * signal  # 80 % of the signal missed: many noise deviations of cost
    base, a, b = (), ("toe_friction",), ("gyro_misalignment",)
    results = {
        base: _fit(measured, np.zeros_like(signal), 3),
        a: _fit(measured, signal, 4),
        b: _fit(measured, far, 6),
    }
    search = _search(results, ("toe_friction", "gyro_misalignment"))
    scores = {c: 100.0 for c in ("toe_friction", "gyro_misalignment")}
    z = _separation(search.stats[a], search.stats[b], signal, far, search.sigma_dps)
    assert z > np.sqrt(RULE.confound_margin)
    explained, excess = _excess_explained(search.stats, base, "gyro_misalignment")
    assert explained >= RULE.min_excess_fraction * excess  # a rival by its share: kept out by z alone
    assert rivalry(search.stats[a], search.stats[b], RULE) >= RULE.confound_margin
    assert search._rivals("toe_friction", ["gyro_misalignment"], scores) == []


def test_undetermined_parameters_are_no_evidence_of_correlation() -> None:
    names = ("inertia.scale_x", "inertia.scale_y", "gyro_scale.kx", "gyro_scale.ky")
    corr = np.eye(4)
    corr[:2, 2:] = corr[2:, :2] = np.nan  # the fit left the gyro scales undetermined
    result = SimpleNamespace(correlation=corr, correlation_names=names)
    assert np.isnan(_max_corr(result, "inertia", "gyro_scale"))
    corr[0, 3] = corr[3, 0] = -0.97
    assert np.isclose(_max_corr(result, "inertia", "gyro_scale"), 0.97)


def _withdraw_case(stand_in_share: float) -> DiagnosisSearch:
    """A search that reported gyro_scale / inertia while table_contact dominated the misfit, with
    gyro_scale as the stand-in next to the cause table_contact; the stand-in explains
    ``stand_in_share`` of what table_contact leaves."""
    signal, measured = _recording(5)
    t = np.linspace(0.0, 1.0, SAMPLES)[:, None]
    second = 2.5 * np.sin(6.0 * t) * np.array([[0.2, 1.0, -0.4]])
    measured = measured + second
    cause = signal + (1.0 - stand_in_share) * second
    results = {
        (): _fit(measured, np.zeros_like(signal), 3),
        ("table_contact",): _fit(measured, cause, 4),
        ("gyro_scale", "table_contact"): _fit(measured, signal + second, 7),
        ("table_contact", "inertia"): _fit(measured, cause, 7),
    }
    search = _search(results, ("gyro_scale", "inertia", "table_contact"))
    search.current = ("gyro_scale", "table_contact")
    search.causes = ["table_contact"]
    search.confounded = [SimpleNamespace(effects=("gyro_scale", "inertia"))]
    return search


def test_a_confounded_pair_the_final_model_does_not_need_is_withdrawn() -> None:
    search = _withdraw_case(stand_in_share=0.0)
    search.withdraw_unneeded_confounded()
    assert search.confounded == []
    assert search.current == ("table_contact",)
    assert search.causes == ["table_contact"]


def test_a_confounded_pair_whose_stand_in_the_final_model_needs_is_kept() -> None:
    search = _withdraw_case(stand_in_share=1.0)
    search.withdraw_unneeded_confounded()
    assert [c.effects for c in search.confounded] == [("gyro_scale", "inertia")]
    assert search.current == ("gyro_scale", "table_contact")


class _LocalMinimumFits(_Fits):
    """`_Fits` whose sets of ``stuck`` land at another local minimum when fitted from the library's
    default start (no start values given), at their optimum when started from given values."""

    def __init__(self, results: dict, stuck: dict) -> None:
        super().__init__(results)
        self.stuck = stuck

    def fit_many(self, keys, hints):
        return [
            FitOutcome(k, self.stuck[k] if k in self.stuck and not (h and h.start) else self.results.get(k))
            for k, h in zip(keys, hints, strict=True)
        ]


def test_a_joint_fit_stuck_above_the_best_alone_is_fitted_again_from_the_two_fits() -> None:
    # both effects hidden: the best alone leaves the second signal, the pair fits both; from the
    # default start the pair's fit stays where neither acts (a cost above the best's alone)
    signal, measured = _recording(6)
    t = np.linspace(0.0, 1.0, SAMPLES)[:, None]
    second = 3.0 * np.sin(5.0 * t) * np.array([[1.0, 0.4, -0.6]])
    measured = measured + second
    best, rival, pair = ("table_contact",), ("inertia",), ("table_contact", "inertia")
    params = {
        "table_contact.release_s": 0.3,
        "inertia.scale_x": 1.2,
        "inertia.scale_y": 1.2,
        "inertia.scale_z": 1.2,
    }
    singles = {
        (): _fit(measured, np.zeros_like(signal), 3),
        best: _fit(measured, signal, 4),
        rival: _fit(measured, 0.9 * signal, 6),
    }
    for r in singles.values():
        r.params = params
    optimum = _fit(measured, signal + second, 7)
    search = _search(singles, ("table_contact", "inertia"))
    search.fits = _LocalMinimumFits({**singles, pair: optimum}, {pair: _fit(measured, 0.5 * signal, 7)})
    decision = search.confounded_pair(
        "table_contact", "inertia", {"table_contact": 50.0, "inertia": 45.0}, {}
    )
    assert search.stats[pair].cost == optimum.cost
    assert decision is not None and decision.startswith("accepted")
    assert search.confounded == []
