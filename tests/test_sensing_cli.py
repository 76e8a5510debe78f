"""``kickflip estimate``: an attitude row for every sample; every bad input is exit 2 with one line."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from kickflip.planner.cli import main
from kickflip.sensing.data import lab_paths


@pytest.fixture()
def lab(tmp_path):
    csv, toml = lab_paths("flip-5N")
    dst = tmp_path / "flip.csv"
    shutil.copy(csv, dst)
    shutil.copy(toml, tmp_path / "flip.toml")
    return dst


def test_estimate_writes_every_sample_and_a_plot(lab, tmp_path, capsys):
    before = lab.read_bytes()
    out, fig = tmp_path / "att.csv", tmp_path / "att.png"
    assert main(["estimate", str(lab), "--out", str(out), "--plot", str(fig)]) == 0
    assert lab.read_bytes() == before
    assert out.read_text().splitlines()[0] == "time_s,roll_deg,pitch_deg,yaw_deg"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    rec_t = np.loadtxt(lab, delimiter=",", skiprows=1)[:, 0]
    np.testing.assert_allclose(data[:, 0], rec_t)
    # the lab flip rolls about -700 deg/s for 0.4 s: well past -250 deg by the landing
    assert data[-1, 1] < -250 and np.all(np.abs(data[:, 2]) < 20)
    assert fig.stat().st_size > 10_000
    assert "landing 0.731 s" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["complementary", "kalman", "gyro", "tilt"])
def test_estimate_other_filters(lab, tmp_path, name):
    out = tmp_path / f"{name}.csv"
    assert main(["estimate", str(lab), "--filter", name, "--out", str(out)]) == 0
    assert len(out.read_text().splitlines()) == 162


def test_raw_log_with_meta(tmp_path):
    csv, toml = lab_paths("flip-5N-raw")
    out = tmp_path / "raw.csv"
    assert main(["estimate", str(csv), "--meta", str(toml), "--out", str(out)]) == 0
    ref = tmp_path / "ref.csv"
    assert main(["estimate", str(lab_paths("flip-5N")[0]), "--out", str(ref)]) == 0
    np.testing.assert_allclose(
        np.loadtxt(out, delimiter=",", skiprows=1), np.loadtxt(ref, delimiter=",", skiprows=1), atol=2e-3
    )


def _bad(lab: Path, edit) -> Path:
    lines = lab.read_text().splitlines()
    edit(lines)
    lab.write_text("\n".join(lines) + "\n")
    return lab


def _cell(row: int, col: int, value: str):
    def edit(lines: list[str]) -> None:
        cells = lines[row].split(",")
        cells[col] = value
        lines[row] = ",".join(cells)

    return edit


CASES = {
    "missing column": (
        lambda L: L.__setitem__(0, L[0].replace("acc_z_g", "acc_q")),
        "missing column(s) acc_z_g",
    ),
    "not a number": (_cell(20, 3, "1.0x"), "line 21, column acc_z_g: '1.0x' is not a number"),
    "not finite": (_cell(25, 4, "inf"), "line 26, column gyro_x_dps: inf is not a finite number"),
    "time goes back": (_cell(90, 0, "0.1"), "line 91, column time_s"),
    "too few samples": (lambda L: L.__delitem__(slice(15, None)), "needs at least 20"),
}


def test_no_rest_at_the_start_estimate_runs_fit_refuses(lab, tmp_path, capsys):
    """A recording that starts in motion is fine for `estimate` (riding sessions have no rest: the bias
    comes from the riding, and it says so); `fit` models one flick from rest and refuses it in one line
    naming --trick N."""
    _bad(lab, lambda L: L.__delitem__(slice(1, 58)))
    out = tmp_path / "att.csv"
    assert main(["estimate", str(lab), "--out", str(out)]) == 0
    assert len(out.read_text().splitlines()) == len(lab.read_text().splitlines())
    assert "gyro bias from riding" in capsys.readouterr().err
    assert main(["fit", str(lab)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no rest window at the start" in err[0] and "--trick N" in err[0]


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_recording_exit_2_one_line(lab, tmp_path, capsys, case):
    edit, text = CASES[case]
    _bad(lab, edit)
    before = lab.read_bytes()
    out = tmp_path / "att.csv"
    assert main(["estimate", str(lab), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error: ") and text in err[0]
    assert "Traceback" not in err[0]
    assert not out.exists() and lab.read_bytes() == before


def test_other_bad_inputs_exit_2(lab, tmp_path, capsys):
    out = str(tmp_path / "att.csv")
    cases = [
        ["estimate", str(tmp_path / "none.csv"), "--out", out],
        ["estimate", str(lab), "--meta", str(tmp_path / "none.toml"), "--out", out],
        ["estimate", str(lab), "--filter", "magic", "--out", out],
        ["estimate", str(lab), "--out", str(tmp_path / "no" / "dir" / "att.csv")],
        ["estimate", str(lab), "--out", str(lab)],
    ]
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[board\nlength_m = 1")
    cases.append(["estimate", str(lab), "--meta", str(bad_toml), "--out", out])
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) >= 1 and err[-1].startswith("kickflip: error: "), (argv, err)
    assert lab.read_text().startswith("time_s,")
