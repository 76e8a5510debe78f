"""Trick kinds in the planner, re-simulated by an INDEPENDENT integrator (plain numpy + scipy DOP853).

The reference below shares no code with ``kickflip.dynamics``: Euler's equations with quaternion
kinematics (``tests/test_plan_resim.py``'s rotation matrix), the flick as a rectangular pulse and
the back foot's scoop as the raised cosine of docs/interfaces.md (a force ``F sin^2(pi s)`` along a
world direction at a body point on the tail), integrated piecewise between the pulses' edges with
DOP853 at rtol 1e-10.  Roll and heading are the ZYX roll and yaw, unwrapped, as ``kickflip tricks``
reads a trick (the deck normal's turns and the nose's heading): a combined flip and shove is a
precessing rigid body, and its body-x integral is not its roll.

Tolerances: the issue's acceptance line (target roll and heading within +-2 deg) and the report's
numbers within 1 deg of the re-simulation; the planner's RK4 differs from DOP853 by far less, so a
failure is a wrong model, a wrong target or a wrong report.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_plan_resim import _quat_rot

from kickflip.dynamics.board import STREET_BOARD
from kickflip.dynamics.trick_kinds import PLAN_KINDS, trick_target
from kickflip.planner.cli import main
from kickflip.sensing.sessions.kinds import classify

STREET = '[board]\npreset = "street"\n'


def resimulate_trick(plan: dict, inertia, dt_s: float = 2e-4) -> dict[str, np.ndarray]:
    """Times and unwrapped roll, pitch, heading (deg) of a plan JSON's flick and scoop from rest, level."""
    inertia_v = np.asarray(inertia, float)
    r, u = np.asarray(plan["point_m"], float), np.asarray(plan["direction"], float)
    f0, f1 = plan["start_s"], plan["start_s"] + plan["duration_s"]
    sc = plan.get("scoop")
    s0 = s1 = math.inf
    if sc:
        rs, us, fs = np.asarray(sc["point_m"], float), np.asarray(sc["direction"], float), sc["force_N"]
        s0, s1 = sc["start_s"], sc["start_s"] + sc["duration_s"]

    def rhs(t: float, y: np.ndarray, flick_on: bool) -> np.ndarray:
        q, w = y[:4], y[4:7]
        rot = _quat_rot(q)
        tau = np.cross(r, rot.T @ (plan["force_N"] * u)) if flick_on else np.zeros(3)
        if sc and s0 < t < s1:
            tau = tau + np.cross(rs, rot.T @ (fs * math.sin(math.pi * (t - s0) / (s1 - s0)) ** 2 * us))
        p, qq, rr = w
        omega = np.array([[0, -p, -qq, -rr], [p, 0, rr, -qq], [qq, -rr, 0, p], [rr, qq, -p, 0]])
        return np.concatenate([0.5 * omega @ q, (tau - np.cross(w, inertia_v * w)) / inertia_v])

    t_end = plan["target_time_s"]
    edges = sorted({0.0, t_end, *(e for e in (f0, f1, s0, s1) if 0.0 < e < t_end)})
    y0 = np.array([1.0, 0, 0, 0, 0, 0, 0])
    ts, ys = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        t_eval = np.append(np.arange(a, b, dt_s), b)
        t_eval = t_eval[t_eval <= b]
        on = f0 <= a and b <= f1
        sol = solve_ivp(rhs, (a, b), y0, "DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12, args=(on,))
        ts.append(sol.t[:-1])
        ys.append(sol.y[:, :-1])
        y0 = sol.y[:, -1]
    t = np.append(np.concatenate(ts), t_end)
    q = np.hstack([*ys, y0[:, None]])[:4]
    w, x, y, z = q / np.linalg.norm(q, axis=0)
    return {
        "time_s": t,
        "roll_deg": np.degrees(np.unwrap(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))),
        "pitch_deg": np.degrees(np.arcsin(np.clip(2 * (w * y - x * z), -1, 1))),
        "heading_deg": np.degrees(np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))),
    }


def check_trick(plan: dict, inertia=STREET_BOARD.inertia) -> dict:
    """Re-simulate a plan JSON: the target roll (and heading) within +-2 deg, the report within 1 deg,
    and the flight lands as the kind asked for."""
    ref = resimulate_trick(plan, inertia)
    roll, heading = ref["roll_deg"][-1], ref["heading_deg"][-1]
    assert abs(roll - plan["target_roll_deg"]) <= 2.0, (roll, plan["target_roll_deg"])
    if plan["target_heading_deg"] is not None:
        assert abs(heading - plan["target_heading_deg"]) <= 2.0, (heading, plan["target_heading_deg"])
    flight = ref["time_s"] >= plan["start_s"]
    peak = float(np.max(np.abs(ref["pitch_deg"][flight])))
    assert abs(plan["roll_deg"] - roll) <= 1.0
    assert abs(plan["heading_deg"] - heading) <= 1.0
    assert abs(plan["max_abs_pitch_deg"] - peak) <= 1.0
    assert classify(roll, heading, plan["stance"]) == plan["kind"] == plan["lands_as"]
    return {"roll_deg": float(roll), "heading_deg": float(heading), "max_abs_pitch_deg": peak}


def run_plan(tmp_path, meta_text: str, *args: str) -> dict:
    meta = tmp_path / "street.toml"
    meta.write_text(meta_text)
    out = tmp_path / "plan.json"
    assert main(["plan", "--meta", str(meta), *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("stance", ["regular", "goofy"])
def test_every_kind_targets_what_kickflip_tricks_calls_it(stance):
    # the planner's targets and the tricks classifier share one convention; goofy mirrors every sign
    for kind in PLAN_KINDS:
        t = trick_target(kind, stance)
        assert classify(t.roll_deg, t.heading_deg or 0.0, stance) == kind
        m = trick_target(kind, "goofy" if stance == "regular" else "regular")
        assert m.roll_deg == -t.roll_deg and (m.heading_deg or 0.0) == -(t.heading_deg or 0.0)
    assert trick_target("kickflip").roll_deg == -360.0  # a regular kickflip turns negative about x
    assert trick_target("tre_flip").heading_deg == -360.0  # ... and a tre flip's shove is backside


@pytest.mark.parametrize(
    ("meta", "args", "says"),
    [
        (STREET + '[plan]\nkind = "hardflip"\n', (), "choose from"),
        (STREET + '[plan]\nkind = "heelflip"\ntarget_roll_deg = 360.0\n', (), "give one"),
        (STREET, ("--kind", "heelflip", "--target-roll", "360"), "give one"),
        (STREET, ("--kind", "tre_flip", "--vary", "force,point"), "scoop must be free"),
        (STREET, ("--kind", "varial_kickflip", "--model", "paper"), "model rigid only"),
        (STREET + "[plan]\nscoop_duration_range_s = [0.0, 0.05]\n", (), "duration above 0"),
    ],
)
def test_bad_kind_input_exits_2_with_one_line(tmp_path, capsys, meta, args, says):
    path = tmp_path / "bad.toml"
    path.write_text(meta)
    out = tmp_path / "plan.json"
    assert main(["plan", "--meta", str(path), *args, "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("kickflip: error:") and says in err[-1], err
    assert not out.exists()


def test_the_scoop_is_planned_never_fitted_nor_a_candidate(capsys):
    # a rider's input: the diagnosis never tries it, a fit refuses it, and the fit's model folds it away
    from kickflip.dynamics.integrators import fit_step
    from kickflip.dynamics.model import get_model
    from kickflip.planner.diagnosis import candidates_for

    assert "scoop" not in candidates_for("rigid") and "scoop" not in candidates_for("paper")
    assert fit_step("rigid").n_nodes() < get_model("rigid").step.n_nodes()
    rec = str(Path(__file__).parents[1] / "sensing" / "data" / "lab" / "flip-5N.csv")
    assert main(["fit", rec, "--effects", "scoop"]) == 2
    assert "rider's input" in capsys.readouterr().err.strip().splitlines()[-1]


def test_street_heelflip_is_reachable_and_lands_in_an_independent_integrator(tmp_path, monkeypatch):
    # the lab's [plan] bounds keep the toe on the heel side: on the street preset both edges are in reach
    monkeypatch.setenv("KICKFLIP_COMPILE", "0")  # CasADi's interpreter: no cold compile in the fast lane
    plan = run_plan(tmp_path, STREET, "--kind", "heelflip")
    check_trick(plan)
    assert plan["target_roll_deg"] == 360.0 and plan["point_m"][1] < 0 and plan["scoop"] is None


@pytest.mark.study
def test_goofy_kickflip_is_the_regular_heelflip_and_its_figures(tmp_path):
    film, fig = tmp_path / "film.png", tmp_path / "plan.png"
    plan = run_plan(tmp_path, STREET, "--kind", "heelflip", "--filmstrip", str(film), "--plot", str(fig))
    assert film.stat().st_size > 10_000 and fig.stat().st_size > 10_000
    redrawn = tmp_path / "redrawn.png"
    assert main(["report", str(tmp_path / "plan.json"), "--out", str(redrawn)]) == 0
    assert redrawn.stat().st_size > 10_000
    # a goofy rider's kickflip is the same flip as a regular rider's heelflip
    goofy = run_plan(tmp_path, STREET + '[rider]\nstance = "goofy"\n', "--kind", "kickflip")
    assert goofy["target_roll_deg"] == 360.0
    assert goofy["max_abs_pitch_deg"] == pytest.approx(plan["max_abs_pitch_deg"], abs=1e-6)
    assert goofy["point_m"] == pytest.approx(plan["point_m"], abs=1e-9)


@pytest.mark.study
@pytest.mark.parametrize("kind", PLAN_KINDS)
def test_every_kind_lands_on_the_street_preset(tmp_path, kind):
    plan = run_plan(tmp_path, STREET, "--kind", kind)
    res = check_trick(plan)
    shove = trick_target(kind).heading_deg is not None
    assert (plan["scoop"] is not None) == shove
    if shove:  # the scoop pushes the tail towards the side that turns the nose to its target
        assert plan["scoop"]["point_m"][0] < 0
        assert np.sign(plan["scoop"]["direction"][1]) == -np.sign(plan["target_heading_deg"])
    assert res["max_abs_pitch_deg"] < 45.0
    # 'kickflip report' rebuilds the same flight from the saved JSON (its experiment from 'meta')
    from kickflip.planner.commands.report import plan_problem_of, plan_trajectories

    tr = plan_trajectories(plan_problem_of(plan, "plan.json"), plan, "plan.json")["plan"]
    assert tr.euler_deg[-1, 0] == pytest.approx(plan["roll_deg"], abs=1e-6)
    assert tr.euler_deg[-1, 2] == pytest.approx(plan["heading_deg"], abs=1e-6)


@pytest.mark.study
@pytest.mark.parametrize("kind", ["tre_flip"])
def test_goofy_mirrors_regular(tmp_path, kind):
    regular = run_plan(tmp_path, STREET, "--kind", kind)
    goofy = run_plan(tmp_path, STREET + '[rider]\nstance = "goofy"\n', "--kind", kind)
    check_trick(goofy)
    assert goofy["target_roll_deg"] == -regular["target_roll_deg"]
    assert goofy["target_heading_deg"] == -regular["target_heading_deg"]
    # the mirror image of the regular plan is a plan of the goofy problem: no worse than it, and the
    # goofy plan found is as good (either may be the other's reflection or an equal optimum)
    assert goofy["max_abs_pitch_deg"] == pytest.approx(regular["max_abs_pitch_deg"], abs=0.5)
    assert np.sign(goofy["scoop"]["direction"][1]) == -np.sign(regular["scoop"]["direction"][1])
