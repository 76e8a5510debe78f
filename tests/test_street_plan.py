"""``kickflip plan --from REC --trick N``: the plan for one rider's trick, from its measured pop state.

The sessions come from ``kickflip.testing.street`` (its own truth model), drawn from fixed seeds;
each plan is re-simulated by ``kickflip.testing.street_plan_resim`` (NumPy + SciPy DOP853, no code
of ``kickflip.dynamics``): the target roll within the issue's +-2 deg, the report's roll and peak
pitch within 0.02 deg of the re-simulation and its push's world direction at the pulse's middle
within 0.01 deg (the planner's RK4 differs from DOP853 by about 1e-4 deg, so a failure is a wrong
model, a wrong start state, a wrong report or a flick the JSON does not describe fully).

The street fit and the planning NLP compile once per process into the suite's private cache (tens of
seconds each, more than this file's whole run uncompiled); the tests in the default run therefore
fit and plan with CasADi's interpreter (``KICKFLIP_COMPILE=0``: the same functions, the same
numbers), and the end-to-end study runs the command as a user does, compiled.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import kickflip
from kickflip.dynamics.simulate import theta_for
from kickflip.planner.cli import main
from kickflip.planner.plan.street_problem import FLICK, StreetPlanProblem, _params, street_flight_function
from kickflip.planner.plan.street_report import change
from kickflip.planner.plan.street_scatter import RiderScatter, draws
from kickflip.planner.plan.street_solve import solve_street_plan
from kickflip.sensing.sessions import session_experiment
from kickflip.street_plan import StreetPlan
from kickflip.testing.street import generate_session
from kickflip.testing.street_plan_resim import resimulate_street_plan, street_plan_errors


@pytest.fixture(scope="module", autouse=True)
def _interpreted():
    mp = pytest.MonkeyPatch()
    mp.setenv("KICKFLIP_COMPILE", "0")
    yield
    mp.undo()


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A regular rider's session with one kickflip at 100 Hz (the IMU misoriented and off-centre; the
    lowest rate of the issue keeps the uncompiled fit short)."""
    s = generate_session(11, duration_s=8.0, n_tricks=1, kinds="kickflip", stance="regular", rate_hz=100.0)
    csv, toml = s.write(tmp_path_factory.mktemp("street-plan"), "kickflip")
    return csv, toml, kickflip.load_recording(csv, toml)


@pytest.fixture(scope="module")
def problem(session):
    rec = session[2]
    return StreetPlanProblem(kickflip.fit(rec, trick=1), rec.experiment)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_plans_flight_is_the_independent_integrators_board_fixed_push(seed):
    # the plan's flight (its one model, the street fit's push fixed in the deck, of any shape) against the
    # re-simulator's own equations, from a tilted spinning start: a push of random shape, point and tilt
    rng = np.random.default_rng(seed)
    exp = session_experiment()
    q = rng.normal(size=4) * [4.0, 1.0, 1.0, 1.0]
    q /= np.linalg.norm(q)
    rates = rng.normal(0.0, 6.0, 3)  # rad/s, as after a pop
    start, target = 2.0, 2.0 + rng.uniform(0.3, 0.45)
    z = FLICK.pack(
        impulse_Ns=rng.uniform(0.5, 2.5),
        onset_s=start + rng.uniform(0.0, 0.03),
        duration_s=rng.uniform(0.006, 0.04),
        point_x_m=rng.uniform(0.05, 0.33),
        point_y_m=rng.uniform(-0.1, 0.1),
        dir_p=rng.uniform(-0.5, 0.5),
        dir_q=rng.uniform(-0.5, 0.5),
    )
    shape = rng.uniform(-0.5, 1.0)
    x0 = np.zeros(13)
    x0[:4], x0[4:7] = q, rates
    p = _params(13).pack(
        x0=x0, theta=theta_for(exp, (), None, "rigid"), shape=shape, start_s=start, target_s=target
    )
    roll, measure, _, _ = (np.asarray(a).ravel() for a in street_flight_function((8, 24, 160))(z, p))
    v = FLICK.unpack(z)
    u = np.array([v["dir_p"], v["dir_q"], -1.0])
    flick = {
        "impulse_Ns": v["impulse_Ns"],
        "onset_s": v["onset_s"],
        "duration_s": v["duration_s"],
        "shape": shape,
        "point_m": [v["point_x_m"], v["point_y_m"]],
        "direction_body": list(u / np.linalg.norm(u)),
    }
    data = {
        "start": {
            "model_start_s": start,
            "initial_quat": list(q),
            "initial_rate_dps": list(np.degrees(rates)),
            "inertia_kgm2": list(exp.board.inertia),
        },
        "target_time_s": target,
        "plan": flick,
    }
    ref = resimulate_street_plan(data)
    # (the same unwrapped branch from the same start: the rolls at the target agree as numbers)
    assert np.degrees(roll[-1]) == pytest.approx(ref["roll_deg"][-1], abs=1e-3)
    assert np.degrees(np.arcsin(measure[-1])) == pytest.approx(ref["pitch_deg"][-1], abs=1e-3)


@pytest.mark.slow
def test_the_plan_lands_its_trick_in_an_independent_integrator(problem):
    sol = solve_street_plan(problem, extra_starts=0)
    data = StreetPlan(problem, sol, None, (1,)).to_json()
    err = street_plan_errors(data)
    assert abs(err["roll_error_deg"]) <= 2.0, err
    for which in ("plan", "inferred"):  # the rider's own flick too: the comparison is like for like
        assert abs(err[f"{which}_report_roll_deg"]) <= 0.02, err
        assert abs(err[f"{which}_report_pitch_deg"]) <= 0.02, err
        assert err[f"{which}_report_direction_deg"] <= 0.01, err
    # the rider's flick is the street fit's, in its form: the push fixed in the deck (its tilts in the
    # board's frame), the fitted shape, the same point, impulse and timing
    fit, inf = problem.fit, data["inferred"]
    p = fit.params
    assert inf["direction_board_tilt"] == pytest.approx([p["flick.dir_p"], p["flick.dir_q"]], abs=1e-12)
    assert inf["shape"] == data["plan"]["shape"] == pytest.approx(p["flick.shape"], abs=1e-12)
    assert inf["point_m"] == pytest.approx([p["flick.point_x_m"], p["flick.point_y_m"]], abs=1e-12)
    assert inf["impulse_Ns"] == pytest.approx(p["flick.impulse_Ns"], rel=1e-12)
    assert inf["onset_s"] == pytest.approx(p["flick.onset_s"], abs=1e-12)
    # ... so in the plan's model it has the roll impulse the street fit inferred (to the fit's own
    # quadrature of the pulse over its RK4 substeps)
    roll = inf["angular_impulse_Nms"][0]
    assert abs(roll - fit.derived["roll_impulse_Nms"]) <= 0.05 * abs(fit.derived["roll_impulse_Nms"])
    assert data["change"]["roll_impulse"]["rider_Nms"] == pytest.approx(roll)
    # the plan starts from the measured state at the window's start, not from rest
    assert data["start"]["model_start_s"] == pytest.approx(problem.window.start_s)
    assert max(abs(v) for v in data["start"]["initial_rate_dps"]) > 50.0
    # least peak pitch: never worse than the rider's flick where that lands the trick too (the
    # rider's flick is the solver's start), and inside the [plan] bounds
    if abs(data["inferred"]["roll_deg"] - data["target_roll_deg"]) <= 0.05:
        assert data["max_abs_pitch_deg"] <= data["inferred"]["max_abs_pitch_deg"] + 1e-3
    lo, hi = problem.bounds()
    assert np.all(sol.z >= lo - 1e-9) and np.all(sol.z <= hi + 1e-9)
    assert data["plan"]["peak_force_N"] <= problem.force_max_N * (1 + 1e-6)
    assert data["plan"]["direction_from_normal_deg"] <= problem.experiment.plan.cone_deg + 1e-6


@pytest.mark.slow  # the street fit of the fixture (shared with the test above)
def test_the_change_is_said_in_words_and_numbers(problem):
    r = FLICK.unpack(problem.rider)
    out = 1.0 if r["point_y_m"] >= 0 else -1.0
    z = FLICK.pack(
        **{
            **r,
            "point_x_m": r["point_x_m"] + 0.012,
            "impulse_Ns": 1.15 * r["impulse_Ns"],
            "dir_q": math.tan(math.atan(r["dir_q"]) + out * math.radians(10.0)),
            "onset_s": r["onset_s"] - 0.006,
        }
    )
    c = change(problem, z)
    n = c["numbers"]
    assert n["point_x_mm"] == pytest.approx(12.0) and n["impulse_pct"] == pytest.approx(15.0)
    assert n["tilt_out_board_deg"] == pytest.approx(10.0) and n["onset_ms"] == pytest.approx(-6.0)
    assert n["tilt_nose_board_deg"] == pytest.approx(0.0, abs=1e-9)
    words = " ".join(c["words"])
    for phrase in ("12 mm nearer the nose", "15 % harder", "10 deg further out", "6 ms earlier"):
        assert phrase in words and phrase in c["sentence"]
    assert "the same duration" in c["words"] and "duration" not in c["sentence"]
    # no change at all is said so
    assert "no change" in change(problem, problem.rider)["sentence"]


def test_the_scatter_draws_have_the_riders_spread():
    # three inferred flicks (as deviations): the draws' covariance is theirs, in their span only
    rng = np.random.default_rng(3)
    rows = rng.normal(0.0, 1.0, (3, 7)) * np.array([0.2, 0.005, 0.004, 0.01, 0.008, 0.1, 0.1])
    sc = RiderScatter((1, 2, 3), rows)
    d = draws(sc, 40_000, seed=1)
    assert np.allclose(np.cov(d, rowvar=False), sc.covariance, atol=0.05 * np.max(np.abs(sc.covariance)))
    centred = rows - rows.mean(axis=0)
    basis = np.linalg.svd(centred, full_matrices=False)[2][:2]  # rank n - 1 = 2
    residual = d - (d @ basis.T) @ basis
    assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(d))  # none outside it


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["plan", "--trick", "1"], "give --from"),
        (["plan", "--from", "{csv}"], "give --trick"),
        (["plan", "--from", "missing.csv", "--trick", "1"], "no such recording"),
        (["plan", "--from", "{csv}", "--trick", "1", "--vary", "force"], "--vary"),
        (["plan", "--from", "{csv}", "--trick", "1", "--model", "paper"], "--model paper"),
        (["plan", "--from", "{csv}", "--trick", "1", "--mc", "5"], "--mc"),
        (["plan", "--from", "{csv}", "--trick", "7"], "--trick 1 to 1"),
        (["plan", "--from", "{csv}", "--trick", "1", "--kind", "tre_flip"], "scoop"),
        (["plan", "--from", "{csv}", "--trick", "1", "--plot", "{out}.txt"], "figure"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(session, tmp_path, capsys, args, says):
    out = tmp_path / "plan"
    argv = [a.format(csv=session[0], out=out) for a in args] + ["--json", str(out) + ".json"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("kickflip: error:") and says in err[-1], err
    assert "Traceback" not in "\n".join(err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.study
def test_plan_from_the_command_line_with_the_riders_scatter(tmp_path, monkeypatch):
    monkeypatch.delenv("KICKFLIP_COMPILE")  # as a user runs it: compiled
    # two kickflips of one rider: the plan of each lands in the independent integrator, the figure
    # is written, the robustness under the scatter of the two inferred flicks is given
    s = generate_session(5, duration_s=16.0, n_tricks=2, kinds="kickflip", stance="regular", rate_hz=250.0)
    csv, toml = s.write(tmp_path, "two")
    for n in (1, 2):
        out, fig = tmp_path / f"plan{n}.json", tmp_path / f"plan{n}.png"
        assert main(["plan", "--from", str(csv), "--meta", str(toml), "--trick", str(n), "--json", str(out),
                     "--plot", str(fig), "--mc", "500"]) == 0  # fmt: skip
        data = json.loads(out.read_text())
        assert fig.stat().st_size > 10_000
        assert abs(street_plan_errors(data)["roll_error_deg"]) <= 2.0
        sc = data["scatter"]
        assert sc is not None and sc["tricks"] == [1, 2] and sc["n"] == 500
        for who in ("plan", "rider"):
            assert 0.0 <= sc[who]["landed_share"] <= 1.0
    # another kind from the same state: a heelflip and a double kickflip land too
    rec = kickflip.load_recording(csv, toml)
    for kind in ("heelflip", "double_kickflip"):
        data = kickflip.plan_from(rec, 1, kind=kind, scatter=False).to_json()
        assert data["kind"] == kind and abs(street_plan_errors(data)["roll_error_deg"]) <= 2.0
