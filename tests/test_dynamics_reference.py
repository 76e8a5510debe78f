"""`kickflip simulate` against an independent high-accuracy reference.

The reference is written here from spec section 2 in plain numpy and integrated with scipy's
DOP853 (rtol = atol = 1e-11), piecewise between the pulse edges so the discontinuity costs it
nothing.  It does not call the CasADi model:

- rigid: the rotation matrix itself is integrated (``R' = R [omega]x``, no quaternion), with
  Euler's equations ``I omega' = r x (R^T F u) - omega x (I omega)``; ZYX angles are read from R.
- paper (the seed paper's model): ``alpha = tau / I`` per axis, no gyroscopic term, and the body
  rates integrated as Euler-angle rates; ``R = Rz(yaw) Ry(pitch) Rx(roll)`` rotates the force.

The command runs in-process through ``planner.cli.main`` and writes its CSV to a temporary file.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kickflip.dynamics.integrators import Grid, integrate, make_grid, pulse_force, step_forces
from kickflip.dynamics.model import get_model
from kickflip.dynamics.simulate import theta_for
from kickflip.planner.cli import main

HEADER = ["time_s", "roll_deg", "pitch_deg", "yaw_deg", "rate_x_dps", "rate_y_dps", "rate_z_dps"]
PAPER_DIMS = (0.30372, 0.120, 0.300)  # the seed paper's Table 2: length, width (m), mass (kg)


def plate_inertia(length, width, mass):
    return np.array([mass * width**2 / 12, mass * length**2 / 12, mass * (length**2 + width**2) / 12])


def rot_zyx(roll, pitch, yaw) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def skew(w) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def euler_from_matrix(rs: np.ndarray) -> np.ndarray:
    """ZYX angles (deg) of rotation matrices (N, 3, 3), roll and yaw unwrapped along N."""
    roll = np.unwrap(np.arctan2(rs[:, 2, 1], rs[:, 2, 2]))
    pitch = -np.arcsin(np.clip(rs[:, 2, 0], -1, 1))
    yaw = np.unwrap(np.arctan2(rs[:, 1, 0], rs[:, 0, 0]))
    return np.degrees(np.column_stack([roll, pitch, yaw]))


def reference(case: dict, model: str, t_out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(euler_deg (N,3), rates_dps (N,3)) at ``t_out`` from DOP853, rtol = atol = 1e-11."""
    inertia = plate_inertia(*PAPER_DIMS)
    r = np.array(case["point_m"], float)
    u = np.array(case["direction"], float)
    u = u / np.linalg.norm(u)
    start, dur, force = case["start_s"], case["duration_s"], case["force_N"]
    a0 = np.radians([case["roll_deg"], case["pitch_deg"], case["yaw_deg"]])

    def rhs_rigid(_t, s, f):
        rm, w = s[:9].reshape(3, 3), s[9:]
        tau = np.cross(r, rm.T @ (f * u))
        wdot = (tau - np.cross(w, inertia * w)) / inertia
        return np.concatenate([(rm @ skew(w)).ravel(), wdot])

    def rhs_paper(_t, s, f):
        ang, w = s[:3], s[3:]
        tau = np.cross(r, rot_zyx(*ang).T @ (f * u))
        return np.concatenate([w, tau / inertia])

    rhs = rhs_rigid if model == "rigid" else rhs_paper
    s = (
        np.concatenate([rot_zyx(*a0).ravel(), np.zeros(3)])
        if model == "rigid"
        else np.concatenate([a0, np.zeros(3)])
    )
    states = np.empty((len(t_out), len(s)))
    edges = [t_out[0], start, start + dur, t_out[-1]]
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        f = force if k == 1 else 0.0
        sel = (t_out >= a) & (t_out <= b)
        sol = solve_ivp(rhs, (a, b), s, method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True, args=(f,))
        assert sol.success
        if sel.any():
            states[sel] = sol.sol(t_out[sel]).T
        s = sol.y[:, -1]
    if model == "rigid":
        return euler_from_matrix(states[:, :9].reshape(-1, 3, 3)), np.degrees(states[:, 9:])
    return np.degrees(states[:, :3]), np.degrees(states[:, 3:])


CASES = {
    # (a) the seed paper's pre-experiment: 5 N at (89.5, 42.5) mm, straight down, from level
    "paper-flick": dict(
        point_m=(0.0895, 0.0425, 0.0),
        direction=(0, 0, -1),
        force_N=5.0,
        start_s=0.029,
        duration_s=0.025,
        roll_deg=0.0,
        pitch_deg=0.0,
        yaw_deg=0.0,
    ),
    # (b) a tilted force (about 24 deg off vertical) with an initial tilt in all three angles
    "tilted": dict(
        point_m=(0.105, 0.035, 0.0),
        direction=(0.3, -0.25, -0.92),
        force_N=6.5,
        start_s=0.035,
        duration_s=0.03,
        roll_deg=12.0,
        pitch_deg=-8.0,
        yaw_deg=25.0,
    ),
    # (c) a strong flick: peak roll rate near the MPU6050's +-2000 deg/s range
    "strong": dict(
        point_m=(0.0895, 0.0425, 0.0),
        direction=(0, 0, -1),
        force_N=11.0,
        start_s=0.029,
        duration_s=0.025,
        roll_deg=0.0,
        pitch_deg=0.0,
        yaw_deg=0.0,
    ),
}


def write_toml(path: Path, case: dict) -> Path:
    length, width, mass = PAPER_DIMS
    v = lambda xs: "[" + ", ".join(repr(float(x)) for x in xs) + "]"  # noqa: E731
    path.write_text(
        f"[board]\nlength_m = {length}\nwidth_m = {width}\nmass_kg = {mass}\n\n"
        f"[flick]\npoint_m = {v(case['point_m'])}\ndirection = {v(case['direction'])}\n"
        f"force_N = {case['force_N']}\nstart_s = {case['start_s']}\nduration_s = {case['duration_s']}\n\n"
        f"[initial]\nroll_deg = {case['roll_deg']}\npitch_deg = {case['pitch_deg']}\n"
        f"yaw_deg = {case['yaw_deg']}\n",
        encoding="utf-8",
    )
    return path


def run_simulate(tmp_path: Path, case: dict, model: str, extra=()) -> tuple[list[str], np.ndarray]:
    meta = write_toml(tmp_path / "exp.toml", case)
    out = tmp_path / f"traj-{model}.csv"
    assert main(["simulate", "--meta", str(meta), "--model", model, "--out", str(out), *extra]) == 0
    with out.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


@pytest.mark.parametrize("model", ["rigid", "paper"])
@pytest.mark.parametrize("name", CASES)
def test_simulate_command_matches_dop853_reference(tmp_path, name, model):
    """Acceptance: rate RMS difference < 0.5 deg/s and end angles within 0.5 deg.

    Beyond the acceptance bound, the simulation must be far below what the sensor can see: the
    largest rate difference at any sample stays under 0.005 deg/s (a tenth of the MPU6050's
    0.05 deg/s noise) and the end angles within 0.01 deg.  The CSV holds 4 decimals (5e-5)."""
    case = CASES[name]
    header, data = run_simulate(tmp_path, case, model)
    assert header == HEADER
    t = data[:, 0]
    assert t[0] == 0.0 and abs(t[-1] - (case["start_s"] + 0.424)) < 1e-6  # default end: start + 0.424 s
    assert np.allclose(np.diff(t[:-1]), 1 / 500.0, atol=2e-6)  # default --fs 500
    euler_ref, rates_ref = reference(case, model, t)
    rate_err = data[:, 4:7] - rates_ref
    rms = np.sqrt(np.mean(rate_err**2, axis=0))
    end_err = np.abs(data[-1, 1:4] - euler_ref[-1])
    assert np.all(rms < 0.5) and np.all(end_err < 0.5), f"rms {rms} deg/s, end {end_err} deg"
    assert np.max(np.abs(rate_err)) < 5e-3, f"max rate error {np.max(np.abs(rate_err)):.2e} deg/s"
    assert np.max(end_err) < 1e-2, f"end angle error {end_err} deg"
    # the whole angle history too (the reference unwraps roll and yaw independently of the tool)
    assert np.max(np.abs(data[:, 1:4] - euler_ref)) < 2e-2
    if name == "strong":
        peak = np.max(np.abs(rates_ref))
        assert 1700 < peak < 2000, f"peak rate {peak:.0f} deg/s is not near the gyro range"


def test_simulate_output_rate_does_not_set_the_integration_step(tmp_path):
    """--fs only changes where the trajectory is sampled: at 50 Hz the samples still match the
    reference as tightly as at 500 Hz (the integration step stays at most the default)."""
    case = CASES["tilted"]
    _, data = run_simulate(tmp_path, case, "rigid", ["--fs", "50"])
    assert np.allclose(np.diff(data[:-1, 0]), 0.02, atol=2e-6)
    euler_ref, rates_ref = reference(case, "rigid", data[:, 0])
    assert np.max(np.abs(data[:, 4:7] - rates_ref)) < 5e-3
    assert np.max(np.abs(data[:, 1:4] - euler_ref)) < 2e-2


# ------------------------------------------------------- RK4 order with the pulse: the split grid


def _final_error(model: str, grid: Grid, case: dict) -> float:
    from kickflip.dynamics.experiment import default_experiment

    u = np.array(case["direction"], float)
    exp = default_experiment().with_flick(
        point_m=case["point_m"],
        direction=tuple(u / np.linalg.norm(u)),
        force_N=case["force_N"],
        start_s=case["start_s"],
        duration_s=case["duration_s"],
    )
    m = get_model(model)
    pulse = pulse_force(case["force_N"], case["start_s"], case["duration_s"])
    xs = integrate(
        m, m.initial_state(0, 0, 0), grid, step_forces(pulse, grid), theta_for(exp, (), None, model)
    )
    _, rates_ref = reference(case, model, grid.t_s[[0, -1]])
    rates = m.layout.rates_of(xs[-1])
    return float(np.max(np.abs(np.degrees(rates) - rates_ref[-1])))


@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_rk4_keeps_fourth_order_through_the_pulse_edges(model):
    """With the grid split at the flick's start and end the error of the final rates falls by
    16x (band 13-19, see the oracle tests) per halving of the step (2, 1, 0.5 ms: omega h <= 0.04,
    inside the asymptotic range; the reference's own error, ~1e-8 deg/s, is 30x below the
    smallest RK4 error).  On a uniform grid whose
    knots miss the edges, the force jumps inside a step and the error falls only ~2x per halving
    (first order): the split is what keeps the pulse edges from costing accuracy."""
    case = CASES["tilted"] | {"roll_deg": 0.0, "pitch_deg": 0.0, "yaw_deg": 0.0}
    t_end = case["start_s"] + 0.3
    split = [
        _final_error(model, make_grid([0.0, t_end], [0.035, 0.065], h), case) for h in (2e-3, 1e-3, 5e-4)
    ]
    ratios = np.array(split[:-1]) / np.array(split[1:])
    assert np.all((ratios > 13) & (ratios < 19)), f"split grid: errors {split}, ratios {ratios}"
    # uniform grids of 166, 332, 664 steps: the edges 0.035 and 0.065 s fall inside steps
    uniform = []
    for n in (166, 332, 664):
        t = np.linspace(0.0, t_end, n + 1)
        assert np.min(np.abs(t - 0.035)) > 1e-5 and np.min(np.abs(t - 0.065)) > 1e-5
        uniform.append(_final_error(model, Grid(t_s=t, out_index=np.arange(n + 1)), case))
    assert uniform[-1] > 10 * split[-1]
    assert np.all(np.array(uniform[:-1]) / np.array(uniform[1:]) < 5), f"uniform grid: errors {uniform}"


def test_default_step_is_well_below_gyro_noise_with_effects_on():
    """DEFAULT_MAX_STEP_S keeps the integration error a tenth of the MPU6050's 0.05 deg/s noise
    for a flick near the gyro range with every torque effect on (table_contact's 1.5 ms switch
    is the hardest part): compared with the same simulation at a 0.05 ms step, where RK4's h^4
    error is ~1e-9 deg/s.  Measured: 2.7e-3 deg/s at 1 ms (0.06 deg/s at 2 ms)."""
    from kickflip.dynamics.experiment import default_experiment
    from kickflip.dynamics.integrators import DEFAULT_MAX_STEP_S
    from kickflip.dynamics.simulate import simulate

    exp = default_experiment().with_flick(force_N=11.0)
    effects = ("rebound", "table_contact", "air_drag", "toe_friction")
    coarse = simulate(exp, "rigid", effects, max_step_s=DEFAULT_MAX_STEP_S)
    fine = simulate(exp, "rigid", effects, max_step_s=5e-5)
    assert np.max(np.abs(fine.rates_dps)) > 1500
    assert np.max(np.abs(coarse.rates_dps - fine.rates_dps)) < 5e-3
    assert np.max(np.abs(coarse.euler_deg - fine.euler_deg)) < 1e-2
