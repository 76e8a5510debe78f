"""``kickflip plan`` / ``sweep`` on the command line: bad input, calibration files, CSV output."""

from __future__ import annotations

import csv
import json

import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.simulate import simulate
from kickflip.planner.cli import main


@pytest.fixture(autouse=True, scope="module")
def _cold_compile_cache(tmp_path_factory):
    # CI starts with no compiled planning libraries: compile into a fresh folder, never the user's cache
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("KICKFLIP_CACHE_DIR", str(tmp_path_factory.mktemp("kickflip-cache")))
        yield


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "expected an error message"
    return err[-1]


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "--vary", "force,spin"],
        ["plan", "--calibration", "/nonexistent/fit.json"],
        ["plan", "--target-time", "0.01"],
        ["plan", "--meta", "/nonexistent/exp.toml"],
        ["plan", "--objective", "pitch-somewhere"],
        ["sweep", "spin"],
        ["sweep", "force", "--models", "rigid,wobbly"],
    ],
)
def test_bad_input_exits_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    line = _error_line(capsys)
    assert line.startswith("kickflip: error: ")
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "fit",
    [
        {"effects": ["rebound"], "params": {"rebound.torque_Nm": 7.0}},  # outside the LAYOUT bounds
        {"effects": ["gyroscopic_coupling"], "params": {"gyroscopic_coupling.gain": 1.0}},  # paper only
        {"effects": ["levitation"], "params": {}},
        {"effects": ["rebound"]},
        "not a fit",
    ],
)
def test_malformed_calibration_is_bad_input(tmp_path, fit, capsys):
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(fit))
    assert main(["plan", "--calibration", str(path)]) == 2
    assert _error_line(capsys).startswith("kickflip: error: ")


@pytest.mark.slow
def test_unreachable_target_is_a_solver_error_saying_what_to_try(capsys):
    # 10 turns in 0.3 s is beyond a 10 N flick: exit 1, one line with advice
    assert main(["plan", "--target-roll", "-3600", "--starts", "64", "--local", "1"]) == 1
    line = _error_line(capsys)
    assert line.startswith("kickflip: error: ") and "try" in line


def test_calibrated_plan_uses_the_fitted_effects(tmp_path, monkeypatch):
    # two structures of their own (effects on, force only): interpreted, not compiled cold (the same graphs)
    monkeypatch.setenv("KICKFLIP_COMPILE", "0")
    fitted = {"rebound.torque_Nm": -0.008, "rebound.decay_s": 0.06}
    fit = {
        "effects": ["rebound"],
        "params": {**fitted, "force_scale": 1.2},
        "stderr": {},
    }  # nuisance key ignored
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(fit))
    out_cal, out_raw = tmp_path / "cal.json", tmp_path / "raw.json"
    common = ["plan", "--vary", "force", "--starts", "64", "--local", "1", "--json"]
    assert main([*common, str(out_cal), "--calibration", str(path)]) == 0
    assert main([*common, str(out_raw)]) == 0
    cal, raw = json.loads(out_cal.read_text()), json.loads(out_raw.read_text())
    assert cal["effects_params"] == fitted
    # the rebound spins the board further, so the calibrated plan needs a clearly smaller force
    assert cal["force_N"] < 0.97 * raw["force_N"]
    # and with those effects on, `simulate` lands the target (RK4 at 1 ms vs the plan's grid: < 0.1 deg)
    exp = default_experiment().with_flick(force_N=cal["force_N"])
    tr = simulate(exp, "rigid", ["rebound"], fitted, t_end_s=cal["target_time_s"], fs_hz=1000)
    assert abs(tr.euler_deg[-1, 0] - (-360.0)) < 0.1
    assert path.read_text() == json.dumps(fit)  # the input is untouched


def test_sweep_writes_a_csv_per_series_and_model(tmp_path):
    out = tmp_path / "sweep.csv"
    assert main(["sweep", "point", "--points", "11", "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 2 * 2 * 11  # two series (x, y) in two models
    assert {r["model"] for r in rows} == {"rigid", "paper"}
    # a CSV value is the flick with that coordinate moved, through the same model as `simulate`
    row = next(r for r in rows if r["series"] == "y changed" and r["model"] == "rigid")
    moved = default_experiment().with_flick(point_m=(0.0895, 0.0425 + float(row["x"]) / 1e3, 0.0))
    ref = simulate(moved, "rigid", t_end_s=0.329, fs_hz=1000).euler_deg[-1, 0]
    assert abs(float(row["roll_deg"]) - ref) < 1e-3  # CSV keeps 4 decimals


def test_calibrated_table_release_moves_to_the_plans_clock(tmp_path):
    """A fit's table release is a time on the recording's clock (flick at 0.31 s there); planned
    for the paper's experiment (flick at 0.029 s) it keeps its 42 ms after the flick start.  A file
    without the fit's flick start keeps the fitted time as it is."""
    from kickflip.planner.calibration import load_calibration

    fit = {"effects": ["table_contact"], "params": {"table_contact.release_s": 0.352}, "flick_start_s": 0.31}
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(fit))
    cal = load_calibration(str(path))
    moved = cal.plan_values("rigid", default_experiment().flick.start_s)
    assert moved["table_contact.release_s"] == pytest.approx(0.029 + 0.042, abs=1e-12)
    assert cal.plan_values("rigid")["table_contact.release_s"] == 0.352
    del fit["flick_start_s"]
    path.write_text(json.dumps(fit))
    assert load_calibration(str(path)).plan_values("rigid", 0.029)["table_contact.release_s"] == 0.352
