"""Loading and validating recordings: both formats agree, every bad input is one clear InputError."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Sensor
from kickflip.sensing.data import lab_names, lab_paths, load_lab
from kickflip.sensing.recording import Recording, load_recording, recording_csv_text


def lab_text(name: str = "flip-5N") -> list[str]:
    return lab_paths(name)[0].read_text().splitlines()


def write(tmp_path: Path, lines: list[str], name: str = "rec.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def test_lab_files_load_with_rate_jitter_and_force():
    assert {"flip-5N", "flip-2.2N", "flip-scuff", "flip-5N-raw"} <= set(lab_names())
    rec, exp = load_lab("flip-5N")
    assert rec.n == 161 and rec.force_N is not None
    # Arduino millis() logging at about 200 Hz: intervals are whole ms between 3 and 7
    assert 190 < rec.fs_hz < 210
    assert 0.3 < rec.jitter_ms < 2.0
    assert not rec.gyro_saturated.any() and not rec.acc_saturated.any()
    assert exp.board.mass_kg == pytest.approx(0.3)


def test_raw_log_converts_to_the_same_flip():
    # the raw int16 log is the same flip: counts / 16.4 LSB per deg/s and / 2048 LSB per g
    rec, _ = load_lab("flip-5N")
    raw, _ = load_lab("flip-5N-raw")
    np.testing.assert_allclose(raw.time_s, rec.time_s, atol=1e-9)
    # the CSV is rounded to 4 decimals in deg/s and 5 in g: half a unit of those
    np.testing.assert_allclose(raw.gyro_dps, rec.gyro_dps, atol=0.5e-4 + 1e-9)
    np.testing.assert_allclose(raw.acc_g, rec.acc_g, atol=0.5e-5 + 1e-9)
    np.testing.assert_allclose(raw.force_N, rec.force_N)


def test_input_is_not_modified_and_roundtrip(tmp_path):
    src = lab_paths("flip-2.2N")[0]
    before = src.read_bytes()
    rec = load_recording(src)
    assert src.read_bytes() == before
    p = tmp_path / "copy.csv"
    p.write_text(recording_csv_text(rec))
    again = load_recording(p)
    np.testing.assert_allclose(again.gyro_dps, rec.gyro_dps, atol=1e-4)


def test_saturation_is_flagged_in_csv_and_raw(tmp_path):
    lines = lab_text()
    cells = lines[120].split(",")
    cells[4] = "-1998.0488"  # -32768 / 16.4: gyro x at negative full scale
    lines[120] = ",".join(cells)
    rec = load_recording(write(tmp_path, lines))
    assert rec.gyro_saturated[119, 0] and rec.gyro_saturated.sum() == 1

    raw = lab_paths("flip-5N-raw")[0].read_text().splitlines()
    cells = raw[100].split(",")
    cells[3] = "32767"  # az at +full scale
    raw[100] = ",".join(cells)
    rec = load_recording(write(tmp_path, raw, "raw.csv"))
    assert rec.acc_saturated[99, 2] and rec.acc_saturated.sum() == 1


def test_raw_uses_sensor_ranges(tmp_path):
    raw = load_recording(lab_paths("flip-5N-raw")[0], Sensor(gyro_range_dps=1000, accel_range_g=16))
    ref = load_recording(lab_paths("flip-5N-raw")[0])
    # half the gyro range: twice the sensitivity, half the rate per count
    np.testing.assert_allclose(raw.gyro_dps, ref.gyro_dps / 2)
    np.testing.assert_allclose(raw.acc_g, ref.acc_g)


def _edit(lines: list[str], row: int, col: int, value: str) -> list[str]:
    out = list(lines)
    cells = out[row].split(",")
    cells[col] = value
    out[row] = ",".join(cells)
    return out


BAD_CASES = {
    "missing column": (
        lambda L: [L[0].replace("gyro_y_dps", "gyro_q")] + L[1:],
        r"line 1: missing column.*gyro_y_dps",
    ),
    "not a number": (lambda L: _edit(L, 30, 2, "abc"), r"line 31, column acc_y_g: 'abc' is not a number"),
    "empty cell": (lambda L: _edit(L, 30, 5, ""), r"line 31, column gyro_y_dps: '' is not a number"),
    "nan": (lambda L: _edit(L, 40, 6, "nan"), r"line 41, column gyro_z_dps: nan is not a finite"),
    "inf": (lambda L: _edit(L, 41, 1, "inf"), r"line 42, column acc_x_g: inf is not a finite"),
    "time not increasing": (
        lambda L: _edit(L, 50, 0, "0.100"),
        r"line 51, column time_s: .*strictly increasing",
    ),
    "too few values": (
        lambda L: L[:10] + [L[10].rsplit(",", 1)[0]] + L[11:],
        r"line 11: expected 8 values, got 7",
    ),
    "too few samples": (lambda L: L[:10], r"9 samples; a recording needs at least 20"),
    "empty file": (lambda L: [], r"empty file"),
    "header only": (lambda L: L[:1], r"0 samples"),
    "no header": (lambda L: L[1:], r"line 1: not a recording header"),
    "duplicate column": (lambda L: [L[0].replace("acc_y_g", "acc_x_g")] + L[1:], r"duplicate column"),
    "negative force": (
        lambda L: _edit(L, 70, 7, "-1.5"),
        r"line 71, column force_N: force -1.5 N is negative",
    ),
    "beyond full scale": (lambda L: _edit(L, 70, 4, "2500"), r"line 71, column gyro_x_dps: 2500 exceeds"),
    "no rest at start": (lambda L: [L[0]] + L[61:], r"no rest window at the start"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_csv_is_one_input_error_naming_the_place(tmp_path, case):
    change, pattern = BAD_CASES[case]
    lines = change(lab_text())
    p = write(tmp_path, lines)
    before = p.read_bytes()
    with pytest.raises(InputError, match=pattern) as info:
        load_recording(p)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(p))
    assert p.read_bytes() == before


@pytest.mark.parametrize(
    "cell, value, pattern",
    [
        (2, "12.5", r"line 41, column ay: 12.5 is not an int16 count"),
        (4, "40000", r"line 41, column gx: 40000 is not an int16 count"),
        (0, "x", r"line 41, column t_ms: 'x' is not a number"),
    ],
)
def test_bad_raw_log(tmp_path, cell, value, pattern):
    lines = _edit(lab_paths("flip-5N-raw")[0].read_text().splitlines(), 40, cell, value)
    with pytest.raises(InputError, match=pattern):
        load_recording(write(tmp_path, lines))


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such recording file"):
        load_recording(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="is a folder"):
        load_recording(tmp_path)
    b = tmp_path / "bin.csv"
    b.write_bytes(b"\x00\x01\x02time_s")
    with pytest.raises(InputError, match="not a text file"):
        load_recording(b)
    u = tmp_path / "latin.csv"
    u.write_bytes("time_s,acc_x_g\n\xe9".encode("latin-1"))
    with pytest.raises(InputError, match="not a UTF-8"):
        load_recording(u)


def test_in_memory_recording_checks_shapes_and_time():
    t = np.arange(30) * 0.005
    rec = Recording(t, np.zeros((30, 3)), np.zeros((30, 3)))
    assert rec.n == 30 and rec.fs_hz == pytest.approx(200.0)
    with pytest.raises(InputError, match="acc_g must have shape"):
        Recording(t, np.zeros((29, 3)), np.zeros((30, 3)))
    with pytest.raises(InputError, match="strictly increasing"):
        Recording(t[::-1], np.zeros((30, 3)), np.zeros((30, 3)))
