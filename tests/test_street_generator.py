"""The street-session generator (``kickflip.testing.street``): physics oracles on its own truth,
determinism, every kind reachable, trick-free sessions, the files it writes, and the tricks study's
scoring (a perfect detector scores perfectly)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from kickflip.testing import street_trick as st
from kickflip.testing.street import KINDS, generate_session
from kickflip.testing.street_imu import axes_matrix as _axes_matrix
from kickflip.testing.street_rotations import heading_rad

pytestmark = pytest.mark.slow  # each session is a few seconds of shooting on a loaded machine


@pytest.fixture(scope="module")
def kickflip_session():
    return generate_session(
        3, duration_s=14.0, n_tricks=1, kinds="kickflip", stance="regular", rate_hz=400.0, still_first=False
    )


@pytest.fixture(scope="module")
def board():
    return st.draw_board(np.random.default_rng(11))


def _flat_base() -> st.RideBase:
    t = np.arange(0.0, 4.0, 5e-4)
    z = np.zeros_like(t)
    return st.RideBase(t, (z, z, z + 0.3), (z, z, z), np.zeros((t.size, 3)))


def _trick(kind: str, stance: str, seed: int, board) -> st.TrickPiece:
    rng = np.random.default_rng(seed)
    for _ in range(12):
        try:
            return st.simulate_trick(st.draw_plan(kind, stance, 2.0, rng), board, _flat_base())
        except st.TrickRejected:
            continue
    raise AssertionError(f"{kind}: no plan landed in 12 draws")


def test_free_flight_specific_force_is_zero_at_the_centre_of_mass(kickflip_session):
    """The noise-free accelerometer, mapped back to the board through the true mounting and with the
    lever-arm terms of the true motion removed, reads ~0 g while the board flies feet-off."""
    s = kickflip_session
    (trick,) = s.truth["tricks"]
    out = s.output
    t = out.true_time_s
    fly = (t > trick["feet_off_s"] + 0.005) & (t < trick["landing_s"] - 0.005)
    assert fly.sum() > 50
    acc_board = out.clean_acc_g @ s.imu.mount()  # v_board = M^T v_sensor, row vectors
    omega = np.stack([np.interp(t, s.grid_time_s, s.grid_omega[:, k]) for k in range(3)], axis=1)
    domega = np.stack([np.interp(t, s.grid_time_s, s.grid_domega[:, k]) for k in range(3)], axis=1)
    r = np.asarray(s.imu.position_m)
    lever = np.cross(domega, r) + np.cross(omega, np.cross(omega, r))
    f_com_g = acc_board - lever / st.GRAVITY_MPS2
    assert np.max(np.abs(f_com_g[fly])) < 0.03
    # and the lever-arm terms themselves are not negligible there (the test has teeth)
    assert np.max(np.linalg.norm(acc_board[fly], axis=1)) > 0.3


def test_angular_momentum_is_conserved_in_the_world_frame_during_flight(board):
    for kind in ("kickflip", "tre_flip", "shove_it"):
        piece = _trick(kind, "regular", 5, board)
        p = piece.plan
        t = np.linspace(p.feet_off_s + 1e-3, p.landing_s - 1e-3, 200)
        rot, omega, _, f = piece.flight.state(t)
        momentum = rot.apply(omega * board.inertia)
        spread = np.max(np.linalg.norm(momentum - momentum[0], axis=1)) / np.linalg.norm(momentum[0])
        assert spread < 1e-6, kind
        assert np.max(np.abs(f)) == 0.0
        # while the feet are on, it is not conserved (the oracle can fail)
        t_on = np.linspace(p.takeoff_s + 0.01, p.feet_off_s - 0.01, 50)
        rot_on, omega_on, _, _ = piece.flight.state(t_on)
        m_on = rot_on.apply(omega_on * board.inertia)
        assert np.max(np.linalg.norm(m_on - m_on[0], axis=1)) > 1e-3


def test_kickflip_deck_normal_turns_once_towards_the_nose_negative_for_regular(kickflip_session, board):
    (trick,) = kickflip_session.truth["tricks"]
    assert trick["deck_flips"] == 1
    assert -400.0 < trick["roll_deg"] < -320.0
    assert abs(trick["yaw_deg"]) < 30.0
    goofy = _trick("kickflip", "goofy", 8, board).truth
    assert goofy["deck_flips"] == 1 and 320.0 < goofy["roll_deg"] < 400.0


def test_tre_flip_body_x_integral_is_not_360_but_one_deck_turn_and_a_full_heading_turn(board):
    piece = _trick("tre_flip", "regular", 21, board)
    truth = piece.truth
    assert truth["deck_flips"] == 1
    assert abs(truth["yaw_deg"] + 360.0) < 45.0
    assert abs(truth["roll_deg"] + 360.0) > 25.0  # a precessing body: the integral is not the flip
    p = piece.plan
    m = (piece.time_s >= p.pop_s) & (piece.time_s <= p.landing_s)
    turned = heading_rad(piece.rot[np.flatnonzero(m)])
    assert abs(math.degrees(turned[-1] - turned[0]) - truth["yaw_deg"]) < 0.05


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_reachable_with_its_turns(kind, board):
    flips, half_turns = st.KIND_TURNS[kind]
    truth = _trick(kind, "regular", 100 + KINDS.index(kind), board).truth
    assert truth["kind"] == kind
    assert truth["deck_flips"] == abs(flips)
    if half_turns:
        assert abs(abs(truth["yaw_deg"]) - 180.0 * abs(half_turns)) < 45.0
    else:
        assert abs(truth["yaw_deg"]) < 45.0
    if kind != "tre_flip":
        assert abs(truth["roll_deg"] - 360.0 * flips) < 75.0
    else:
        assert -560.0 < truth["roll_deg"] < -320.0
    assert 0.25 < truth["airtime_s"] < 0.65
    assert truth["pop_s"] < truth["takeoff_s"] < truth["feet_off_s"] < truth["landing_s"]


def test_same_seed_same_session_other_seed_other_session():
    a = generate_session(5, duration_s=10.0, n_tricks=1, kinds="ollie")
    b = generate_session(5, duration_s=10.0, n_tricks=1, kinds="ollie")
    c = generate_session(6, duration_s=10.0, n_tricks=1, kinds="ollie")
    assert np.array_equal(a.time_s, b.time_s) and np.array_equal(a.gyro_dps, b.gyro_dps)
    assert np.array_equal(a.acc_g, b.acc_g) and a.truth == b.truth
    assert a.truth != c.truth


def test_trick_free_session_has_no_trick_and_riding_time():
    s = generate_session(9, duration_s=20.0, trick_free=True, rate_hz=100.0, held_prob=0.25)
    assert s.truth["tricks"] == []
    assert s.truth["riding_s"] > 5.0
    same = np.all(np.diff(np.column_stack([s.acc_g, s.gyro_dps]), axis=0) == 0.0, axis=1)
    assert same.mean() > 0.1  # held repeats at 100 Hz, as a BLE logger writes them
    assert 0.1 < s.truth["held_repeats"] < 0.4


def test_files_are_what_the_spec_says(tmp_path, kickflip_session):
    s = kickflip_session
    csv, toml = s.write(tmp_path, "ride")
    lines = csv.read_text().splitlines()
    assert lines[0] == "time_s,acc_x_g,acc_y_g,acc_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (s.time_s.size, 7)
    assert np.all(np.diff(data[:, 0]) > 0)
    assert np.max(np.abs(data[:, 4:])) <= s.imu.gyro_range_dps
    exp = tomllib.loads(toml.read_text())
    assert exp["board"]["preset"] == "street"
    assert exp["rider"]["stance"] == "regular"
    assert exp["sensor"]["axes"] == list(s.imu.axes)
    assert "tilt_deg" not in exp["sensor"]
    assert ("position_m" in exp["sensor"]) == s.imu.position_given
    # the stated axes (without the unstated tilt) put gravity within a few degrees of the board's z
    # while rolling before the trick
    t = s.output.true_time_s
    calm = (t > 0.5) & (t < s.truth["tricks"][0]["pop_s"] - 0.5)
    g_board = np.median(data[calm, 1:4], axis=0) @ _axes_matrix(s.imu.axes).T
    tilt = math.degrees(math.acos(g_board[2] / np.linalg.norm(g_board)))
    assert 0.0 < tilt < 8.0


def test_perfect_detector_scores_perfectly(kickflip_session):
    from benchmarks.tricks import Score

    score = Score()
    truth = kickflip_session.truth
    score.add(1, truth, [dict(t) for t in truth["tricks"]])
    score.add(2, {"tricks": [], "riding_s": 30.0}, [])
    assert score.recall == 1.0 and score.kinds_right == 1.0
    assert score.n_false == 0 and score.false_in_trick_free == 0
    assert max(score.airtime_ms) == 0.0 and max(score.roll_deg) == 0.0
    # and a wrong detector does not
    first = truth["tricks"][0]
    bad = dict(first, kind="ollie", takeoff_s=first["takeoff_s"] + 0.01, airtime_s=first["airtime_s"] - 0.01)
    worse = Score()
    worse.add(1, truth, [bad, {"kind": "ollie", "takeoff_s": 1.0, "landing_s": 1.3, "airtime_s": 0.3}])
    assert worse.kinds_right == 0.0 and worse.n_false == 1 and max(worse.airtime_ms) > 5.0
