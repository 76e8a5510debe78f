"""Oracles for the CasADi models: closed-form solutions and conservation laws.

Every test runs the production integrator (``trajectory_function`` / ``integrate`` /
``simulate``) and compares it with mathematics that does not depend on it: the Jacobi
elliptic-function solution of the torque-free asymmetric top, energy and world-frame angular
momentum in free flight, the fourth order of RK4, constant-torque kinematics and the first
integral of a pure roll flick.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.special import ellipj

from kickflip.dynamics.board import PAPER_BOARD
from kickflip.dynamics.effects import LAYOUT
from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.integrators import integrate, make_grid, pulse_force, step_forces
from kickflip.dynamics.model import get_model
from kickflip.dynamics.rotations import (
    euler_to_quat,
    gravity_tilt,
    quat_from_rotvec,
    quat_multiply,
    quat_to_euler,
    quat_to_euler_unwrapped_deg,
    quat_to_matrix,
    quat_to_rotvec,
)
from kickflip.dynamics.simulate import simulate, theta_for

PAPER_I = np.array(PAPER_BOARD.inertia)


def _theta(inertia, **values) -> np.ndarray:
    base = {"inertia_x_kgm2": inertia[0], "inertia_y_kgm2": inertia[1], "inertia_z_kgm2": inertia[2]}
    base.update(values)
    return LAYOUT.vector(base)


def _free_run(model: str, x0, t_end_s: float, step_s: float, theta: np.ndarray):
    """Integrate with zero flick force on a uniform grid: (t (N+1,), states (N+1, nx))."""
    grid = make_grid([0.0, t_end_s], (), step_s)
    forces = np.zeros((3, grid.steps))
    return grid.t_s, integrate(get_model(model), x0, grid, forces, theta)


# ----------------------------------------------------------------- torque-free asymmetric top


def jacobi_rates(inertia, a: float, c: float, t: np.ndarray) -> np.ndarray:
    """Body rates of a torque-free top with I1 < I2 < I3 started at omega = (a, 0, c), a, c > 0,
    on the branch M^2 > 2 E I2 (Landau & Lifshitz, Mechanics, section 37):
    w1 = A1 cn(s, m), w2 = A2 sn(s, m), w3 = A3 dn(s, m)."""
    i1, i2, i3 = inertia
    two_e = i1 * a * a + i3 * c * c
    m2 = (i1 * a) ** 2 + (i3 * c) ** 2
    assert i1 < i2 < i3 and m2 > two_e * i2, "initial rates are not on the branch these formulas cover"
    a1 = np.sqrt((two_e * i3 - m2) / (i1 * (i3 - i1)))
    a2 = np.sqrt((two_e * i3 - m2) / (i2 * (i3 - i2)))
    a3 = np.sqrt((m2 - two_e * i1) / (i3 * (i3 - i1)))
    rate = np.sqrt((i3 - i2) * (m2 - two_e * i1) / (i1 * i2 * i3))
    k2 = (i2 - i1) * (two_e * i3 - m2) / ((i3 - i2) * (m2 - two_e * i1))
    sn, cn, dn, _ = ellipj(rate * np.asarray(t, float), k2)
    return np.column_stack([a1 * cn, a2 * sn, a3 * dn])


TOPS = [
    # the paper board (Ix << Iy < Iz) tumbling at kickflip rates (~15-20 rad/s), elliptic modulus m ~ 0.4
    pytest.param(PAPER_I, 15.0, 20.0, id="paper-board"),
    # a strongly asymmetric body (I = 1:2:3), m ~ 0.23, three components of similar size
    pytest.param(np.array([1e-3, 2e-3, 3e-3]), 5.0, 6.0, id="I-1-2-3"),
]


def _check_branch(inertia, a, c):
    i1, i2, i3 = inertia
    assert (i1 * a) ** 2 + (i3 * c) ** 2 > (i1 * a * a + i3 * c * c) * i2


@pytest.mark.parametrize("inertia,a,c", TOPS)
@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_torque_free_top_matches_jacobi_elliptic_solution(model, inertia, a, c):
    """Over 2 s the body rates match the Jacobi solution to 1e-6 rad/s.

    The model "paper" with ``gyroscopic_coupling.gain = 1`` has exactly Euler's equations for
    the rates, so it must match too.  The start is shifted along the exact solution (t0 = 0.137 s)
    so that all three rate components are non-zero initially.

    Step: RK4's global error is at most about (omega h)^4 * omega * (omega T) for rates omega, so
    with omega <= 25 rad/s, T = 2 s and h = 0.1 ms it is below ~(2.5e-3)^4 * 25 * 50 ~ 5e-8 rad/s,
    20x under the tolerance (measured: 6e-11 rad/s; 9e-10 at 0.2 ms, the h^4 law), while the
    rounding of 20,000 steps (~1e-16 * 25 * sqrt(2e4)) stays ~1e-12.
    """
    _check_branch(inertia, a, c)
    t_shift, t_end, h = 0.137, 2.0, 1e-4
    w0 = jacobi_rates(inertia, a, c, np.array([t_shift]))[0]
    theta = _theta(inertia, **({"gyroscopic_coupling.gain": 1.0} if model == "paper" else {}))
    m = get_model(model)
    # an arbitrary attitude: torque-free rates do not depend on it
    x0 = m.layout.state(attitude=m.layout.attitude_of(m.initial_state(0.5, -0.4, 0.6)), rates=w0)
    t, xs = _free_run(model, x0, t_end, h, theta)
    exact = jacobi_rates(inertia, a, c, t + t_shift)
    rates = m.layout.rates_of(xs)
    err = np.max(np.abs(rates - exact))
    assert err < 1e-6, f"max rate error {err:.2e} rad/s"
    # the solution really tumbles: the intermediate-axis rate swings through both signs
    assert exact[:, 1].min() < -0.5 * np.abs(exact[:, 1]).max()


def test_paper_model_without_gyroscopic_term_keeps_rates_constant():
    """The paper's omission: with gain 0 (its default) free-flight rates never change."""
    w0 = np.array([15.0, 3.0, 20.0])
    lay = get_model("paper").layout
    t, xs = _free_run("paper", lay.state(attitude=[0, 0, 0], rates=w0), 0.5, 1e-3, _theta(PAPER_I))
    assert np.max(np.abs(lay.rates_of(xs) - w0)) < 1e-12
    # roll, pitch, yaw advance linearly at the body rates (the paper's kinematics)
    assert np.allclose(lay.attitude_of(xs[-1]), w0 * t[-1], rtol=1e-12, atol=0)


# ------------------------------------------------------------------ conservation in free flight


def _energy_momentum(xs: np.ndarray, inertia) -> tuple[np.ndarray, np.ndarray]:
    lay = get_model("rigid").layout
    w = lay.rates_of(xs)
    energy = 0.5 * np.sum(inertia * w * w, axis=1)
    l_world = np.einsum("nij,nj->ni", quat_to_matrix(lay.attitude_of(xs)), inertia * w)
    return energy, l_world


FLICKS = {
    # the seed paper's flick: 5 N at (89.5, 42.5) mm, straight down
    "paper": {},
    # tilted direction and a point off the axes: all three rates non-zero, strong tumbling
    "tilted": {"direction": (0.35, -0.25, -0.9), "point_m": (0.11, 0.05, 0.0), "force_N": 9.0},
}


@pytest.mark.parametrize("flick", FLICKS)
def test_energy_and_world_momentum_conserved_in_free_flight(flick):
    """After the flick (no torque, gravity acts at the centre of mass) kinetic energy and the
    world-frame angular momentum stay constant: relative drift < 1e-9 over the flight.

    Step 0.1 ms: RK4's relative drift per unit time is ~ omega (omega h)^4; measured over the
    flight: energy <= 6e-14, momentum <= 2e-12 at 0.1 ms, but momentum up to 2e-8 at the default
    1 ms (tilted flick), above the bound.  So this tests the equations (gyroscopic term,
    quaternion kinematics), not the default step."""
    exp = default_experiment()
    f = FLICKS[flick]
    if f:
        d = np.array(f["direction"])
        exp = exp.with_flick(
            direction=tuple(d / np.linalg.norm(d)), point_m=f["point_m"], force_N=f["force_N"]
        )
    theta = theta_for(exp)
    m = get_model("rigid")
    pulse = pulse_force(exp.flick.force_N, exp.flick.start_s, exp.flick.duration_s)
    grid = make_grid([0.0, exp.flick.start_s + 0.424], [exp.flick.start_s, exp.flick.end_s], 1e-4)
    xs = integrate(m, m.initial_state(0, 0, 0), grid, step_forces(pulse, grid), theta)
    flight = grid.t_s >= exp.flick.end_s - 1e-12
    energy, l_world = _energy_momentum(xs[flight], np.array(exp.board.inertia))
    assert energy[0] > 0.01  # the flick really spun the board up (0.07 J for the paper flick)
    e_drift = np.max(np.abs(energy - energy[0])) / energy[0]
    l_drift = np.max(np.linalg.norm(l_world - l_world[0], axis=1)) / np.linalg.norm(l_world[0])
    assert e_drift < 1e-9, f"energy drift {e_drift:.2e}"
    assert l_drift < 1e-9, f"momentum drift {l_drift:.2e}"
    # the body rates themselves do change (the gyroscopic term is at work), so this is not trivial
    w = m.layout.rates_of(xs[flight])
    assert np.max(np.abs(w - w[0])) > 0.01 * np.max(np.abs(w[0]))


def test_paper_model_does_not_conserve_world_momentum():
    """What the paper model omits shows: integrating body rates as Euler-angle rates (and no
    gyroscopic term) leaves the world angular momentum of a tumbling flip far from constant."""
    exp = default_experiment().with_flick(direction=(0.0, 0.0, -1.0), point_m=(0.11, 0.05, 0.0), force_N=9.0)
    tr = simulate(exp, "paper", max_step_s=1e-4)
    flight = tr.time_s >= exp.flick.end_s
    inertia = np.array(exp.board.inertia)
    l_world = np.einsum(
        "nij,nj->ni", quat_to_matrix(tr.quat[flight]), inertia * np.radians(tr.rates_dps[flight])
    )
    drift = np.max(np.linalg.norm(l_world - l_world[0], axis=1)) / np.linalg.norm(l_world[0])
    assert drift > 0.05


# ----------------------------------------------------------------------------- RK4 order


def test_rk4_error_falls_16x_per_halving_on_the_torque_free_top():
    """Global error of classic RK4 is C h^4 (1 + O(h)): halving the step divides it by 16.

    Band 13-19: the O(h^5) correction may shift the ratio by up to ~20 % at the largest step
    (omega h = 0.1 at 4 ms and 25 rad/s); a scheme of order 3 would give 8 and order 5 would
    give 32, so the band identifies order 4.  The errors (4e-5 ... 9e-9 rad/s) are far above
    rounding (~1e-13), so the ratio is not polluted by it."""
    inertia, a, c, t_end = PAPER_I, 15.0, 20.0, 0.5
    w0 = jacobi_rates(inertia, a, c, np.array([0.0]))[0]
    lay = get_model("rigid").layout
    x0 = lay.state(attitude=[1.0, 0, 0, 0], rates=w0)
    errs = []
    for h in (4e-3, 2e-3, 1e-3, 5e-4):
        t, xs = _free_run("rigid", x0, t_end, h, _theta(inertia))
        errs.append(np.max(np.abs(lay.rates_of(xs) - jacobi_rates(inertia, a, c, t))))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 13) & (ratios < 19)), f"errors {errs}, ratios {ratios}"


# ------------------------------------------------------------------ constant single-axis torque


@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_constant_roll_torque_matches_closed_form(model):
    """A constant body torque A about x from rest (the rebound effect with an infinite decay,
    starting at t = 0, no flick force): p = A t / Ix, roll = A t^2 / (2 Ix), nothing else moves.

    Rates: RK4 integrates a linear-in-time rate exactly (error = rounding, ~1e-12).  Angles: for
    the rigid model the quaternion kinematics are integrated with error ~(p h)^4; at h = 1 ms and
    p <= 30 rad/s over 0.4 s that is < 1e-6 rad, so 1e-4 deg is a safe bound."""
    amp, t_end = 0.01, 0.4  # N m -> alpha = 28 rad/s^2 on the paper board: roll reaches 127 deg
    theta = _theta(PAPER_I, **{"rebound.torque_Nm": amp, "rebound.decay_s": 1e15, "flick_end_s": 0.0})
    m = get_model(model)
    grid = make_grid(np.linspace(0, t_end, 201), (), 1e-3)
    xs = integrate(m, m.initial_state(0, 0, 0), grid, np.zeros((3, grid.steps)), theta)
    t = grid.t_s
    alpha = amp / PAPER_I[0]
    rates = m.layout.rates_of(xs)
    assert np.max(np.abs(rates[:, 0] - alpha * t)) < 1e-9
    assert np.max(np.abs(rates[:, 1:])) < 1e-12
    euler = m.attitude_to_euler_deg(xs)
    assert abs(euler[-1, 0]) > 90  # a large rotation, through the +-90 deg region
    assert np.max(np.abs(euler[:, 0] - np.degrees(0.5 * alpha * t**2))) < 1e-4
    assert np.max(np.abs(euler[:, 1:])) < 1e-9


@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_rebound_torque_switching_on_at_the_flick_end_matches_closed_form(model):
    """The rebound torque A exp(-(t - t_end)/decay) switches on at the flick end (a grid knot):
    p = A decay / Ix (1 - exp(-s/decay)) and roll = A decay / Ix (s - decay (1 - exp(-s/decay)))
    with s = t - t_end >= 0.  The step ending at t_end must see the torque off and the next one
    on (one-sided limits), otherwise the error is first order in h (0.7 deg/s at 1 ms, measured
    before this was fixed).  With the limits RK4's error here is ~(h/decay)^4 * A/Ix * decay,
    ~1e-9 rad/s: bounds 1e-6 rad/s and 1e-5 deg leave room for rounding only."""
    amp, decay, t_end, t_stop = -0.008, 0.06, 0.054, 0.4
    theta = _theta(PAPER_I, flick_end_s=t_end, **{"rebound.torque_Nm": amp, "rebound.decay_s": decay})
    m = get_model(model)
    grid = make_grid(np.linspace(0, t_stop, 201), (t_end,), 1e-3)
    xs = integrate(m, m.initial_state(0, 0, 0), grid, np.zeros((3, grid.steps)), theta)
    s = np.clip(grid.t_s - t_end, 0.0, None)
    k = amp * decay / PAPER_I[0]
    p_exact = k * (1 - np.exp(-s / decay))
    roll_exact = k * (s - decay * (1 - np.exp(-s / decay)))
    rates = m.layout.rates_of(xs)
    assert np.max(np.abs(rates[:, 0] - p_exact)) < 1e-6
    euler = m.attitude_to_euler_deg(xs)
    assert np.max(np.abs(euler[:, 0] - np.degrees(roll_exact))) < 1e-5
    assert np.degrees(roll_exact[-1]) < -15  # a sizeable rotation (-22 deg)


@pytest.mark.parametrize("model", ["rigid", "paper"])
def test_constant_yaw_torque_during_pulse_matches_closed_form(model):
    """The toe-friction term alone (zero flick direction: no r x F torque) gives the constant yaw
    torque tau_z = mu F |r_xy| during the pulse and none after: the yaw rate ramps linearly during
    the pulse, then stays constant, and yaw is the matching piecewise quadratic/linear curve.
    Both pulse edges are grid knots, so RK4 is exact for the rate (piecewise linear in t)."""
    f_n, mu, start, dur, t_end = 6.0, 0.4, 0.029, 0.025, 0.3
    r = np.array([0.0895, 0.0425, 0.0])
    tau = mu * f_n * np.hypot(r[0], r[1])
    theta = _theta(
        PAPER_I,
        point_x_m=r[0],
        point_y_m=r[1],
        dir_x=0.0,
        dir_y=0.0,
        dir_z=0.0,
        flick_end_s=start + dur,
        **{"toe_friction.mu": mu},
    )
    m = get_model(model)
    grid = make_grid(np.linspace(0, t_end, 151), (start, start + dur), 1e-3)
    xs = integrate(m, m.initial_state(0, 0, 0), grid, step_forces(pulse_force(f_n, start, dur), grid), theta)
    t = grid.t_s
    alpha = tau / PAPER_I[2]
    on = np.clip(t - start, 0.0, dur)
    rate_exact = alpha * on
    yaw_exact = 0.5 * alpha * on**2 + alpha * dur * np.clip(t - start - dur, 0.0, None)
    rates = m.layout.rates_of(xs)
    assert np.max(np.abs(rates[:, 2] - rate_exact)) < 1e-9
    assert np.max(np.abs(rates[:, :2])) < 1e-12
    euler = m.attitude_to_euler_deg(xs)
    assert np.max(np.abs(euler[:, 2] - np.degrees(yaw_exact))) < 1e-4
    assert np.max(np.abs(euler[:, :2])) < 1e-9


# ------------------------------------------------------------------------------ pure roll flick


def test_pure_roll_flick_paper_equals_rigid_and_obeys_first_integral():
    """r = (0, y, 0), force straight down: the board only rolls, omega = (p, 0, 0), so the
    gyroscopic term vanishes and Euler-angle rates equal body rates: the two models must agree.

    During the flick I p' = -y F cos(roll) (the force stays vertical in the world), whose first
    integral from rest is p^2 = -2 y F sin(roll) / Ix.  Tolerances: the rigid model integrates a
    quaternion, the paper model the angle itself; the two RK4 discretisations differ by at most
    ~(p h)^4 ~ 5e-8 rad at 1 ms and p = 15 rad/s (measured: 5e-9 deg, 7e-9 deg/s), so 1e-6 deg and
    1e-6 deg/s are safe; the first integral is met to RK4 accuracy at the flick end."""
    y, f_n = 0.0425, 5.0
    exp = default_experiment().with_flick(point_m=(0.0, y, 0.0), force_N=f_n)
    rigid = simulate(exp, "rigid")
    paper = simulate(exp, "paper")
    assert np.max(np.abs(rigid.euler_deg - paper.euler_deg)) < 1e-6
    assert np.max(np.abs(rigid.rates_dps - paper.rates_dps)) < 1e-6
    assert np.max(np.abs(rigid.euler_deg[:, 1:])) < 1e-6 and np.max(np.abs(rigid.rates_dps[:, 1:])) < 1e-6
    assert rigid.euler_deg[-1, 0] < -300  # close to a full kickflip (the roll is negative)

    # first integral at the samples inside the flick and at its end
    during = (rigid.time_s > exp.flick.start_s) & (rigid.time_s <= exp.flick.end_s + 1e-12)
    p = np.radians(rigid.rates_dps[during, 0])
    roll = np.radians(rigid.euler_deg[during, 0])
    lhs, rhs = p**2, -2 * y * f_n * np.sin(roll) / PAPER_I[0]
    assert np.max(np.abs(lhs - rhs)) / np.max(rhs) < 1e-6
    # after the flick the rate is constant and the roll is linear in time
    after = rigid.time_s > exp.flick.end_s + 1e-9
    assert np.ptp(rigid.rates_dps[after, 0]) < 1e-9


# --------------------------------------------------------------- properties (hypothesis)

ANGLE = st.floats(-np.pi + 1e-6, np.pi - 1e-6)
PITCH = st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3)  # away from gimbal lock, where roll/yaw are not unique
VEC = st.tuples(*[st.floats(-3.0, 3.0)] * 3)


def _rzyx(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return (
        np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    )


@settings(max_examples=200, deadline=None)
@given(ANGLE, PITCH, ANGLE)
def test_euler_quaternion_round_trip_and_matrix(roll, pitch, yaw):
    q = euler_to_quat(roll, pitch, yaw)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    # the quaternion's matrix is Rz(yaw) Ry(pitch) Rx(roll) of spec section 1
    assert np.allclose(quat_to_matrix(q), _rzyx(roll, pitch, yaw), atol=1e-12)
    # the round trip: errors grow like 1/cos(pitch) near gimbal lock (cos >= 1e-3 here)
    back = quat_to_euler(q)
    assert np.allclose(back, [roll, pitch, yaw], atol=1e-9 / np.cos(pitch))
    # -q is the same rotation
    assert np.allclose(quat_to_euler(-q), back, atol=1e-9 / np.cos(pitch))


@settings(max_examples=200, deadline=None)
@given(VEC)
def test_rotvec_round_trip_and_rodrigues(v):
    v = np.array(v)
    angle = np.linalg.norm(v)
    assume(angle < np.pi - 1e-6)
    q = quat_from_rotvec(v)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    assert np.allclose(quat_to_rotvec(q), v, atol=1e-9)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    if angle > 1e-8:
        rod = np.eye(3) + np.sin(angle) / angle * k + (1 - np.cos(angle)) / angle**2 * (k @ k)
    else:
        rod = np.eye(3) + k
    assert np.allclose(quat_to_matrix(q), rod, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(VEC, VEC)
def test_quaternion_product_composes_rotations(a, b):
    qa, qb = quat_from_rotvec(np.array(a)), quat_from_rotvec(np.array(b))
    assert np.allclose(
        quat_to_matrix(quat_multiply(qa, qb)), quat_to_matrix(qa) @ quat_to_matrix(qb), atol=1e-12
    )


@settings(max_examples=100, deadline=None)
@given(st.floats(-8 * np.pi, 8 * np.pi), PITCH)
def test_unwrapped_roll_follows_a_continuous_rotation_past_180_deg(total, pitch):
    """A roll sweep from 0 to ``total`` (up to 4 turns) at a fixed pitch: the unwrapped roll is
    the sweep itself, not wrapped into (-180, 180]."""
    roll = np.linspace(0.0, total, 400)  # steps < 8 deg, well under 180
    q = euler_to_quat(roll, np.full_like(roll, pitch), np.zeros_like(roll))
    euler = quat_to_euler_unwrapped_deg(q)
    assert np.allclose(euler[:, 0], np.degrees(roll), atol=1e-6)
    assert np.allclose(euler[:, 1], np.degrees(pitch), atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(ANGLE, st.floats(-1.5, 1.5))
def test_gravity_tilt_inverts_the_rest_reading(roll, pitch):
    """At rest the accelerometer reads R^T (0, 0, +g): gravity_tilt recovers roll and pitch."""
    acc = _rzyx(roll, pitch, 0.3).T @ np.array([0.0, 0.0, 1.0])
    r, p = gravity_tilt(acc)
    assert np.allclose([r, p], [roll, pitch], atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(ANGLE, PITCH, ANGLE)
def test_casadi_initial_state_and_quat_agree_with_numpy(roll, pitch, yaw):
    rigid, paper = get_model("rigid"), get_model("paper")
    q_np = euler_to_quat(roll, pitch, yaw)
    assert np.allclose(rigid.initial_state(roll, pitch, yaw)[:4], q_np, atol=1e-12)
    q_paper = np.asarray(paper.quat(paper.initial_state(roll, pitch, yaw))).ravel()
    assert np.allclose(q_paper, q_np, atol=1e-12)


TIMES = st.lists(st.floats(0.0, 1.0), min_size=2, max_size=15, unique=True)


@settings(max_examples=150, deadline=None)
@given(TIMES, st.lists(st.floats(-0.2, 1.2), max_size=6), st.floats(1e-3, 0.2))
# found by hypothesis: a breakpoint 1e-16 s before the last output time used to replace it
@example(t_out=[0.0, 1.0], breakpoints=[0.9999999999999999], max_step=0.125)
def test_make_grid_invariants(t_out, breakpoints, max_step):
    t_out = np.sort(np.array(t_out))
    assume(np.min(np.diff(t_out)) > 1e-6)
    grid = make_grid(t_out, breakpoints, max_step)
    t = grid.t_s
    assert np.all(np.diff(t) > 0)
    assert t[0] == t_out[0] and t[-1] == t_out[-1]
    # every output time is a knot, found by out_index
    assert np.max(np.abs(t[grid.out_index] - t_out)) <= 1e-9
    # every breakpoint inside the span is a knot (within the 1 ns merge)
    for b in breakpoints:
        if t_out[0] < b < t_out[-1]:
            assert np.min(np.abs(t - b)) <= 1e-9
    # no step exceeds the maximum, and no more steps than needed: each span between consecutive
    # required knots is split into ceil(span / max_step) equal steps
    assert np.max(grid.h_s) <= max_step * (1 + 1e-9)
    required = np.unique(np.concatenate([t_out, [b for b in breakpoints if t_out[0] < b < t_out[-1]]]))
    required = required[np.concatenate([[True], np.diff(required) > 1e-9])]
    needed = sum(max(1, int(np.ceil(s / max_step - 1e-9))) for s in np.diff(required))
    assert grid.steps == needed
    assert len(grid.t0_s) == len(grid.h_s) == grid.steps


@settings(max_examples=100, deadline=None)
@given(st.floats(0.0, 0.3), st.floats(1e-3, 0.1), st.floats(1e-4, 5e-3), st.floats(0.1, 20.0))
def test_pulse_on_a_split_grid_is_constant_within_every_step(start, duration, max_step, force):
    """With the pulse edges as knots, the force is constant over every step (one-sided limits at
    the edges), so RK4 never integrates across a jump."""
    t_end = start + duration + 0.05
    t_out = np.linspace(0.0, t_end, 7)
    # knots closer than 1 ns are merged by design; edges that near another knot (a sub-ns
    # pulse offset, physically meaningless) are outside this property
    gaps = np.abs(t_out[:, None] - np.array([start, start + duration])[None, :])
    assume(np.all((gaps == 0) | (gaps > 1e-6)))
    grid = make_grid(t_out, [start, start + duration], max_step)
    f = step_forces(pulse_force(force, start, duration), grid)
    assert np.array_equal(f[0], f[1]) and np.array_equal(f[1], f[2])
    mid = grid.t0_s + grid.h_s / 2
    inside = (mid > start) & (mid < start + duration)
    assert np.all(f[1][inside] == force) and np.all(f[1][~inside] == 0.0)
    # the impulse is exact: sum of F h over the steps equals force * duration
    assert np.sum(f[1] * grid.h_s) == pytest.approx(force * duration, rel=1e-9)


# ------------------------------------------------------------------ batch = one flip at a time


@pytest.mark.slow
@pytest.mark.parametrize(
    "model,compiled,neutral",
    [("rigid", True, True), ("rigid", False, False), ("paper", False, True), ("paper", False, False)],
)
def test_batch_integration_equals_single_flips(model, compiled, neutral):
    """`integrate_batch` (threads, groups of flips side by side, per-flip theta, x0 and force
    scale, selected knots, the specialised step when every effect is neutral) gives each flip's
    `integrate` result.
    Tolerance 1e-10 (state units): compiled C may contract a*b+c into one rounding (FMA), so the
    two paths agree to rounding, not bit for bit."""
    from kickflip.dynamics.integrators import effects_neutral, integrate_batch

    rng = np.random.default_rng(7)
    b = 11  # not a multiple of the group width times the threads: the padding is exercised
    exp = default_experiment()
    base = theta_for(exp, () if neutral else ("rebound", "air_drag"), None, model)
    thetas = np.tile(base, (b, 1))
    thetas[:, LAYOUT.index["point_x_m"]] = rng.uniform(0.06, 0.13, b)
    thetas[:, LAYOUT.index["point_y_m"]] = rng.uniform(0.02, 0.055, b)
    assert effects_neutral(thetas) == neutral
    m = get_model(model)
    x0 = np.array([m.initial_state(*rng.uniform(-0.3, 0.3, 3)) for _ in range(b)])
    fscale = rng.uniform(0.5, 2.0, b)
    grid = make_grid(np.linspace(0, 0.3, 31), [exp.flick.start_s, exp.flick.end_s], 2e-3)
    forces = step_forces(pulse_force(exp.flick.force_N, exp.flick.start_s, exp.flick.duration_s), grid)
    select = (0, *grid.out_index[5::5])
    out = integrate_batch(m, x0, grid, forces, thetas, select, fscale, compiled=compiled)
    assert out.shape == (b, len(select), m.nx)
    # one thread, or a batch too small for groups, gives the same
    one = integrate_batch(m, x0[:3], grid, forces, thetas[:3], select, fscale[:3], compiled=False, threads=1)
    assert np.max(np.abs(one - out[:3])) < 1e-10
    for k in range(b):
        xs = integrate(m, x0[k], grid, forces * fscale[k], thetas[k])
        assert np.max(np.abs(out[k] - xs[list(select)])) < 1e-10
    assert np.ptp(out[:, -1, m.layout.rates.start]) > 0.1  # the flips really differ


@pytest.mark.slow
@pytest.mark.parametrize("n_pulses", [2, 6])
def test_batch_force_free_segments_equal_single_flips(n_pulses):
    """Steps without flick force run a specialised force-free step (`force_segments`): with several
    pulses (two, and six, more runs than `MAX_SEGMENTS`, where the general step runs throughout)
    every flip still equals its `integrate` result, to rounding (see the test above)."""
    from kickflip.dynamics.integrators import MAX_SEGMENTS, force_segments, integrate_batch

    exp = default_experiment()
    m = get_model("rigid")
    starts = 0.02 + 0.04 * np.arange(n_pulses)
    edges = np.sort(np.r_[starts, starts + 0.01])
    grid = make_grid(np.linspace(0, 0.3, 31), edges, 2e-3)
    forces = sum(step_forces(pulse_force(3.0, s, 0.01), grid) for s in starts)
    runs = force_segments(forces)
    assert sum(n for _, n in runs) == grid.steps
    assert len(runs) == (2 * n_pulses + 1 if 2 * n_pulses + 1 <= MAX_SEGMENTS else 1)
    rng = np.random.default_rng(3)
    b = 8
    thetas = np.tile(theta_for(exp, (), None, "rigid"), (b, 1))
    thetas[:, LAYOUT.index["point_x_m"]] = rng.uniform(0.06, 0.13, b)
    x0 = np.array(m.initial_state(0.1, -0.05, 0.0))
    select = tuple(range(0, grid.steps + 1, 7))
    out = integrate_batch(m, x0, grid, forces, thetas, select)
    for k in range(b):
        xs = integrate(m, x0, grid, forces, thetas[k])
        assert np.max(np.abs(out[k] - xs[list(select)])) < 1e-10
