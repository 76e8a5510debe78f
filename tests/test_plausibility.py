"""Wrong units are refused before any work: exit 2, one line naming the likely unit, no file left.

Each case is a lab recording (or its experiment file) in the unit a user might log it in; the
checks must also let through what real recordings show (the lab flips, whole street sessions
with no rest at the start and a saturated gyro, long BROAD orientation trials).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import main
from kickflip.sensing import plausibility
from kickflip.sensing.data import lab_paths

COLUMNS = "time_s,acc_x_g,acc_y_g,acc_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps,force_N"


def _lab(tmp_path: Path, name: str, change=None, keep=None, meta_change=None) -> Path:
    """A copy of flip-5N with its columns changed by ``change(values)`` (rows kept by ``keep``)."""
    csv, toml = lab_paths("flip-5N")
    values = np.loadtxt(csv, delimiter=",", skiprows=1)
    if keep is not None:
        values = values[keep(values)]
    if change is not None:
        change(values)
    path = tmp_path / f"{name}.csv"
    np.savetxt(path, values, delimiter=",", header=COLUMNS, comments="", fmt="%.6f")
    text = Path(toml).read_text()
    (tmp_path / f"{name}.toml").write_text(meta_change(text) if meta_change else text)
    return path


def _every_25_hz(v: np.ndarray) -> np.ndarray:
    keep, last = [0], v[0, 0]
    for i in range(1, len(v)):
        if v[i, 0] - last >= 0.039:
            keep.append(i)
            last = v[i, 0]
    return np.array(keep)


def _scale(cols, factor):
    def change(v):
        v[:, cols] *= factor

    return change


CASES = {
    # name: (change, keep, meta_change, words the one line must hold)
    "millis": (_scale([0], 1000.0), None, None, ("time_s spans", "milliseconds? divide by 1000")),
    "rad_s": (_scale([4, 5, 6], np.pi / 180), None, None, ("rad/s? multiply by 57.2958",)),
    "counts": (_scale([1, 2, 3], 2048.0), None, None, ("raw counts", "divide by 2048")),
    "m_s2": (_scale([1, 2, 3], 9.80665), None, None, ("m/s^2? divide by 9.80665",)),
    "gyro_counts": (_scale([4, 5, 6], 16.4 * 3), None, None, ("raw counts? divide by 16.4",)),
    "hz25": (None, _every_25_hz, None, ("samples per 30 ms flick", "100 Hz")),
    "board_mm": (
        None,
        None,
        lambda t: t.replace("length_m = 0.30372", "length_m = 303.72").replace(
            "width_m = 0.12", "width_m = 120"
        ),
        ("[board] length_m = 303.72", "millimetres? divide by 1000"),
    ),
    "mass_g": (None, None, lambda t: t.replace("mass_kg = 0.3", "mass_kg = 300"), ("grams? divide by 1000",)),
    # before the landing impact: only the force column tells rad/s from a slow flip
    "rad_s_no_impact": (
        _scale([4, 5, 6], np.pi / 180),
        lambda v: v[:, 0] < 0.6,
        None,
        ("the recorded flick", "rad/s? multiply by 57.2958"),
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("command", ["estimate", "fit", "diagnose"])
def test_wrong_units_exit_2_with_the_unit_named(tmp_path, capsys, case, command):
    change, keep, meta_change, words = CASES[case]
    rec = _lab(tmp_path, case, change, keep, meta_change)
    before = sorted(p.name for p in tmp_path.iterdir())
    out = {"estimate": ["--out", str(tmp_path / "o.csv")], "fit": ["--json", str(tmp_path / "o.json")]}
    argv = [command, str(rec), *out.get(command, ["--json", str(tmp_path / "o.json")])]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error: "), err
    for w in words:
        assert w in err[0], err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_raw_log_at_another_accelerometer_range_is_named(tmp_path, capsys):
    csv, toml = lab_paths("flip-5N-raw")
    lines = Path(csv).read_text().splitlines()
    rows = [lines[0]]
    for line in lines[1:]:  # logged at +-2 g: 8x the counts of the file's +-16 g (clipped to int16)
        c = line.split(",")
        c[1:4] = [str(int(np.clip(int(x) * 8, -32768, 32767))) for x in c[1:4]]
        rows.append(",".join(c))
    rec = tmp_path / "raw.csv"
    rec.write_text("\n".join(rows) + "\n")
    shutil.copy(toml, tmp_path / "raw.toml")
    assert main(["estimate", str(rec), "--out", str(tmp_path / "o.csv")]) == 2
    assert "set [sensor] accel_range_g = 2" in capsys.readouterr().err


def test_millisecond_raw_clock_in_microseconds_is_named(tmp_path, capsys):
    csv, toml = lab_paths("flip-5N-raw")
    lines = Path(csv).read_text().splitlines()
    rows = [lines[0]] + [
        ",".join([str(int(ln.split(",")[0]) * 1000), *ln.split(",")[1:]]) for ln in lines[1:]
    ]
    rec = tmp_path / "raw.csv"
    rec.write_text("\n".join(rows) + "\n")
    shutil.copy(toml, tmp_path / "raw.toml")
    assert main(["estimate", str(rec), "--out", str(tmp_path / "o.csv")]) == 2
    assert "t_ms spans" in (err := capsys.readouterr().err) and "microseconds? divide by 1000" in err


@pytest.mark.parametrize("name", ["flip-5N", "flip-2.2N", "flip-scuff", "flip-5N-raw"])
def test_the_lab_recordings_pass(name):
    from kickflip.dynamics.experiment import load_experiment
    from kickflip.sensing.recording import load_recording

    csv, toml = lab_paths(name)
    exp = load_experiment(toml)
    rec = load_recording(csv, exp.sensor)
    plausibility.check_against_experiment(rec, exp)


def _session(rng: np.random.Generator, fs: float, seconds: float) -> tuple[np.ndarray, ...]:
    """Riding with no rest at the start: vibration, carving, a saturated flip, an impact."""
    t = np.arange(0.0, seconds, 1.0 / fs)
    acc = np.zeros((len(t), 3))
    acc[:, 2] = 1.0
    acc += rng.normal(0.0, 0.15, acc.shape)  # rolling vibration
    gyro = rng.normal(0.0, 25.0, (len(t), 3)) + 60.0 * np.sin(2 * np.pi * 0.3 * t)[:, None]
    k = len(t) // 2
    n = int(0.15 * fs)
    gyro[k : k + n, 0] = -2000.0  # a flip past full scale
    acc[k : k + n] = [0.0, 4.8, 0.3]  # centripetal on an off-centre IMU: steady, not gravity
    acc[k + n] = [0.5, 0.2, 15.5]  # the landing
    return t, acc, gyro


@pytest.mark.parametrize("seed", range(6))
def test_sessions_with_no_rest_pass(seed):
    rng = np.random.default_rng(seed)
    fs = float(rng.choice([100.0, 200.0, 400.0, 1000.0]))
    t, acc, gyro = _session(rng, fs, float(rng.uniform(5.0, 30.0)))
    plausibility.check_samples("session", "time_s", t, acc, gyro, 2000.0)
    # dropouts (rows of zeros, a stretch longer than the still window) and held repeats (a BLE logger
    # writing the same row again, with the same time stamp) are not unit errors
    k = int(rng.integers(0, len(t) // 3))
    acc_d, gyro_d = acc.copy(), gyro.copy()
    acc_d[k : k + int(0.3 * fs)] = 0.0
    gyro_d[k : k + int(0.3 * fs)] = 0.0
    plausibility.check_samples("dropouts", "time_s", t, acc_d, gyro_d, 2000.0)
    held = np.repeat(np.arange(len(t)), 2 + (np.arange(len(t)) % 3 == 0))
    plausibility.check_samples("held", "time_s", t[held], acc[held], gyro[held], 2000.0)
    # ... and the same session in the wrong units is caught
    with pytest.raises(Exception, match="m/s\\^2"):
        plausibility.check_samples("session", "time_s", t, acc * 9.80665, gyro, 2000.0)
    with pytest.raises(Exception, match="milliseconds"):
        plausibility.check_samples("session", "time_s", t * 1e3, acc, gyro, 2000.0)


def test_a_board_dropped_flat_is_not_taken_for_rad_s():
    """An impact with no turn at all (gyro noise only) is a drop, not a flip in rad/s."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 3.0, 0.005)
    acc = np.tile([0.0, 0.0, 1.0], (len(t), 1)) + rng.normal(0, 0.01, (len(t), 3))
    acc[300:340] = 0.0
    acc[340] = [0.0, 0.0, 6.0]
    gyro = rng.normal(0.0, 0.3, (len(t), 3))
    plausibility.check_samples("drop", "time_s", t, acc, gyro, 2000.0)


def test_a_raw_log_read_with_too_small_a_range_is_named(tmp_path, capsys):
    csv, toml = lab_paths("flip-5N-raw")
    shutil.copy(csv, tmp_path / "raw.csv")
    (tmp_path / "raw.toml").write_text(
        Path(toml).read_text().replace("[sensor]\n", "[sensor]\naccel_range_g = 2\n")
    )
    assert main(["estimate", str(tmp_path / "raw.csv"), "--out", str(tmp_path / "o.csv")]) == 2
    assert "set [sensor] accel_range_g = 16" in capsys.readouterr().err


def test_free_fall_with_no_still_stretch_is_not_a_unit_error():
    """A recording that starts in the flick (no still stretch): |a| near 0 g is free fall, not a unit."""
    t = np.arange(0.0, 0.5, 0.005)
    acc = np.full((len(t), 3), 0.01)
    gyro = np.tile([-700.0, 5.0, 3.0], (len(t), 1))
    plausibility.check_samples("flight", "time_s", t, acc, gyro, 2000.0)


def _slow_ride_with_a_curb(duration_s: float, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A gentle ride in deg/s (carving under 40 deg/s, one 6 g curb impact): or a flip in rad/s."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 0.005)
    gyro = rng.normal(0.0, 0.3, (t.size, 3))
    gyro[:, 2] += 12.0 * np.sin(2 * np.pi * t / 4.0)  # carving: +-12 deg/s of yaw, turns of ~8 deg
    acc = np.tile([0.0, 0.0, 1.0], (t.size, 1)) + rng.normal(0.0, 0.05, (t.size, 3))
    acc[t.size // 2, 2] = 6.0
    return t, acc, gyro


def test_a_short_recording_that_never_turns_fast_is_refused_as_rad_per_s():
    t, acc, gyro = _slow_ride_with_a_curb(3.0)
    with pytest.raises(InputError, match="rad/s"):
        plausibility.check_gyro_units("rec.csv", t, acc, gyro, 2000.0)


def test_a_long_trick_free_ride_is_not_refused_but_the_doubt_is_stated():
    """Over a whole session a trick-free ride with a curb drop looks like a flip in rad/s: it
    is not an error (no trick is a valid answer), and the trick report says what it cannot tell."""
    t, acc, gyro = _slow_ride_with_a_curb(40.0)
    plausibility.check_gyro_units("ride.csv", t, acc, gyro, 2000.0)  # no error
    assert "rad/s" in plausibility.rads_suspicion(t, acc, gyro)
    from kickflip.sensing.recording import Recording
    from kickflip.sensing.sessions.detector import find_tricks

    rec = Recording(time_s=t, acc_g=acc, gyro_dps=gyro, force_N=None, source="ride.csv")
    report = find_tricks(rec)
    assert report.tricks == ()
    assert any("rad/s" in w for w in report.warnings)
