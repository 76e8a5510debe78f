"""What the street fit and its diagnosis say when the readings do not decide (no fits: fast).

- the covariance keeps the spread a parameter's bounds allow along a combination the readings do
  not determine (a product of two parameters, as the flick's impulse and its lever), and gives the
  determined combination the error the readings give it;
- the diagnosis names neither of two candidates that explain the misfit equally well and says what
  separates them; it leaves out a gyro scale error beyond the datasheet's tolerance; it does not try
  the tail's contact on a window that starts after the tail left the ground.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import kickflip.planner.fit.street_diagnosis as sd
from kickflip.dynamics.effects import EFFECTS
from kickflip.planner.fit.street import street_covariance


def test_an_undetermined_product_keeps_the_spread_its_bounds_allow():
    rng = np.random.default_rng(7)
    t = rng.uniform(0.0, 1.0, 400)
    u = rng.normal(size=400)
    j0, y0 = 1.0, 0.09  # the readings see j * y only (and c): r_i = a (j y t_i + c u_i), unit noise
    a = 1000.0
    jac = a * np.column_stack([y0 * t, j0 * t, u])
    prior = np.array([14.0, 0.036, 5.0])
    cov = street_covariance(jac, 1.0, prior)
    se = np.sqrt(np.diag(cov))
    # along j -> j (1 + e), y -> y (1 - e) only the priors hold e
    e_sd = 1.0 / np.sqrt((j0 / prior[0]) ** 2 + (y0 / prior[1]) ** 2)
    assert se[0] == pytest.approx(j0 * e_sd, rel=0.05)
    assert se[1] == pytest.approx(y0 * e_sd, rel=0.05)
    # the product is what the readings determine: its error is theirs
    g = np.array([y0, j0, 0.0])
    assert np.sqrt(g @ cov @ g) == pytest.approx(1.0 / (a * np.sqrt(np.sum(t**2))), rel=0.02)
    assert se[2] == pytest.approx(1.0 / (a * np.sqrt(np.sum(u**2))), rel=0.02)
    # a misfit beyond the noise widens what the readings give, not the priors
    wide = np.sqrt(np.diag(street_covariance(jac, 3.0, prior)))
    assert wide[2] == pytest.approx(3.0 * se[2], rel=0.02)


N_ROWS = 100


def _fake_fit(window, effects, chi2, params=None, stderr=None):
    used = np.ones((N_ROWS, 3), bool)
    zeros = np.zeros((N_ROWS, 3))
    return SimpleNamespace(
        window=window,
        effects=tuple(effects),
        chi2=chi2,
        names=tuple(f"p{i}" for i in range(10 + 3 * len(effects))),
        used=used,
        fitted_dps=zeros,
        measured_dps=zeros,
        sigma_dps=np.ones(3),
        params=dict(params or {}),
        stderr=dict(stderr or {}),
        edge="heel",
        warnings=(),
        rms_dps=1.0,
        rms_flight_dps=1.0,
    )


def _diagnose(monkeypatch, chi2_of, params_of=None, start_s=1.0, takeoff_s=1.0, candidates=None):
    window = SimpleNamespace(
        time_s=np.linspace(0.0, 1.0, N_ROWS),
        free_fall_s=0.5,
        start_s=start_s,
        takeoff_s=takeoff_s,
        source="fake.csv",
        index=1,
        trick=SimpleNamespace(kind="kickflip"),
    )
    exp = SimpleNamespace(sensor=SimpleNamespace(delay_ms=0.0))
    tried = []

    def fake(window_, exp_, effects, **kw):
        tried.append(tuple(effects))
        key = tuple(effects)
        within = {f"gyro_scale.k{a}": 0.0 for a in "xyz"}, {f"gyro_scale.k{a}": 0.01 for a in "xyz"}
        p, s = (params_of or {}).get(key, within)
        return _fake_fit(window_, key, chi2_of.get(key, 5.0), p, s)

    monkeypatch.setattr(sd, "fit_trick", fake)
    listed = candidates or ("truck_inertia", "gyro_scale")
    return sd.diagnose_trick(window, exp, listed), tried


def test_two_candidates_that_explain_the_misfit_equally_are_not_named(monkeypatch):
    d, _ = _diagnose(monkeypatch, {(): 5.0, ("truck_inertia",): 1.0, ("gyro_scale",): 1.0})
    assert d.causes == ()
    pair = [c for c in d.not_identifiable if len(c["effects"]) == 2]
    assert len(pair) == 1 and set(pair[0]["effects"]) == {"truck_inertia", "gyro_scale"}
    assert pair[0]["collect"] == EFFECTS["truck_inertia"].separated_from["gyro_scale"]
    assert "not identifiable: " in d.verdict()
    assert d.to_json()["not_identifiable"][0]["effects"] == pair[0]["effects"]


def test_a_decisive_candidate_is_named(monkeypatch):
    d, _ = _diagnose(monkeypatch, {(): 5.0, ("truck_inertia",): 1.0, ("gyro_scale",): 2.0})
    assert d.causes == ("truck_inertia",)
    assert not [c for c in d.not_identifiable if len(c["effects"]) == 2]


def test_a_gyro_scale_beyond_the_datasheet_is_left_out(monkeypatch):
    scale = {f"gyro_scale.k{a}": 0.0 for a in "xyz"}
    se = {f"gyro_scale.k{a}": 0.01 for a in "xyz"}
    far = ({**scale, "gyro_scale.ky": 0.09}, se)  # 6 SE beyond 3 %
    d, _ = _diagnose(
        monkeypatch,
        {(): 5.0, ("truck_inertia",): 1.0, ("gyro_scale",): 0.9},
        {("gyro_scale",): far},
    )
    assert d.causes == ("truck_inertia",)
    assert set(d.implausible) == {"gyro_scale"} and "gyro_scale.ky" in d.implausible["gyro_scale"]
    near = ({**scale, "gyro_scale.ky": 0.045}, se)  # 1.5 SE beyond: plausible, and the better fit
    d, _ = _diagnose(
        monkeypatch,
        {(): 5.0, ("truck_inertia",): 1.0, ("gyro_scale",): 0.9},
        {("gyro_scale",): near},
    )
    assert d.causes == ("gyro_scale",) and not d.implausible


def test_the_tail_contact_after_the_detected_takeoff_is_tried_and_said_unseen_when_not_named(monkeypatch):
    listed = ("tail_contact", "truck_inertia")
    # the window starts after the detector's takeoff, the contact not in it: tried, not named, and
    # said not identifiable from this window
    d, tried = _diagnose(monkeypatch, {(): 5.0}, start_s=1.002, takeoff_s=1.0, candidates=listed)
    assert ("tail_contact",) in tried and not d.causes
    assert [c["effects"] for c in d.not_identifiable] == [["tail_contact"]]
    # the same window holding the contact's end (the takeoff dated early): named
    d, _ = _diagnose(
        monkeypatch, {(): 5.0, ("tail_contact",): 1.0}, start_s=1.002, takeoff_s=1.0, candidates=listed
    )
    assert d.causes == ("tail_contact",) and not d.not_identifiable
    d, tried = _diagnose(monkeypatch, {(): 5.0}, start_s=0.99, takeoff_s=1.0, candidates=listed)
    assert ("tail_contact",) in tried and not d.not_identifiable


def test_a_direction_only_the_priors_hold_keeps_its_spread_far_below_the_rounding():
    """Readings a billion times more precise than the priors (the flick's onset and duration against
    the foot's press time: column norms from 1e-5 to 1e6 in one fit): the priors' share of the
    information is then far below the rounding of J^T J, and the spread they give the undetermined
    product must still be theirs (forming J^T J gave a negative variance there)."""
    rng = np.random.default_rng(7)
    t = rng.uniform(0.0, 1.0, 400)
    j0, y0, a = 1.0, 0.09, 1e9
    jac = a * np.column_stack([y0 * t, j0 * t])
    prior = np.array([14.0, 0.036])
    var = np.diag(street_covariance(jac, 1.0, prior))
    e_sd = 1.0 / np.sqrt((j0 / prior[0]) ** 2 + (y0 / prior[1]) ** 2)
    np.testing.assert_allclose(var, [(j0 * e_sd) ** 2, (y0 * e_sd) ** 2], rtol=1e-3)
