"""Look-alikes at the noise floor, on the linear stand-in for the fits of `test_diagnose_pairs` (no
CasADi, no IPOPT: fast): a candidate resembling a true cause accepted in its place by the greedy
forward order is replaced (`DiagnosisSearch.swap_look_alikes`), and one kept only because a smaller
model's fit stuck at its start is dropped (`DiagnosisSearch.refit_from` in the backward check)."""

from __future__ import annotations

import numpy as np
from test_diagnose_pairs import CANDIDATES, N_SAMPLES, LinearFits, _signatures

from kickflip.dynamics.effects import EFFECTS
from kickflip.planner.diagnosis.scoring import SelectionRule
from kickflip.planner.diagnosis.search import DiagnosisSearch, run_search


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.sqrt(np.mean(x**2))


def _stray(rng: np.random.Generator) -> np.ndarray:
    """A smooth shape of unit RMS that no candidate of the stand-in has (faster than theirs)."""
    t = np.linspace(0.0, 1.0, N_SAMPLES)[:, None]
    return _unit(np.sin(2 * np.pi * rng.uniform(4.0, 6.0, 3) * t + rng.uniform(0.0, 2 * np.pi, 3)))


def _part(sig: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One random combination of an effect's signatures, unit RMS: what a hidden effect leaves."""
    return _unit(np.tensordot(rng.standard_normal(len(sig)), sig, axes=1))


class LinearSession(LinearFits):
    """The stand-in as a fit session (`run_search` takes it as it takes a `FitSession`), optionally
    with a fit that sticks at its start: ``stuck`` fitted alone from the default start stays at
    neutral (a table release whose default start sits in a flat spot of the cost); in a set with
    another effect, or started from given values of its parameters, it is fitted."""

    events = None

    def __init__(self, signatures, measured, stuck: str | None = None) -> None:
        super().__init__(signatures, measured)
        self.stuck = stuck

    def base(self, strict: bool = True):
        return self._fit(())

    def fit(self, effects, strict: bool = True, fixed=None, start=None, choose_forms: bool = True):
        effects = tuple(effects)
        if self.stuck is not None and effects == (self.stuck,):
            if not any(n in (start or {}) for n in EFFECTS[self.stuck].param_names):
                r = self._fit(())
                r.n_params += len(EFFECTS[self.stuck].param_names)
                return r
        return self._fit(effects)


def _run(session: LinearSession) -> DiagnosisSearch:
    """The whole search (`run_search`) on the stand-in."""
    search, _ext, _listed = run_search(session, "rigid", SelectionRule(), CANDIDATES, 1, lambda _m: None)
    return search


def test_a_look_alike_accepted_first_is_replaced_by_the_true_cause() -> None:
    # two effects hidden, 5x the noise each; a third candidate's first signature holds the second
    # effect, half the first and a little of a shape the data lack: alone it explains more than
    # either true cause, so the greedy order takes it first, adds the first effect, and the model
    # sits at the noise floor with the look-alike where the second effect belongs
    rng = np.random.default_rng(11)
    a, b, look = "toe_friction", "force_lag", "gyro_scale"
    sig = _signatures(rng)
    pa, pb = _part(sig[a], rng), _part(sig[b], rng)
    stray = _stray(rng)
    sig[a], sig[b] = pa[None], pb[None]
    sig[look] = np.concatenate([_unit(pb + 0.5 * pa + 0.15 * stray)[None], sig[look][1:]])
    measured = rng.standard_normal((N_SAMPLES, 3)) + 5.0 * pa + 5.0 * pb
    search = _run(LinearSession(sig, measured))
    assert search.rounds[0].chosen == look
    assert sorted(search.causes) == sorted([a, b])
    assert any(r.decision.startswith(f"swapped {look} for {b}") for r in search.rounds)


def test_a_look_alike_kept_only_by_a_stuck_fit_is_dropped() -> None:
    # one effect hidden, 8x the noise, whose fit alone sticks at its start: a look-alike (its first
    # signature the effect's, plus some of another shape) is accepted first, the effect on top of
    # it; without the look-alike the effect, fitted again from the full model's values, explains
    # everything, so the look-alike is redundant
    rng = np.random.default_rng(12)
    true, look = "gyro_misalignment", "inertia"
    sig = _signatures(rng)
    pt = _part(sig[true], rng)
    sig[look] = np.concatenate([_unit(pt + 0.3 * _stray(rng))[None], sig[look][1:]])
    measured = rng.standard_normal((N_SAMPLES, 3)) + 8.0 * pt
    search = _run(LinearSession(sig, measured, stuck=true))
    assert search.rounds[0].chosen == look
    assert search.causes == [true]
    assert any(r.decision == f"removed {look}: redundant" for r in search.rounds)


def test_a_true_pair_is_left_alone() -> None:
    # two effects hidden with independent shapes: no swap is better, both are kept
    rng = np.random.default_rng(13)
    sig = _signatures(rng)
    measured = rng.standard_normal((N_SAMPLES, 3))
    for name in ("air_drag", "toe_friction"):
        measured += 6.0 * _part(sig[name], rng)
    search = _run(LinearSession(sig, measured))
    assert sorted(search.causes) == ["air_drag", "toe_friction"]
    assert not any(r.decision.startswith("swapped") for r in search.rounds)
