"""Plans re-simulated by an INDEPENDENT integrator (plain numpy + scipy DOP853).

The reference below implements the spec's equations (docs/interfaces.md section 2)
from scratch, sharing no code with `dynamics`: Euler's equations
``I w' = r x (R^T F u) - w x I w`` with quaternion kinematics for the rigid model,
and the seed paper's simplification (``alpha = tau / I``, body rates integrated
as ZYX Euler-angle rates) for the paper model.  DOP853 with rtol 1e-10 is
integrated piecewise over the pulse (no discontinuity inside a segment) and
sampled every 0.1 ms, so the peak pitch is found on a grid ten times finer
than the plan's.

Tolerances: the issue's acceptance lines (target roll within +-2 deg, reported
roll and peak pitch within 1 deg of the re-simulation).  The planner's RK4 at
1 ms steps differs from DOP853 by far less (O(h^4) ~ 1e-3 deg), so a failure
means a wrong model, a wrong unwrapping or a wrong report, not integration error.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kickflip.planner.cli import main


@pytest.fixture(autouse=True, scope="module")
def _cold_compile_cache(tmp_path_factory):
    # CI starts with no compiled planning libraries: compile into a fresh folder, never the user's cache
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("KICKFLIP_CACHE_DIR", str(tmp_path_factory.mktemp("kickflip-cache")))
        yield


G = 9.80665


def _rot_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _quat_rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def resimulate(
    force_N: float,
    point_m: list[float],
    direction: list[float],
    start_s: float,
    duration_s: float,
    t_end_s: float,
    inertia: tuple[float, float, float],
    model: str = "rigid",
    dt_s: float = 1e-4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, unwrapped roll and pitch (deg) of a rectangular flick from rest at zero attitude."""
    inertia_v = np.asarray(inertia, float)
    r = np.asarray(point_m, float)
    u = np.asarray(direction, float)

    def rhs(t: float, y: np.ndarray, f: float) -> np.ndarray:
        if model == "rigid":
            q, w = y[:4], y[4:7]
            rot = _quat_rot(q)
            p, qq, rr = w
            qdot = 0.5 * np.array(
                [
                    -q[1] * p - q[2] * qq - q[3] * rr,
                    q[0] * p + q[2] * rr - q[3] * qq,
                    q[0] * qq - q[1] * rr + q[3] * p,
                    q[0] * rr + q[1] * qq - q[2] * p,
                ]
            )
            tau = np.cross(r, rot.T @ (f * u))
            wdot = (tau - np.cross(w, inertia_v * w)) / inertia_v
            return np.concatenate([qdot, wdot])
        ang, w = y[:3], y[3:6]
        rot = _rot_zyx(*ang)
        tau = np.cross(r, rot.T @ (f * u))
        return np.concatenate([w, tau / inertia_v])

    y0 = np.array([1.0, 0, 0, 0, 0, 0, 0]) if model == "rigid" else np.zeros(6)
    edges = [0.0, start_s, start_s + duration_s, t_end_s]
    ts, ys = [], []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        if b <= a:
            continue
        t_eval = np.arange(a, b, dt_s)
        t_eval = np.append(t_eval[t_eval < b], b)  # arange's last point may round past b
        f = force_N if k == 1 else 0.0
        sol = solve_ivp(rhs, (a, b), y0, "DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12, args=(f,))
        ts.append(sol.t[:-1])
        ys.append(sol.y[:, :-1])
        y0 = sol.y[:, -1]
    ts.append([t_end_s])
    ys.append(y0[:, None])
    t = np.concatenate(ts)
    y = np.hstack(ys)
    if model == "rigid":
        q = y[:4] / np.linalg.norm(y[:4], axis=0)
        w, x, yy, z = q
        roll = np.unwrap(np.arctan2(2 * (w * x + yy * z), 1 - 2 * (x * x + yy * yy)))
        pitch = np.arcsin(np.clip(2 * (w * yy - x * z), -1, 1))
    else:
        roll, pitch = y[0], y[1]
    return t, np.degrees(roll), np.degrees(pitch)


def check_plan(plan: dict, inertia: tuple[float, float, float], model: str = "rigid") -> dict:
    """Re-simulate a plan JSON and assert the issue's acceptance line; return the re-simulation numbers."""
    t, roll, pitch = resimulate(
        plan["force_N"],
        plan["point_m"],
        plan["direction"],
        plan["start_s"],
        plan["duration_s"],
        plan["target_time_s"],
        inertia,
        model,
    )
    flight = t >= plan["start_s"]
    peak = float(np.max(np.abs(pitch[flight])))
    target = plan["target_roll_deg"]
    assert abs(roll[-1] - target) <= 2.0, (roll[-1], target)
    assert abs(plan["roll_deg"] - roll[-1]) <= 1.0
    assert abs(plan["pitch_deg"] - pitch[-1]) <= 1.0
    assert abs(plan["max_abs_pitch_deg"] - peak) <= 1.0
    return {"roll_deg": float(roll[-1]), "max_abs_pitch_deg": peak}


PAPER_INERTIA = (0.3 * 0.12**2 / 12, 0.3 * 0.30372**2 / 12, 0.3 * (0.30372**2 + 0.12**2) / 12)


def run_plan(tmp_path, *args: str) -> dict:
    out = tmp_path / "plan.json"
    assert main(["plan", *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_reference_integrator_agrees_with_the_model_on_the_papers_flick():
    # the reference itself against dynamics.simulate (5 N, the paper's point): RK4 at 1 ms vs DOP853
    from kickflip.dynamics.experiment import default_experiment
    from kickflip.dynamics.simulate import simulate

    exp = default_experiment()
    for model in ("rigid", "paper"):
        tr = simulate(exp, model, t_end_s=0.329, fs_hz=1000)
        f = exp.flick
        _, roll, pitch = resimulate(
            f.force_N, f.point_m, f.direction, f.start_s, f.duration_s, 0.329, exp.board.inertia, model
        )
        assert abs(tr.euler_deg[-1, 0] - roll[-1]) < 0.05
        assert abs(tr.euler_deg[-1, 1] - pitch[-1]) < 0.05


@pytest.mark.slow
def test_default_plan_lands_the_kickflip_and_reports_what_it_does(tmp_path):
    plan = run_plan(tmp_path)
    res = check_plan(plan, PAPER_INERTIA)
    assert plan["free_variables"] == ["force_N", "point_x_m", "point_y_m", "tilt_x", "tilt_y"]
    # inside the [plan] bounds of the spec
    assert 0 <= plan["force_N"] <= 10.0
    assert 0.06 - 1e-9 <= plan["point_m"][0] <= 0.13 + 1e-9
    assert -1e-9 <= plan["point_m"][1] <= 0.06 + 1e-9
    tilt = math.degrees(math.acos(-plan["direction"][2]))
    assert tilt <= 30.0 + 1e-6
    # the least-pitch flip beats both of the paper's plans in the same physics, re-simulated independently
    for name, paper in plan["paper_plans"].items():
        ref = check_plan_paper(paper, PAPER_INERTIA)
        assert res["max_abs_pitch_deg"] < ref["max_abs_pitch_deg"], name


def check_plan_paper(paper: dict, inertia) -> dict:
    """The paper's plans do not hit the target exactly: only the reporting is checked."""
    t, roll, pitch = resimulate(
        paper["force_N"],
        paper["point_m"],
        paper["direction"],
        paper["start_s"],
        paper["duration_s"],
        paper["target_time_s"],
        inertia,
    )
    peak = float(np.max(np.abs(pitch[t >= paper["start_s"]])))
    assert abs(paper["roll_deg"] - roll[-1]) <= 1.0
    assert abs(paper["max_abs_pitch_deg"] - peak) <= 1.0
    return {"roll_deg": float(roll[-1]), "max_abs_pitch_deg": peak}


@pytest.mark.slow
def test_papers_force_plan_overshoots_in_rigid_physics(tmp_path):
    # the issue: in rigid physics the paper's 7.1 N plan overshoots by most of a quarter turn
    plan = run_plan(tmp_path, "--vary", "force")
    ref = check_plan_paper(plan["paper_plans"]["paper_force_7.1N"], PAPER_INERTIA)
    assert -360 - 90 < ref["roll_deg"] < -360 - 45
    check_plan(plan, PAPER_INERTIA)
    assert plan["point_m"][:2] == [0.0895, 0.0425] and plan["direction"] == [0.0, 0.0, -1.0]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "model"),
    [
        (("--vary", "point"), "rigid"),
        (("--model", "paper"), "paper"),
        (("--vary", "force,point,direction,duration"), "rigid"),
        (("--target-roll", "-720", "--target-time", "0.45"), "rigid"),
    ],
)
def test_plans_reach_their_target_in_an_independent_integrator(tmp_path, monkeypatch, args, model):
    # each variant is its own problem structure: in CasADi's interpreter (the same graphs as the compiled
    # libraries, test_plan_compiled.py checks they agree) instead of a cold ~2 s compile per variant
    monkeypatch.setenv("KICKFLIP_COMPILE", "0")
    # the default multi-start (screen + 1 local solve): this checks the reported physics
    plan = run_plan(tmp_path, *args)
    check_plan(plan, PAPER_INERTIA, model)


@pytest.mark.slow
def test_heelflip_plan_on_the_other_side_of_the_board(tmp_path):
    meta = tmp_path / "heel.toml"
    meta.write_text(
        "[board]\nlength_m = 0.30372\nwidth_m = 0.12\nmass_kg = 0.3\n"
        "[plan]\ny_range_m = [-0.06, 0.0]\ntarget_roll_deg = 360.0\n"
        "[flick]\npoint_m = [0.0895, -0.0425, 0.0]\n"
    )
    plan = run_plan(tmp_path, "--meta", str(meta))
    check_plan(plan, PAPER_INERTIA)
    assert plan["roll_deg"] > 0 and plan["point_m"][1] < 0
