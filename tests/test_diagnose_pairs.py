"""The selection's decisions on a linear stand-in for the fits (no CasADi, no IPOPT: fast).

Each candidate effect is a set of smooth signatures, one per parameter (random low-frequency sines on
the three axes); fitting a set of effects is linear least squares on their signatures, with white
noise of unit sigma.  The forward search (`DiagnosisSearch`) runs on these fits unchanged."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from kickflip.dynamics.effects import EFFECTS
from kickflip.planner.diagnosis.scoring import SelectionRule
from kickflip.planner.diagnosis.search import DiagnosisSearch, candidates_for
from kickflip.planner.diagnosis.workers import FitOutcome

#: the lab candidates with one form each (the linear stand-in has no forms)
CANDIDATES = tuple(n for n in candidates_for("rigid") if not EFFECTS[n].forms)
N_SAMPLES = 200
BASE_PARAMS = 3


def _signatures(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Each candidate's signatures, (parameters, samples, 3): smooth, unit RMS."""
    t = np.linspace(0.0, 1.0, N_SAMPLES)
    out = {}
    for name in CANDIDATES:
        cols = []
        for _ in EFFECTS[name].param_names:
            f = rng.uniform(0.5, 2.5, 3)
            phase = rng.uniform(0.0, 2 * np.pi, 3)
            s = np.sin(2 * np.pi * f * t[:, None] + phase) * rng.uniform(0.2, 1.0, 3)
            cols.append(s / np.sqrt(np.mean(s**2)))
        out[name] = np.asarray(cols)
    return out


class LinearFits:
    """`LocalFits` for the stand-in: a set of effects is fitted by least squares on its signatures."""

    def __init__(self, signatures: dict[str, np.ndarray], measured: np.ndarray) -> None:
        self.signatures, self.measured = signatures, measured

    def _fit(self, effects: tuple[str, ...]):
        names = [n for e in effects for n in EFFECTS[e].param_names]
        y = self.measured.ravel()
        if names:
            x = np.column_stack([c.ravel() for e in effects for c in self.signatures[e]])
            coef, *_ = np.linalg.lstsq(x, y, rcond=None)
            fitted = (x @ coef).reshape(self.measured.shape)
            cov = np.linalg.inv(x.T @ x)
            se = np.sqrt(np.diag(cov))
            corr = cov / np.outer(se, se)
        else:
            coef, fitted, se, corr = np.zeros(0), np.zeros_like(self.measured), np.zeros(0), np.zeros((0, 0))
        cost = float(np.sum((fitted - self.measured) ** 2))
        return SimpleNamespace(
            fitted_dps=fitted,
            measured_dps=self.measured,
            sigma_dps=np.ones_like(self.measured),
            cost=cost,
            n_params=BASE_PARAMS + len(names),
            rms_dps=float(np.sqrt(np.mean((fitted - self.measured) ** 2))),
            params=dict(zip(names, coef, strict=True)),
            stderr=dict(zip(names, se, strict=True)),
            correlation_names=tuple(names),
            correlation=corr,
        )

    def base(self):
        return self._fit(()), None

    def fit_many(self, sets, hints=None):
        return [FitOutcome(tuple(s), self._fit(tuple(s))) for s in sets]


def _recording(hidden: dict[str, float], seed: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The candidates' signatures and a recording holding ``hidden`` (effect -> RMS of its signature
    in noise units)."""
    rng = np.random.default_rng(seed)
    sig = _signatures(rng)
    measured = rng.standard_normal((N_SAMPLES, 3))
    for name, size in hidden.items():
        w = rng.standard_normal(len(sig[name]))
        part = np.tensordot(w, sig[name], axes=1)
        measured += size * part / np.sqrt(np.mean(part**2))
    return sig, measured


def _search(hidden: dict[str, float], seed: int, fits_class=None, **fits_kw) -> DiagnosisSearch:
    """The search on a recording holding ``hidden`` (`_recording`), fitted by ``fits_class``."""
    sig, measured = _recording(hidden, seed)
    fits = (fits_class or LinearFits)(sig, measured, **fits_kw)
    search = DiagnosisSearch(fits, SelectionRule(), CANDIDATES, lambda _m: None)
    search.fit_base()
    while search.forward_round():
        pass
    search.backward_check()
    return search


def test_two_effects_that_stall_every_single_candidate_are_found_as_a_pair() -> None:
    # two effects of 8x the noise: each candidate alone leaves the other's smooth residual (reduced
    # chi-square ~65, lag-1 autocorrelation ~1), so no single one scores decisively
    search = _search({"toe_friction": 8.0, "gyro_scale": 8.0}, seed=3)
    first = search.rounds[0]
    assert max(first.scores.values()) < first.threshold
    assert sorted(search.causes) == ["gyro_scale", "toe_friction"]
    assert any(r.decision.startswith("accepted as a pair") for r in search.rounds)


def test_a_stalled_pair_below_far_chi2_is_found_too() -> None:
    # two effects of 3x the noise: together a reduced chi-square of about 12, between the floor and
    # far_chi2, and still every candidate alone scores below the round's threshold (seed 201680 of
    # benchmarks.diagnosis was such a recording: nothing named at a reduced chi-square of 15)
    search = _search({"toe_friction": 3.0, "gyro_scale": 3.0}, seed=1)
    rule, first = search.rule, search.rounds[0]
    assert rule.floor_chi2 < search.stats[()].chi2 < rule.far_chi2
    assert max(first.scores.values()) < first.threshold
    assert sorted(search.causes) == ["gyro_scale", "toe_friction"]


def test_a_null_recording_costs_no_pair_fits() -> None:
    search = _search({}, seed=4)
    assert search.causes == [] and search.n_fits == 1


def _fit_with_nuisance(lag_like: bool):
    """A fit of force_lag and gyro_scale whose information has one exact null direction: the lag
    against the force record's shift (a nuisance), or (``lag_like`` False) against gyro_scale.kx."""
    names = ("force_lag.lag_s", "gyro_scale.kx", "gyro_scale.ky", "gyro_scale.kz", "force.shift_s")
    rng = np.random.default_rng(5)
    jac = rng.standard_normal((300, len(names)))
    jac[:, 0] = jac[:, 4 if lag_like else 1]
    return SimpleNamespace(
        params=dict.fromkeys(names, 0.0),
        stderr={
            n: (np.inf if n in ("force_lag.lag_s", "force.shift_s" if lag_like else "gyro_scale.kx") else 1.0)
            for n in names
        },
        correlation_names=names,
        correlation=np.full((len(names), len(names)), np.nan),
        information=jac.T @ jac,
    )


def test_an_effect_that_trades_only_against_a_nuisance_is_still_determined() -> None:
    from kickflip.planner.diagnosis.search import _determined, _max_corr

    nuisance = _fit_with_nuisance(lag_like=True)
    assert _determined(nuisance, "force_lag", ("gyro_scale",))
    assert _max_corr(nuisance, "force_lag", "gyro_scale") < 0.5
    # a lag that trades against the other effect of the fit is not
    other = _fit_with_nuisance(lag_like=False)
    assert not _determined(other, "force_lag", ("gyro_scale",))
    assert not _max_corr(other, "force_lag", "gyro_scale") < 0.95


class StuckAloneFits(LinearFits):
    """A stand-in whose fit of ``stuck`` without ``partner`` stops in a poor local minimum: it is
    fitted on the first twentieth of the samples only (a nonlinear fit whose start sat where another
    cause held the misfit), so alone it explains next to nothing of what it does in the data."""

    def __init__(self, signatures, measured, stuck: str, partner: str) -> None:
        super().__init__(signatures, measured)
        self.stuck, self.partner = stuck, partner

    def _fit(self, effects):
        if self.stuck not in effects or self.partner in effects:
            return super()._fit(effects)
        keep = np.arange(N_SAMPLES) < N_SAMPLES // 20
        sig = dict(self.signatures)
        sig[self.stuck] = self.signatures[self.stuck] * keep[None, :, None]
        return LinearFits(sig, self.measured)._fit(effects)


def test_a_pair_whose_second_explains_nothing_alone_is_found() -> None:
    # seed 205456 of benchmarks.diagnosis: a force lag of 25x the noise explained 44 % of the excess
    # alone, a toe friction of 7x none; the pair round paired only candidates that each explain a
    # tenth of the excess, so the pair was never fitted and nothing was named at a reduced
    # chi-square of 146.  Each candidate that does is now paired with every other one.
    hidden = {"toe_friction": 6.0, "gyro_scale": 3.0}
    search = _search(hidden, 7, StuckAloneFits, stuck="toe_friction", partner="gyro_scale")
    first = search.rounds[0]
    # the stuck candidate explains less than the pair round's share alone, and no one is decisive
    assert search._share((), "toe_friction") < search.rule.pair_min_excess_fraction
    assert max(first.scores.values()) < first.threshold
    assert sorted(search.causes) == ["gyro_scale", "toe_friction"]


def _smooth(rng: np.random.Generator) -> np.ndarray:
    """One smooth signature of unit RMS, (samples, 3), like `_signatures`'s."""
    t = np.linspace(0.0, 1.0, N_SAMPLES)
    s = np.sin(2 * np.pi * rng.uniform(0.5, 2.5, 3) * t[:, None] + rng.uniform(0.0, 2 * np.pi, 3))
    return s / np.sqrt(np.mean(s**2))


def test_a_wrong_pair_near_the_floor_is_swapped_for_the_true_pair() -> None:
    # seed 206106 of benchmarks.diagnosis: an inertia change and a toe friction (7x the noise each)
    # were named gyro_misalignment and air_drag, whose pair left a reduced chi-square of 1.66 (below
    # the floor, failing the chi-square test); each true cause swapped in alone was worse than the
    # one it replaced.  Here inertia's first signature is most of the two true ones, and gyro_scale's
    # most of what inertia leaves.
    rng = np.random.default_rng(11)
    sig = _signatures(rng)
    a, b = 6.0 * sig["toe_friction"][0], 6.0 * sig["force_lag"][0]
    r1, r2 = 1.8 * _smooth(rng), 0.8 * _smooth(rng)
    sig["inertia"][0] = a + b - r1 - r2
    sig["gyro_scale"][0] = r1
    measured = a + b + rng.standard_normal((N_SAMPLES, 3))
    search = DiagnosisSearch(LinearFits(sig, measured), SelectionRule(), CANDIDATES, lambda _m: None)
    search.fit_base()
    while search.forward_round():
        pass
    search.backward_check()
    assert sorted(search.causes) == ["gyro_scale", "inertia"]  # the greedy order's pair
    wrong = search.stats[tuple(search.causes)].chi2
    assert 1.2 < wrong < search.rule.floor_chi2
    search.swap_look_alikes()
    search.swap_pair()
    assert sorted(search.causes) == ["force_lag", "toe_friction"]
    assert search.stats[tuple(search.causes)].chi2 < wrong
