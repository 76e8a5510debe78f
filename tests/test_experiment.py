"""Experiment files (spec section 4): what loads, and every bad case as a clear `InputError`.

Each bad case names the key at fault in its message, so a user can fix the file from the one
line ``kickflip: error: ...`` the command prints (the CLI side is in test_cli_simulate.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from kickflip.dynamics.board import PAPER_BOARD, STREET_BOARD, Board, plate_inertia_kgm2, preset
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import default_experiment, load_experiment, meta_path_for

SPEC_EXAMPLE = """
[board]
length_m = 0.30372
width_m = 0.120
mass_kg = 0.300

[flick]
point_m = [0.0895, 0.0425, 0.0]
direction = [0.0, 0.0, -1.0]

[sensor]
position_m = [0.0, 0.0, 0.0]
gyro_range_dps = 2000
accel_range_g = 16

[initial]
roll_deg = 0.0
pitch_deg = 0.0
yaw_deg = 0.0

[plan]
force_max_N = 10.0
x_range_m = [0.06, 0.13]
y_range_m = [0.0, 0.06]
cone_deg = 30.0
target_time_s = 0.329
target_roll_deg = -360.0
"""

BOARD = "[board]\nlength_m = 0.30372\nwidth_m = 0.120\nmass_kg = 0.300\n"


def _write(tmp_path: Path, text: str | bytes, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


# ----------------------------------------------------------------------------- what loads


def test_spec_example_loads_with_units_and_defaults(tmp_path):
    exp = load_experiment(_write(tmp_path, SPEC_EXAMPLE))
    assert exp.board == Board(0.30372, 0.120, 0.300)
    assert exp.board.inertia == pytest.approx(plate_inertia_kgm2(0.30372, 0.120, 0.300))
    assert exp.flick.point_m == (0.0895, 0.0425, 0.0) and exp.flick.direction == (0.0, 0.0, -1.0)
    assert exp.sensor.gyro_lsb_per_dps == pytest.approx(16.4) and exp.sensor.accel_lsb_per_g == 2048
    assert exp.plan.x_range_m == (0.06, 0.13) and exp.plan.target_roll_deg == -360.0
    # force/start/duration were not given: the defaults are used and flick_keys says so
    assert exp.flick_keys == frozenset()
    assert exp.flick.force_N > 0 and exp.flick.duration_s > 0
    assert exp.source == str(tmp_path / "exp.toml")


def test_direction_is_normalised_and_explicit_flick_keys_recorded(tmp_path):
    text = BOARD + "[flick]\ndirection = [3.0, 0.0, -4.0]\nforce_N = 7\nduration_s = 0.03\n"
    exp = load_experiment(_write(tmp_path, text))
    assert exp.flick.direction == pytest.approx((0.6, 0.0, -0.8))
    assert math.isclose(sum(c * c for c in exp.flick.direction), 1.0)
    assert exp.flick.force_N == 7.0 and exp.flick_keys == frozenset({"force_N", "duration_s"})
    assert exp.flick.end_s == pytest.approx(exp.flick.start_s + 0.03)


def test_presets_and_inertia_override(tmp_path):
    # the seed paper's Table 2: 303.72 mm x 120 mm, 300 g
    assert (PAPER_BOARD.length_m, PAPER_BOARD.width_m, PAPER_BOARD.mass_kg) == (0.30372, 0.120, 0.300)
    # a complete street board: deck ~0.80 x 0.21 m, 2.4 kg, pitch inertia within the published
    # pendulum range 0.084-0.100 kg m^2, roll inertia well above the bare deck's plate value
    s = STREET_BOARD
    assert 0.78 <= s.length_m <= 0.82 and 0.20 <= s.width_m <= 0.22 and s.mass_kg == 2.4
    ix, iy, iz = s.inertia
    assert 0.084 <= iy <= 0.100
    assert ix > 1.5 * plate_inertia_kgm2(s.length_m, s.width_m, 1.4)[0]
    assert iz <= ix + iy + 1e-12 and ix <= iy + iz and iy <= ix + iz
    assert preset("street") is STREET_BOARD
    with pytest.raises(InputError, match="unknown board preset"):
        preset("longboard")
    exp = load_experiment(_write(tmp_path, '[board]\npreset = "street"\n'))
    assert exp.board.inertia == STREET_BOARD.inertia
    text = BOARD + "inertia_kgm2 = [4e-4, 2.5e-3, 2.8e-3]\n"
    assert load_experiment(_write(tmp_path, text)).board.inertia == (4e-4, 2.5e-3, 2.8e-3)


def test_loading_does_not_modify_the_file(tmp_path):
    p = _write(tmp_path, SPEC_EXAMPLE)
    before = (p.read_bytes(), p.stat().st_mtime_ns)
    load_experiment(p)
    assert (p.read_bytes(), p.stat().st_mtime_ns) == before


def test_default_experiment_and_meta_path():
    exp = default_experiment()
    assert exp.board == PAPER_BOARD and exp.flick.point_m == (0.0895, 0.0425, 0.0)
    assert exp.flick.force_N == 5.0  # the seed paper's pre-experiment: F = 5 N
    assert meta_path_for("data/flip.csv") == Path("data/flip.toml")


def test_with_flick_revalidates():
    exp = default_experiment()
    assert exp.with_flick(force_N=8.0).flick.force_N == 8.0
    with pytest.raises(InputError, match="off the deck"):
        exp.with_flick(point_m=(0.2, 0.0, 0.0))


# ----------------------------------------------------------------------------- bad cases


def _replace(key_line: str, new_line: str) -> str:
    assert key_line in SPEC_EXAMPLE
    return SPEC_EXAMPLE.replace(key_line, new_line)


BAD = {
    # missing sections / keys
    "missing-board": ("[flick]\nforce_N = 5.0\n", "[board]"),
    "missing-length": (_replace("length_m = 0.30372\n", ""), "length_m"),
    "missing-mass": (_replace("mass_kg = 0.300\n", ""), "mass_kg"),
    # wrong types
    "length-string": (_replace("length_m = 0.30372", 'length_m = "0.3"'), "length_m"),
    "length-bool": (_replace("length_m = 0.30372", "length_m = true"), "length_m"),
    "length-nan": (_replace("length_m = 0.30372", "length_m = nan"), "length_m"),
    "point-two-numbers": (
        _replace("point_m = [0.0895, 0.0425, 0.0]", "point_m = [0.0895, 0.0425]"),
        "point_m",
    ),
    "point-not-list": (_replace("point_m = [0.0895, 0.0425, 0.0]", "point_m = 0.0895"), "point_m"),
    "point-strings": (_replace("point_m = [0.0895, 0.0425, 0.0]", 'point_m = ["a", "b", "c"]'), "point_m"),
    "board-not-table": ("board = 3\n", "[board]"),
    "gyro-range-string": (_replace("gyro_range_dps = 2000", 'gyro_range_dps = "2000"'), "gyro_range_dps"),
    # non-positive geometry and mass
    "length-zero": (_replace("length_m = 0.30372", "length_m = 0.0"), "length_m"),
    "width-negative": (_replace("width_m = 0.120", "width_m = -0.12"), "width_m"),
    "mass-zero": (_replace("mass_kg = 0.300", "mass_kg = 0"), "mass_kg"),
    "inertia-negative": (BOARD + "inertia_kgm2 = [-4e-4, 2.5e-3, 2.8e-3]\n", "inertia_kgm2"),
    "inertia-triangle": (BOARD + "inertia_kgm2 = [1e-4, 1e-4, 5e-3]\n", "triangle"),
    # the flick
    "point-off-deck-x": (
        _replace("point_m = [0.0895, 0.0425, 0.0]", "point_m = [0.16, 0.0425, 0.0]"),
        "off the deck",
    ),
    "point-off-deck-y": (
        _replace("point_m = [0.0895, 0.0425, 0.0]", "point_m = [0.0895, -0.07, 0.0]"),
        "off the deck",
    ),
    "direction-zero": (_replace("direction = [0.0, 0.0, -1.0]", "direction = [0.0, 0.0, 0.0]"), "direction"),
    "force-negative": (BOARD + "[flick]\nforce_N = -1.0\n", "force_N"),
    "duration-zero": (BOARD + "[flick]\nduration_s = 0.0\n", "duration_s"),
    "start-negative": (BOARD + "[flick]\nstart_s = -0.01\n", "start_s"),
    # sensor and initial attitude
    "gyro-range-zero": (_replace("gyro_range_dps = 2000", "gyro_range_dps = 0"), "gyro_range_dps"),
    "accel-range-negative": (_replace("accel_range_g = 16", "accel_range_g = -16"), "accel_range_g"),
    "axes-repeated": (_replace("accel_range_g = 16", 'accel_range_g = 16\naxes = ["x", "-x", "z"]'), "axes"),
    "axes-unknown": (_replace("accel_range_g = 16", 'accel_range_g = 16\naxes = ["x", "y", "w"]'), "axes"),
    "axes-two": (_replace("accel_range_g = 16", 'accel_range_g = 16\naxes = ["x", "y"]'), "axes"),
    "stance-unknown": (SPEC_EXAMPLE + '\n[rider]\nstance = "mongo"\n', "stance"),
    "delay-negative": (_replace("accel_range_g = 16", "accel_range_g = 16\ndelay_ms = -1.0"), "delay_ms"),
    "delay-string": (_replace("accel_range_g = 16", 'accel_range_g = 16\ndelay_ms = "2"'), "delay_ms"),
    "pitch-at-gimbal-lock": (_replace("pitch_deg = 0.0", "pitch_deg = 90.0"), "pitch_deg"),
    # [plan] ranges
    "plan-x-reversed": (_replace("x_range_m = [0.06, 0.13]", "x_range_m = [0.13, 0.06]"), "x_range_m"),
    "plan-x-empty": (_replace("x_range_m = [0.06, 0.13]", "x_range_m = [0.1, 0.1]"), "x_range_m"),
    "plan-y-off-deck": (_replace("y_range_m = [0.0, 0.06]", "y_range_m = [0.0, 0.07]"), "y_range_m"),
    "plan-x-three": (_replace("x_range_m = [0.06, 0.13]", "x_range_m = [0.06, 0.1, 0.13]"), "x_range_m"),
    "plan-cone-too-wide": (_replace("cone_deg = 30.0", "cone_deg = 120.0"), "cone_deg"),
    "plan-force-zero": (_replace("force_max_N = 10.0", "force_max_N = 0.0"), "force_max_N"),
    "plan-target-before-flick": (_replace("target_time_s = 0.329", "target_time_s = 0.01"), "target_time_s"),
    "plan-target-roll-zero": (
        _replace("target_roll_deg = -360.0", "target_roll_deg = 0.0"),
        "target_roll_deg",
    ),
    # unknown names and broken files
    "unknown-section": (SPEC_EXAMPLE + "\n[wheels]\ncount = 4\n", "wheels"),
    "unknown-key": (_replace("mass_kg = 0.300", "mass_kg = 0.300\nmass_g = 300"), "mass_g"),
    "bad-preset": ('[board]\npreset = "longboard"\n', "preset"),
    "invalid-toml": (BOARD + "[flick\n", "invalid TOML"),
    "not-utf8": (b"[board]\nlength_m = 0.3 # \xff\xfe\n", "UTF-8"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_experiment_file_is_an_input_error_naming_the_fault(tmp_path, name):
    text, fragment = BAD[name]
    with pytest.raises(InputError) as info:
        load_experiment(_write(tmp_path, text))
    message = str(info.value)
    assert fragment in message, message
    assert "exp.toml" in message  # and which file
    assert "\n" not in message.strip()  # one line, for `kickflip: error: ...`


def test_missing_file_and_folder_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such experiment file"):
        load_experiment(tmp_path / "absent.toml")
    with pytest.raises(InputError):
        load_experiment(tmp_path)


def test_sensor_delay_loads_in_ms(tmp_path):
    """``[sensor] delay_ms`` (the MPU6050 low-pass filter's group delay) loads; absent it is 0."""
    exp = load_experiment(
        _write(tmp_path, _replace("accel_range_g = 16", "accel_range_g = 16\ndelay_ms = 1.9"))
    )
    assert exp.sensor.delay_ms == 1.9
    assert load_experiment(_write(tmp_path, SPEC_EXAMPLE)).sensor.delay_ms == 0.0


def test_session_keys_any_full_scale_axes_and_stance(tmp_path):
    """A street session's experiment: any positive full scale (not only the MPU6050's), signed axes,
    the rider's stance; ``position_m`` absent is recorded as absent (estimated from free flight)."""
    text = (
        '[board]\npreset = "street"\n[rider]\nstance = "goofy"\n'
        '[sensor]\naxes = ["-z", "+x", "-y"]\ngyro_range_dps = 2500\naccel_range_g = 24\n'
    )
    exp = load_experiment(_write(tmp_path, text))
    assert exp.sensor.axes == ("-z", "x", "-y")
    assert exp.sensor.gyro_range_dps == 2500.0 and exp.sensor.accel_range_g == 24.0
    assert exp.rider.stance == "goofy"
    assert "position_m" not in exp.sensor_keys
    plain = load_experiment(_write(tmp_path, SPEC_EXAMPLE))
    assert plain.sensor.axes == ("x", "y", "z") and plain.rider.stance == "regular"
    assert "position_m" in plain.sensor_keys
