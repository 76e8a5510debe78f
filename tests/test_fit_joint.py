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
def two_flicks():
    """Two recordings of the board (each seed draws its own flick force, duration and noise)."""
    return [synthetic_case(4100 + i, EFFECTS, values=BOARD) for i in range(2)]


@pytest.mark.study
def test_shared_standard_errors_fall_as_one_over_root_n(two_flicks) -> None:
    sessions = [FitSession(c.recording, c.experiment, fit_flick_end=True) for c in two_flicks]
    j = JointFitSession(sessions).fit(EFFECTS)
    assert j.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert set(j.shared) == set(BOARD)
    for name in BOARD:
        se1 = np.array([a[name][1] for a in j.alone])  # each recording fitted alone
        # information adds up: 1/SE^2 = sum of the recordings' 1/SE^2 (each linearised at its own
        # fit, the joint at the shared solution: within 30 %)
        expected = float(np.sum(1.0 / se1**2) ** -0.5)
        assert expected / 1.3 < j.stderr[name] < expected * 1.3, (name, j.stderr[name], expected)
        # about 1/sqrt(n): sqrt(2) SE_2 within the flick-to-flick spread of the single SEs
        assert se1.min() / 1.3 <= math.sqrt(2) * j.stderr[name] <= se1.max() * 1.3, name
        # and the board is found: the truth within 3.5 joint standard errors
        assert abs(j.params[name] - BOARD[name]) < 3.5 * j.stderr[name], name
    # the recordings agree on the board (the truth is one board)
    assert j.consistency is not None and j.consistency.agree
    # each recording keeps its own force nuisances
    assert j.recordings[0].params["force.scale"] != j.recordings[1].params["force.scale"]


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


@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_one_trick_of_several_recordings_is_refused(lab_copies, command, capsys) -> None:
    """``--trick N`` picks a trick of one session; a joint fit is of lab flips."""
    a, b = lab_copies
    assert main([command, str(a), str(b), "--trick", "1"]) == 2
    assert "--trick N takes one recording, got 2" in _one_error_line(capsys)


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


TOML = """[board]
length_m = 0.30372
width_m = 0.12
mass_kg = 0.3
"""


@pytest.mark.study
def test_joint_fit_json_figure_and_calibration(two_flicks, tmp_path, capsys) -> None:
    import kickflip
    from kickflip.sensing.recording import recording_csv_text

    paths = []
    for i, case in enumerate(two_flicks):  # the paper's board and flick point, written as a user would
        paths.append(tmp_path / f"flick-{i}.csv")
        paths[-1].write_text(recording_csv_text(case.recording))
        (tmp_path / f"flick-{i}.toml").write_text(TOML)
    before = paths[0].read_bytes()
    out, fig = tmp_path / "joint.json", tmp_path / "joint.png"
    args = ["fit", *map(str, paths), "--effects", "rebound,air_drag", "--per-recording", "rebound.torque_Nm"]
    assert main([*args, "--json", str(out), "--plot", str(fig)]) == 0
    d = json.loads(out.read_text())
    # the single fit's keys, for the shared parameters and the pooled residual
    for key in ("effects", "params", "stderr", "rms_dps", "baseline_rms_dps", "correlation", "warnings"):
        assert key in d
    shared = ["rebound.decay_s", "air_drag.cx_Nms2", "air_drag.cy_Nms2", "air_drag.cz_Nms2"]
    assert d["shared"] == shared == list(d["params"])
    assert d["per_recording"] == ["rebound.torque_Nm"]
    assert [Path(r["source"]).name for r in d["recordings"]] == ["flick-0.csv", "flick-1.csv"]
    for r in d["recordings"]:
        # each recording: the shared values, its own rebound torque and force nuisances
        assert all(r["params"][k] == d["params"][k] for k in shared)
        assert {"rebound.torque_Nm", "force.scale", "force.end_s"} <= set(r["params"])
        assert r["stderr"]["rebound.decay_s"] == d["stderr"]["rebound.decay_s"]
    assert d["consistency"]["dof"] == len(shared)
    assert fig.stat().st_size > 10_000
    assert paths[0].read_bytes() == before
    # the saved joint fit is a calibration of the board: its shared values
    cal = kickflip.load_calibration(out)
    assert dict(cal.values) == d["params"]
    assert "jointly" in capsys.readouterr().err
    # and `kickflip report` redraws it (each recording re-fitted with its saved values held)
    again = tmp_path / "again.png"
    assert main(["report", str(out), "--out", str(again)]) == 0
    assert again.stat().st_size > 10_000
