"""Joint fits of several recordings of one board: the shared parameters' standard errors and the
bad-input contract of ``kickflip fit/diagnose A.csv B.csv ...``.

The coverage of the joint standard errors over many boards is a benchmark study
(``python -m benchmarks --only joint``); here one board is recorded four times and the standard
error of every shared parameter must fall as the information of the recordings adds up.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from kickflip.planner.cli import main
from kickflip.planner.fit import FitSession
from kickflip.planner.fit.joint import JointFitSession
from kickflip.testing.synthetic import synthetic_case

#: one board: its rebound and air drag (the synthetic truth is the fitting model, so the joint
#: standard errors can be checked against the truth)
BOARD = {
    "rebound.torque_Nm": -0.010,
    "rebound.decay_s": 0.050,
    "air_drag.cx_Nms2": 3e-6,
    "air_drag.cy_Nms2": 3e-5,
    "air_drag.cz_Nms2": 3e-5,
}
EFFECTS = ("rebound", "air_drag")
LAB = Path(__file__).resolve().parents[1] / "sensing" / "data" / "lab"


@pytest.fixture(scope="module")
def four_flicks():
    """Four recordings of the board (each seed draws its own flick force, duration and noise), and
    their joint fits of the first one, two and four."""
    cases = [synthetic_case(4100 + i, EFFECTS, values=BOARD) for i in range(4)]
    sessions = [FitSession(c.recording, c.experiment, fit_flick_end=True) for c in cases]
    fits = {n: JointFitSession(sessions[:n]).fit(EFFECTS, starts=2) for n in (2, 4)}
    return fits


@pytest.mark.slow
def test_shared_standard_errors_fall_as_one_over_root_n(four_flicks) -> None:
    j2, j4 = four_flicks[2], four_flicks[4]
    assert j4.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert set(j4.shared) == set(BOARD)
    alone = [{n: se for n, (_, se) in a.items()} for a in j4.alone]  # each recording fitted alone
    for name in BOARD:
        se1 = np.array([a[name] for a in alone])
        for n, j in ((2, j2), (4, j4)):
            se_n = j.stderr[name]
            # information adds up: 1/SE_n^2 = sum of the recordings' 1/SE^2 (each linearised at its
            # own fit, the joint at the shared solution: within 30 %)
            expected = float(np.sum(1.0 / se1[:n] ** 2) ** -0.5)
            assert expected / 1.3 < se_n < expected * 1.3, (name, n, se_n, expected)
            # about 1/sqrt(n): sqrt(n) SE_n within the flick-to-flick spread of the single SEs
            assert se1[:n].min() / 1.3 <= math.sqrt(n) * se_n <= se1[:n].max() * 1.3, (name, n)
        # and the board is found: the truth within 3.5 joint standard errors
        assert abs(j4.params[name] - BOARD[name]) < 3.5 * j4.stderr[name], name
    # the recordings agree on the board (the truth is one board)
    assert j4.consistency is not None and j4.consistency.agree
    # each recording keeps its own force nuisances
    scales = [r.params["force.scale"] for r in j4.recordings]
    assert len(set(scales)) == 4


# --------------------------------------------------------------------------- the command's contract


@pytest.fixture()
def lab_copies(tmp_path) -> tuple[Path, Path]:
    """Two lab recordings of one board (flip-5N and flip-2.2N) with their experiment files."""
    out = []
    for name in ("flip-5N", "flip-2.2N"):
        for ext in (".csv", ".toml"):
            shutil.copy(LAB / f"{name}{ext}", tmp_path / f"{name}{ext}")
        out.append(tmp_path / f"{name}.csv")
    return out[0], out[1]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error: "), err
    assert "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_different_boards_are_refused(lab_copies, command, capsys) -> None:
    a, b = lab_copies
    meta = b.with_suffix(".toml")
    meta.write_text(meta.read_text().replace("mass_kg = 0.3", "mass_kg = 0.35"))
    assert main([command, str(a), str(b)]) == 2
    line = _one_error_line(capsys)
    assert "board differs" in line and "mass_kg" in line


@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_a_recording_given_twice_is_refused(lab_copies, tmp_path, command, capsys) -> None:
    a, _ = lab_copies
    copy = tmp_path / "again.csv"
    shutil.copy(a, copy)
    shutil.copy(a.with_suffix(".toml"), tmp_path / "again.toml")
    assert main([command, str(a), str(copy)]) == 2
    assert "same recording" in _one_error_line(capsys)


def test_meta_given_neither_once_nor_per_recording_is_refused(lab_copies, capsys) -> None:
    a, b = lab_copies
    m = str(a.with_suffix(".toml"))
    assert main(["fit", str(a), str(b), str(a), "--meta", m, "--meta", m]) == 2
    assert "--meta given 2 times for 3 recordings" in _one_error_line(capsys)


def test_a_recording_that_is_not_one_lab_flip_is_refused(lab_copies, tmp_path, capsys) -> None:
    a, _ = lab_copies
    street = Path(__file__).resolve().parent / "data" / "street"
    for ext in (".csv", ".toml"):  # a riding session (simulated, independent simulator)
        shutil.copy(street / f"session-1{ext}", tmp_path / f"session-1{ext}")
    assert main(["fit", str(a), str(tmp_path / "session-1.csv"), "--effects", "rebound"]) == 2
    line = _one_error_line(capsys)
    assert "session-1.csv" in line and "not one lab flip" in line


def test_more_work_than_the_budget_is_refused(lab_copies, monkeypatch, capsys) -> None:
    import kickflip.planner.fit.budget as budget

    # each lab flip's window (about 400 RK4 steps) fits the budget alone, the two together do not
    monkeypatch.setattr(budget, "MAX_WINDOW_STEPS", 600)
    a, b = lab_copies
    assert main(["fit", str(a), str(b), "--effects", "rebound"]) == 2
    line = _one_error_line(capsys)
    assert "2 recordings hold" in line and "joint fit may hold" in line


def test_per_recording_needs_several_recordings_and_known_names(lab_copies, capsys) -> None:
    a, b = lab_copies
    assert main(["fit", str(a), "--effects", "rebound", "--per-recording", "rebound"]) == 2
    assert "needs several recordings" in _one_error_line(capsys)
    assert main(["fit", str(a), str(b), "--effects", "rebound", "--per-recording", "bounce"]) == 2
    assert "'bounce'" in _one_error_line(capsys)


@pytest.mark.slow
def test_joint_fit_json_figure_and_calibration(lab_copies, tmp_path, capsys) -> None:
    import kickflip

    a, b = lab_copies
    before = a.read_bytes()
    out, fig = tmp_path / "joint.json", tmp_path / "joint.png"
    args = ["fit", str(a), str(b), "--effects", "table_contact,rebound"]
    assert main([*args, "--per-recording", "rebound.torque_Nm", "--json", str(out), "--plot", str(fig)]) == 0
    d = json.loads(out.read_text())
    # the single fit's keys, for the shared parameters and the pooled residual
    for key in ("effects", "params", "stderr", "rms_dps", "baseline_rms_dps", "correlation", "warnings"):
        assert key in d
    assert d["shared"] == ["rebound.decay_s"] == list(d["params"])
    assert d["per_recording"] == ["rebound.torque_Nm", "table_contact.release_s"]
    assert [Path(r["source"]).name for r in d["recordings"]] == ["flip-5N.csv", "flip-2.2N.csv"]
    for r in d["recordings"]:
        # each recording: the shared value, its own release, rebound torque and force nuisances
        assert r["params"]["rebound.decay_s"] == d["params"]["rebound.decay_s"]
        assert {"table_contact.release_s", "rebound.torque_Nm", "force.scale"} <= set(r["params"])
        assert r["stderr"]["rebound.decay_s"] == d["stderr"]["rebound.decay_s"]
    assert d["consistency"]["dof"] == 1
    assert fig.stat().st_size > 10_000
    assert a.read_bytes() == before
    # the saved joint fit is a calibration of the board: its shared values
    cal = kickflip.load_calibration(out)
    assert dict(cal.values) == d["params"]
    assert "jointly" in capsys.readouterr().err
    # and `kickflip report` redraws it (each recording re-fitted with its saved values held)
    again = tmp_path / "again.png"
    assert main(["report", str(out), "--out", str(again)]) == 0
    assert again.stat().st_size > 10_000
