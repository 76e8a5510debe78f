"""``kickflip fit`` on the lab flip of the seed paper: the paper's story, the JSON contract, bad input."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from kickflip.dynamics.effects import EFFECTS, LAYOUT
from kickflip.planner.cli import main
from kickflip.planner.fit import FitSession
from kickflip.sensing.data import lab_paths, load_lab


@pytest.fixture(scope="module")
def session():
    rec, exp = load_lab("flip-5N")
    return FitSession(rec, exp)


@pytest.fixture()
def lab(tmp_path):
    csv, toml = lab_paths("flip-5N")
    dst = tmp_path / "flip.csv"
    shutil.copy(csv, dst)
    shutil.copy(toml, tmp_path / "flip.toml")
    return dst


def test_paper_story_base_model_misses_then_two_extensions_reach_the_noise(session):
    base = session.base()
    both = session.fit(("rebound", "table_contact"))
    # the base model has no table edge holding pitch and no deck rebound: the paper's Figure 11
    # shows it far off (pitch rates of hundreds of deg/s that the board never had)
    assert base.rms_dps > 0.10 * base.peak_roll_dps
    # the paper's corrected model was within +-5 %; the fitted one must be well inside that
    assert both.rms_dps < 0.01 * both.peak_roll_dps
    assert both.rms_dps < base.rms_dps / 10
    # pitch and yaw are at the gyro noise measured at rest (2x: the remaining roll misfit couples in)
    for k in (1, 2):
        assert both.rms_per_axis_dps[k] < 2 * both.noise_dps[k]
    # physics: the rebound adds to the roll (same sign as the flick's negative roll rate); the board
    # leaves the table after the flick started and within 0.1 s of its end
    assert both.params["rebound.torque_Nm"] < 0
    assert 0.298 < both.params["table_contact.release_s"] < 0.331 + 0.1
    assert both.baseline_rms_dps == pytest.approx(base.rms_dps)
    # the flick end is held at its falling-edge estimate; the rebound's decaying form holds its
    # ringing parameters at neutral (the simulated flip's deck does not ring)
    assert both.forms["rebound"].startswith("decaying")
    assert set(both.fixed) == {"force.end_s", "rebound.freq_hz", "rebound.sine_Nm"}
    for name, se in both.stderr.items():
        assert name in both.fixed or (np.isfinite(se) and se > 0), name


def test_the_three_effects_of_flip_5n_fit_it_to_the_noise(session):
    """The table edge, the rebound and the air drag explain flip-5N (a simulated recording whose
    simulator shares no code or forms with the tool: a smooth flick, drag as |w|^1.85): the fit
    with all three reaches the gyro noise, weighted (reduced chi-square) and in deg/s."""
    r = session.fit(("rebound", "table_contact", "air_drag"))
    assert np.sqrt(r.chi2) <= 1.5
    assert r.rms_dps <= 1.5 * max(r.noise_dps)


def test_adding_an_effect_never_fits_worse_than_the_base(session):
    """Nested models: the effect at its neutral value is the base model, so the extended fit itself
    must reach a cost no higher than the base fit's.  `FitSession.fit` would report the base solution
    instead if no start did (a fallback that says so in the warnings), so the test demands that the
    fallback was not needed and that the effect's own parameters moved off neutral."""
    base = session.base()
    for effect in ("gyro_scale", "force_lag"):
        r = session.fit((effect,), strict=False)
        assert not any("no start improved on the base model" in w for w in r.warnings), r.warnings
        assert r.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        assert r.cost <= base.cost * (1 + 1e-6)
        neutral = {n: LAYOUT.default[LAYOUT.index[n]] for n in EFFECTS[effect].param_names}
        assert any(r.params[n] != pytest.approx(v, abs=1e-9) for n, v in neutral.items())


def test_the_fallback_to_the_base_solution_is_reported(session, monkeypatch):
    """When no start of an extended fit improves on the base model, the base solution is returned
    with the effect at neutral values, and the warnings say so (a user must not read it as a fit)."""
    from kickflip.planner.fit import problem

    base = session.base()
    real_run = problem.FitSession._run

    def worse(self, free, values, fixed):  # every extended start ends above the base cost
        run = real_run(self, free, values, fixed)
        return dataclasses.replace(run, cost=base.cost * 1.5)

    monkeypatch.setattr(problem.FitSession, "_run", worse)
    r = session.fit(("force_lag",), strict=False)
    assert any("no start improved on the base model" in w for w in r.warnings)
    assert r.params["force_lag.lag_s"] == LAYOUT.default[LAYOUT.index["force_lag.lag_s"]]
    assert r.rms_dps == pytest.approx(base.rms_dps, rel=1e-9)


@pytest.mark.slow
def test_cli_fit_writes_the_spec_json_and_a_plot(lab, tmp_path, capsys):
    before = lab.read_bytes()
    out, fig = tmp_path / "fit.json", tmp_path / "fit.png"
    assert (
        main(["fit", str(lab), "--effects", "rebound,table_contact", "--json", str(out), "--plot", str(fig)])
        == 0
    )
    assert lab.read_bytes() == before
    data = json.loads(out.read_text())
    for key in ("effects", "params", "stderr", "rms_dps", "baseline_rms_dps"):
        assert key in data
    assert data["effects"] == ["rebound", "table_contact"]
    effect_params = [k for k in data["params"] if not k.startswith("force.")]
    # the rebound's decaying form: its ringing parameters are listed, held at neutral (zero)
    fitted = ["rebound.decay_s", "rebound.torque_Nm", "table_contact.release_s"]
    ringing = ["rebound.freq_hz", "rebound.sine_Nm"]
    assert sorted(effect_params) == sorted(fitted + ringing)
    assert data["forms"]["rebound"].startswith("decaying")
    assert all(n in data["fixed"] and data["params"][n] == 0.0 for n in ringing)
    assert all(k in LAYOUT.index for k in effect_params)
    assert set(data["stderr"]) == set(data["params"])
    assert data["rms_dps"] < data["baseline_rms_dps"] / 10
    # the fitted release comes after the recording's flick start (the planner's clock offset)
    assert 0 < data["flick_start_s"] < data["params"]["table_contact.release_s"]
    assert fig.stat().st_size > 20_000
    assert "rebound.torque_Nm" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        ["--effects", "warp_drive"],
        ["--effects", "gyroscopic_coupling"],  # paper model only
        ["--starts", "0"],
    ],
)
def test_cli_fit_bad_input_is_exit_2_one_line(lab, capsys, args):
    assert main(["fit", str(lab), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error:")


def test_cli_fit_missing_recording_is_exit_2(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "none.csv"), "--effects", "rebound"]) == 2
    assert capsys.readouterr().err.startswith("kickflip: error:")


def test_cli_fit_solver_failure_is_exit_1_with_advice(lab, capsys, monkeypatch):
    import kickflip.planner.fit.problem as problem

    # an iteration budget no fit can meet: IPOPT stops with Maximum_Iterations_Exceeded
    monkeypatch.setitem(problem.IPOPT_OPTIONS, "max_iter", 1)
    assert main(["fit", str(lab), "--effects", "rebound"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    # progress lines (the size of the work, each IPOPT solve), then one error line
    assert all(line.startswith("fit: ") for line in err[:-1])
    assert err[-1].startswith("kickflip: error: ") and "Maximum_Iterations_Exceeded" in err[-1]
    assert "try --starts 5" in err[-1]  # something this run (one start) did not do
