"""The street board's effects in the one CasADi model: each term has the sign and size its physics
gives, in simulation, and the lab's candidates do not change.

Oracles: Euler's equations in closed form for a board pitching (or rolling) about one principal
axis, where the gyroscopic term vanishes; for the accelerometer, the second finite difference of
the sensor's world position along the integrated trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.dynamics.board import STREET_BOARD
from kickflip.dynamics.effect_library import TruckInertia
from kickflip.dynamics.effects import EFFECTS, LAYOUT
from kickflip.dynamics.experiment import parse_experiment
from kickflip.dynamics.integrators import integrate, make_grid, pulse_force, step_forces
from kickflip.dynamics.model import GRAVITY_MPS2, get_model
from kickflip.dynamics.simulate import simulate, theta_for
from kickflip.planner.diagnosis.search import candidates_for

IX, IY, IZ = STREET_BOARD.inertia
STREET = parse_experiment(
    {
        "board": {"preset": "street"},
        "flick": {
            "point_m": [0.0, 0.08, 0.0],
            "direction": [0.0, 0.0, -1.0],
            "force_N": 200.0,
            "start_s": 0.01,
            "duration_s": 0.005,
        },
    },
    "<street test>",
)


def _pitching(values: dict[str, float], q0_rps: float, t_end_s: float, step_s: float = 5e-4):
    """A street board pitching about its y axis alone (no flick): times and body rates (N, 3)."""
    m = get_model("rigid")
    theta = theta_for(STREET, (), None)
    theta = LAYOUT.vector(values, base=theta)
    t = np.arange(0.0, t_end_s + step_s / 2, step_s)
    grid = make_grid(t, (), step_s)
    x0 = m.layout.state([1.0, 0.0, 0.0, 0.0], rates=(0.0, q0_rps, 0.0))
    xs = integrate(m, x0, grid, np.zeros((3, grid.steps)), theta)[grid.out_index]
    return t, m.layout.rates_of(xs)


def test_the_lab_candidates_are_unchanged_and_the_street_has_its_own():
    # the lab diagnoses (README's table, tests/test_fit_lab.py) were made with exactly these
    lab = ("rebound", "table_contact", "air_drag", "toe_friction", "inertia", "gyro_scale")
    assert candidates_for("rigid") == (*lab, "gyro_misalignment", "force_lag")
    assert candidates_for("paper") == (*lab, "gyro_misalignment", "force_lag", "gyroscopic_coupling")
    street = candidates_for("rigid", "street")
    assert {"tail_contact", "foot_drag", "truck_inertia"} <= set(street)
    assert not {"table_contact", "force_lag", "lever_arm"} & set(street)  # no table, no force record
    # the lever arm acts on the accelerometer's prediction, which the gyro fits do not use
    assert EFFECTS["lever_arm"].channel == "accelerometer" and "street" in EFFECTS["lever_arm"].applies_to


def test_tail_contact_gives_a_nose_up_pitch_impulse_of_its_size():
    impulse, release, dur, q0 = 0.12, 0.03, 0.008, -4.0  # pitching nose-up at takeoff
    on = {
        "tail_contact.impulse_Nms": impulse,
        "tail_contact.release_s": release,
        "tail_contact.duration_s": dur,
    }
    t, w_on = _pitching(on, q0, 0.06)
    _, w_off = _pitching({}, q0, 0.06)
    before, after = t < release - dur - 1e-9, t > release + 1e-9
    assert np.array_equal(w_on[before], w_off[before])  # nothing before the contact
    # nose-up is negative body-y rate: the pitch rate steps by -J / I_y, exactly (a pure pitch)
    np.testing.assert_allclose(w_on[after, 1] - w_off[after, 1], -impulse / IY, rtol=1e-9)
    assert np.all(w_on[after, 1] < w_off[after, 1])
    np.testing.assert_array_equal(w_on[:, [0, 2]], 0.0)  # no roll, no yaw


def test_foot_drag_decays_the_pitch_rate_while_the_feet_are_on_and_stops_at_feet_off():
    c, release, q0 = 0.4, 0.08, -6.0
    t, w = _pitching({"foot_drag.c_Nms": c, "foot_drag.release_s": release}, q0, 0.15)
    on = t < release - 0.02  # well before the 3 ms feet-off switch
    # closed form of I_y dq/dt = -c q: exponential decay at c / I_y (RK4 at 0.5 ms: 1e-9; the
    # one-sided push's smoothing adds eps^2 / (4 q^2) of the torque, below 1e-4 here)
    np.testing.assert_allclose(w[on, 1], q0 * np.exp(-c * t[on] / IY), rtol=2e-4)
    off = t > release + 0.03
    assert np.ptp(w[off, 1]) < 1e-9 * abs(q0)  # untouched once the feet are off
    assert abs(w[off, 1][0]) < abs(q0) * np.exp(-c * (release - 0.01) / IY)  # it did decay


def test_the_front_foot_pushes_but_never_pulls():
    # the deck pitching nose-down (w_y > 0) moves away from the front foot: no torque, the rate stays
    values = {"foot_drag.c_Nms": 0.4, "foot_drag.release_s": 0.08}
    _, w = _pitching(values, 6.0, 0.05)
    # the push's smoothing leaves c eps^2 / (4 |s|) at a closing speed s of -6 rad/s: 2e-4 N m
    assert np.ptp(w[:, 1]) < 1e-3 * 6.0
    # a foot off the board's centre line rolls it as it levels the pitch: tau_x = -rho tau_y
    rho = 0.1
    _, w = _pitching({**values, "foot_drag.rho": rho}, -6.0, 0.02)
    dq, dp = w[-1, 1] - w[0, 1], w[-1, 0] - w[0, 0]
    assert dq > 0.0  # nose-up rate taken out
    # closed form over the first 20 ms, while the roll rate it makes is small: I_x dp = -rho I_y dq
    assert dp * IX == pytest.approx(-rho * IY * dq, rel=0.05)


def test_truck_inertia_lowers_the_roll_rate_of_the_same_flick_by_the_inertia_ratio():
    mass, height = 1.1, 0.07
    values = {"truck_inertia.mass_kg": mass, "truck_inertia.height_m": height}
    plain = simulate(STREET, t_end_s=0.03, fs_hz=1000)
    trucks = simulate(STREET, effects=("truck_inertia",), values=values, t_end_s=0.03, fs_hz=1000)
    ix_trucks = IX + mass * (height**2 + TruckInertia.HALF_TRACK_M**2)
    ratio = trucks.rates_dps[-1, 0] / plain.rates_dps[-1, 0]
    # a pure roll flick: the same roll impulse, so the rates stand in the inverse ratio of the roll
    # inertias (the world-fixed force turns with the board by 2-3 degrees during the 5 ms flick: 1e-3)
    assert ratio == pytest.approx(IX / ix_trucks, rel=1e-3)
    assert plain.rates_dps[-1, 0] < -300.0 and ratio < 0.8  # a real flick, roll inertia well up


def test_lever_arm_reproduces_the_rigid_body_specific_force_against_finite_differences():
    m = get_model("rigid")
    r = np.array([0.21, -0.05, -0.03])
    exp = parse_experiment(
        {
            "board": {"preset": "street"},
            "flick": {
                "point_m": [0.28, 0.08, 0.02],
                "direction": [0.3, 0.1, -1.0],
                "force_N": 120.0,
                "start_s": 0.005,
                "duration_s": 0.03,
            },
        }
    )
    theta = theta_for(
        exp, ("lever_arm",), {"lever_arm.x_m": r[0], "lever_arm.y_m": r[1], "lever_arm.z_m": r[2]}
    )
    h = 2e-5
    t = np.arange(0.0, 0.05 + h / 2, h)
    force = pulse_force(120.0, 0.005, 0.03)
    grid = make_grid(t, (0.005, 0.035), h)
    x0 = m.layout.state([1.0, 0.0, 0.0, 0.0], rates=(18.0, -6.0, 2.0), velocity=(0.0, 0.0, 2.0))
    xs = integrate(m, x0, grid, step_forces(force, grid), theta)[grid.out_index]
    quat = np.asarray(m.quat.map(len(xs))(xs.T)).T
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat(quat[:, [1, 2, 3, 0]])
    p = xs[:, m.layout.position] + rot.apply(r)
    k = np.flatnonzero(((t > 0.002) & (t < 0.004)) | ((t > 0.012) & (t < 0.03)) | (t > 0.04))[::50]
    k = k[(k > 0) & (k < len(t) - 1)]
    acc_fd = (p[k + 1] - 2 * p[k] + p[k - 1]) / h**2
    f_fd = rot[k].inv().apply(acc_fd + np.array([0.0, 0.0, GRAVITY_MPS2]))
    f_model = np.asarray(m.specific_force.map(len(k))(xs[k].T, force(t[k])[None, :], t[k][None, :], theta)).T
    # finite differences of the position integrated by RK4: rounding (1e-16 m / h^2) and the
    # O(h^2) truncation sit below 1e-4 m/s^2 of readings up to ~120 m/s^2
    np.testing.assert_allclose(f_model, f_fd, atol=2e-4)
    in_flight = t[k] > 0.04
    # the lever-arm terms read 1e4 times the tolerance in free flight
    assert np.max(np.linalg.norm(f_model[in_flight], axis=1)) > 2.0
    # with the lever arm off, the reading is the centre of mass's: zero in free flight
    neutral = theta_for(exp)
    f0 = np.asarray(m.specific_force.map(len(k))(xs[k].T, force(t[k])[None, :], t[k][None, :], neutral)).T
    np.testing.assert_allclose(f0[in_flight], 0.0, atol=1e-9)
