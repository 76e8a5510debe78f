"""The single street flip generator with hidden street effects: its truth is self-consistent, and
each hidden effect visibly changes what the tool is given against the null of the same seed.

Oracles are the generator's own fine-grid motion read with rigid-body mechanics (angular momentum,
torque-free Euler equations, the lever-arm formula), never its code paths; tolerances come from the
grid step and the effects' sizes."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.testing.street_flip import STREET_EFFECTS, drawn_effects, generate_street_flip

SEED = 3
#: five flips of one seed, about 6 s of CPU
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def flips() -> dict[str, object]:
    """The null and each effect alone, of one seed."""
    out = {"null": generate_street_flip(SEED, effects=())}
    for e in STREET_EFFECTS:
        out[e] = generate_street_flip(SEED, effects=(e,))
    return out


def _grid_window(f, t0: float, t1: float) -> np.ndarray:
    return (f.grid_time_s >= t0) & (f.grid_time_s <= t1)


def test_seeds_draw_nulls_and_every_effect():
    drawn = [drawn_effects(s) for s in range(400)]
    nulls = sum(1 for d in drawn if not d)
    assert 60 <= nulls <= 140  # a quarter (binomial sd 8.7)
    for e in STREET_EFFECTS:
        assert sum(1 for d in drawn if e in d) >= 40


def test_the_null_of_a_seed_is_the_same_flip_without_the_effect(flips):
    null = flips["null"]
    assert null.flip["effects"] == [] and null.flip["hidden"] == {}
    pop = null.truth["tricks"][0]["pop_s"]
    for e in STREET_EFFECTS:
        f = flips[e]
        assert f.flip["effects"] == [e] and set(f.flip["hidden"]) == {e}
        before = f.time_s < pop - 0.2  # the riding before the trick: the same samples, noise and all
        np.testing.assert_array_equal(f.gyro_dps[before], null.gyro_dps[before])
        np.testing.assert_array_equal(f.acc_g[before], null.acc_g[before])
        assert f.truth["sample_rate_hz"] == null.truth["sample_rate_hz"]
        assert f.truth["tricks"][0]["kind"] == null.truth["tricks"][0]["kind"]
        assert "force_N" not in f.csv_text().splitlines()[0]  # no force sensor


@pytest.mark.parametrize("effect", ["tail_contact", "foot_drag"])
def test_a_hidden_torque_visibly_changes_the_flight(flips, effect):
    null, f = flips["null"], flips[effect]
    takeoff = f.truth["tricks"][0]["takeoff_s"]
    landing = min(f.truth["tricks"][0]["landing_s"], null.truth["tricks"][0]["landing_s"])
    m = (f.time_s > takeoff) & (f.time_s < landing)
    diff = np.abs(f.output.clean_gyro_dps[m] - null.output.clean_gyro_dps[m])
    assert diff.max() > 20 * f.imu.gyro_noise_dps  # far beyond the noise of one sample
    # both land their turn: the flick was shot again for the hidden torque
    assert abs(f.truth["tricks"][0]["roll_deg"] - null.truth["tricks"][0]["roll_deg"]) < 60.0


def test_the_tail_contact_truth_is_the_change_of_pitch_momentum(flips):
    f = flips["tail_contact"]
    h = f.flip["hidden"]["tail_contact"]
    t0, t1 = h["contact_start_s"], h["release_s"]
    assert t0 is not None and t1 < f.flip["flick"]["start_s"]  # over before the flick starts
    iy = f.flip["board"]["inertia_kgm2"][1]
    piece = f.pieces[0]  # the trick's own 0.1 ms grid: the contact lasts a few milliseconds
    q = np.interp([t0, t1 + 1e-3], piece.time_s, piece.omega[:, 1])
    # nose-up positive: the pitch rate (body y, nose-up negative) changes by -J / I_y; over the
    # few milliseconds of contact the gyroscopic term at the pop's small roll and yaw rates is far
    # below 5 % of it
    dq = q[1] - q[0]
    assert -iy * dq == pytest.approx(h["pitch_impulse_Nms"], rel=0.05, abs=2e-3)
    assert abs(h["pitch_impulse_Nms"]) * 20 > iy * np.radians(f.imu.gyro_noise_dps)


def test_the_part_of_the_tail_contact_after_a_start_is_what_the_rates_change_by_after_it(flips):
    f = flips["tail_contact"]
    h = f.flip["hidden"]["tail_contact"]
    flight, piece = f.pieces[0].flight, f.pieces[0]
    t0, t1 = h["contact_start_s"], h["release_s"]
    assert flight.tail_pitch_impulse_after(t0 - 1e-3) == pytest.approx(h["pitch_impulse_Nms"], rel=1e-3)
    assert flight.tail_pitch_impulse_after(t1 + 1e-3) == 0.0  # released: all of it before that start
    mid = 0.5 * (t0 + t1)
    iy = f.flip["board"]["inertia_kgm2"][1]
    q = np.interp([mid, t1 + 1e-3], piece.time_s, piece.omega[:, 1])
    assert -iy * (q[1] - q[0]) == pytest.approx(flight.tail_pitch_impulse_after(mid), rel=0.05, abs=2e-3)
    # its size against the pop: the jump is the impulse over the pitch inertia
    assert h["pitch_rate_jump_dps"] == pytest.approx(np.degrees(abs(h["pitch_impulse_Nms"]) / iy), rel=1e-3)
    assert h["jump_over_pop"] > 0.0 and h["duration_s"] == pytest.approx(t1 - t0)


def test_the_flick_truth_is_the_change_of_roll_momentum(flips):
    f = flips["null"]
    fl = f.flip["flick"]
    t0, t1 = fl["start_s"], fl["start_s"] + fl["duration_s"]
    w = f.grid_omega[_grid_window(f, t0 - 5e-4, t1 + 5e-4)]
    ix = f.flip["board"]["inertia_kgm2"][0]
    # the toe pushes normal to the deck at the edge y: roll impulse -y J (gyroscopic coupling
    # during a 20-50 ms flick: within 10 %)
    assert ix * (w[-1, 0] - w[0, 0]) == pytest.approx(-fl["point_m"][1] * fl["impulse_Ns"], rel=0.1)
    assert fl["direction_body"] == [0.0, 0.0, -1.0]
    assert fl["edge"] == ("heel" if f.flip["kind"] == "kickflip" else "toe")


def _free_flight(f, t: np.ndarray) -> np.ndarray:
    tr = f.truth["tricks"][0]
    return (t > tr["feet_off_s"] + 0.02) & (t < tr["landing_s"] - 0.02)


def _euler_residual(f, inertia) -> float:
    """How far the true free flight (the generator's 2 kHz grid, central differences) is from the
    torque-free Euler equations with ``inertia``, relative to the angular acceleration."""
    t, w = f.grid_time_s, f.grid_omega
    k = np.flatnonzero(_free_flight(f, t))
    dw = (w[k + 1] - w[k - 1]) / (t[k + 1] - t[k - 1])[:, None]
    inertia = np.asarray(inertia)
    res = dw + np.cross(w[k], inertia * w[k]) / inertia
    return float(np.sqrt(np.mean(res**2)) / np.sqrt(np.mean(dw**2)))


def test_hidden_truck_inertia_is_in_what_the_file_states_not_in_the_motion(flips):
    null, f = flips["null"], flips["truck_inertia"]
    np.testing.assert_array_equal(f.gyro_dps, null.gyro_dps)  # the same board, the same flip
    stated = [float(v) for v in _toml_value(f.experiment_toml(), "inertia_kgm2")]
    true = f.flip["board"]["inertia_kgm2"]
    assert stated == pytest.approx(f.flip["board"]["deck_plate_inertia_kgm2"])
    assert [float(v) for v in _toml_value(null.experiment_toml(), "inertia_kgm2")] == pytest.approx(true)
    assert f.flip["hidden"]["truck_inertia"]["roll_ratio"] > 1.3  # roll well above the plate's
    # the free flight obeys the torque-free Euler equations with the true inertia (to the central
    # differences' error on the 0.5 ms grid) and misses them with the stated one
    assert _euler_residual(f, true) < 1e-3
    assert _euler_residual(f, stated) > 10 * _euler_residual(f, true)


def test_hidden_lever_arm_is_the_sensor_off_the_centre_of_mass(flips):
    null, f = flips["null"], flips["lever_arm"]
    np.testing.assert_array_equal(f.acc_g, null.acc_g)
    assert "position_m" not in f.experiment_toml() and "position_m" in null.experiment_toml()
    r = np.array(f.flip["hidden"]["lever_arm"]["position_m"])
    # noise-free board rates at the sample instants of the free flight, central differences
    t = f.output.true_time_s
    mount = f.imu.mount()
    w_all = np.radians(f.output.clean_gyro_dps @ np.linalg.inv(mount).T)
    k = np.flatnonzero(_free_flight(f, t))[1:-1]
    w = w_all[k]
    dw = (w_all[k + 1] - w_all[k - 1]) / (t[k + 1] - t[k - 1])[:, None]
    # in free flight the centre of mass reads 0 g: the accelerometer reads dw/dt x r + w x (w x r)
    f_board = (np.cross(dw, r) + np.cross(w, np.cross(w, r))) / 9.80665
    measured = f.output.clean_acc_g[k] @ np.linalg.inv(mount).T
    err = np.sqrt(np.mean((measured - f_board) ** 2))
    assert err < 0.05 * np.sqrt(np.mean(f_board**2))
    assert np.sqrt(np.mean(f_board**2)) > 50 * f.imu.accel_noise_g  # not negligible


def _toml_value(text: str, key: str):
    import tomllib

    data = tomllib.loads(text)
    for section in data.values():
        if key in section:
            return section[key]
    raise KeyError(key)


def test_the_recording_is_one_flip_of_its_kind_to_the_tool(flips, tmp_path):
    import kickflip

    f = flips["null"]
    csv, toml = f.write(tmp_path, "flip")
    rec = kickflip.load_recording(csv, meta=toml)
    tricks = kickflip.find_tricks(rec).tricks
    assert len(tricks) == 1
    assert tricks[0].kind == f.flip["kind"]
