"""The public Python API (``import kickflip``) and the example scripts that use it.

What a script relies on: the installed package imports from anywhere and nothing is installed
under a generic top-level name; a fit's calibration goes to the planner directly, with no file in
between; the results carry named fields; wrong arguments are an `InputError` with one clear
message; the examples in ``examples/`` run as a user runs them (a separate process, outside the
repository).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from dataclasses import FrozenInstanceError
from pathlib import Path

import numpy as np
import pytest

import kickflip
from kickflip.dynamics.simulate import simulate as simulate_internal
from kickflip.planner.plan.problem import PlanProblem

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: the seed paper's plan (rigid model, its experiment and bounds): least peak pitch, deg
PAPER_OPTIMUM_DEG = 21.3632


def _python(code_or_args: str | list[str], cwd: Path, timeout: float = 600, **env: str):
    """Run Python in a fresh process from ``cwd`` (a snippet, or a script and its arguments)."""
    args = ["-c", textwrap.dedent(code_or_args)] if isinstance(code_or_args, str) else code_or_args
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "KICKFLIP_DEBUG": "1", **env},
    )


@pytest.fixture(scope="module")
def flip5n() -> kickflip.RecordedFlip:
    return kickflip.lab_recording("flip-5N")


@pytest.fixture(scope="module")
def table_fit(flip5n) -> kickflip.Calibration:
    return kickflip.fit(flip5n, effects=["table_contact"])


# ----------------------------------------------------------------------------- the package


def test_only_kickflip_is_importable_from_outside_the_repository(tmp_path):
    code = """
        import importlib
        for name in ("dynamics", "sensing", "planner"):
            try:
                importlib.import_module(name)
            except ModuleNotFoundError:
                continue
            raise SystemExit(f"{name} is importable")
        import kickflip
        print(kickflip.__file__)
        print(",".join(kickflip.__all__))
    """
    r = _python(code, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    path, names = r.stdout.splitlines()
    assert not Path(path).resolve().is_relative_to(tmp_path)
    for name in ("load_recording", "load_experiment", "lab_recording", "simulate", "estimate", "fit"):
        assert name in names.split(",")
    for name in ("diagnose", "plan", "Calibration", "Plan", "InputError"):
        assert name in names.split(",")


def test_every_public_name_is_documented():
    for name in kickflip.__all__:
        if name == "__version__":
            continue
        obj = getattr(kickflip, name)
        assert obj.__doc__ and len(obj.__doc__.strip()) > 20, name


# ----------------------------------------------------------------------------- calibration -> plan


def test_a_calibration_keeps_model_values_apart_from_the_nuisances(table_fit):
    assert set(table_fit.values) == {"table_contact.release_s"}
    assert set(table_fit.nuisances) >= {"force.scale", "force.shift_s"}
    assert set(table_fit.stderr) >= set(table_fit.values) | {"force.scale"}
    assert table_fit.fit is not None and table_fit.fit.params == {**table_fit.values, **table_fit.nuisances}
    assert table_fit.rms_dps < table_fit.baseline_rms_dps
    with pytest.raises(FrozenInstanceError):
        table_fit.model = "paper"  # type: ignore[misc]


def test_the_planner_refuses_a_fits_nuisances_when_the_problem_is_built(table_fit):
    exp = kickflip.paper_experiment()
    with pytest.raises(kickflip.InputError, match="force.scale"):
        PlanProblem(exp, values=table_fit.fit.params)
    PlanProblem(exp, values=table_fit.plan_values())  # the model values alone are accepted


def test_a_saved_calibration_reads_back_as_the_same_calibration(table_fit, tmp_path):
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(table_fit.to_json()))
    back = kickflip.load_calibration(path)
    assert back.values == pytest.approx(table_fit.values)
    assert back.nuisances == pytest.approx(table_fit.nuisances)
    assert (back.effects, back.model, back.flick_start_s) == (
        table_fit.effects,
        table_fit.model,
        table_fit.flick_start_s,
    )
    # on the plan's clock the release keeps its delay after the flick start (flip-5N: 0.298 s there)
    start = kickflip.paper_experiment().flick.start_s
    moved = back.plan_values("rigid", start)["table_contact.release_s"]
    assert moved == pytest.approx(
        table_fit.values["table_contact.release_s"] - table_fit.flick_start_s + start
    )
    assert table_fit.plan_values("rigid", start) == pytest.approx(back.plan_values("rigid", start))


@pytest.mark.slow
def test_plan_takes_the_calibration_directly(table_fit):
    p = kickflip.plan(calibration=table_fit, starts=16)
    assert p.roll_deg == pytest.approx(p.target_roll_deg, abs=2.0)
    assert p.values["table_contact.release_s"] == pytest.approx(
        table_fit.plan_values("rigid", p.start_s)["table_contact.release_s"]
    )
    assert not any(k.startswith(("force.", "pulse.")) for k in p.values)
    # the calibration's board (flip-5N's experiment) is planned for
    assert p.problem.experiment.source == table_fit.experiment.source


def test_a_calibration_of_the_paper_model_cannot_plan_the_rigid_one():
    cal = kickflip.Calibration(("gyroscopic_coupling",), "paper", {"gyroscopic_coupling.gain": 0.99})
    with pytest.raises(kickflip.InputError, match="gyroscopic_coupling"):
        kickflip.plan(calibration=cal, model="rigid")
    with pytest.raises(kickflip.InputError, match="not a model parameter"):
        kickflip.Calibration((), "rigid", {"force.scale": 1.0})


# ----------------------------------------------------------------------------- named results


@pytest.mark.slow
def test_plan_of_the_paper_experiment_is_the_known_optimum():
    p = kickflip.plan()
    assert p.roll_deg == pytest.approx(-360.0, abs=0.05)
    assert p.max_abs_pitch_deg == pytest.approx(PAPER_OPTIMUM_DEG, abs=2e-3)
    assert np.linalg.norm(p.direction) == pytest.approx(1.0)
    assert len(p.point_m) == 3 and p.robust is None
    data = p.to_json()
    for key in ("force_N", "point_m", "direction", "start_s", "duration_s", "target_time_s"):
        assert key in data
    assert data["max_abs_pitch_deg"] == p.max_abs_pitch_deg
    tr = p.trajectory()
    assert tr.roll_deg[-1] == pytest.approx(p.roll_deg, abs=1e-9)


@pytest.mark.slow
def test_plan_reports_its_robustness_when_asked():
    p = kickflip.plan(vary="force", robust="evaluate", mc=400, starts=8)
    assert p.robust is not None and 0.0 <= p.robust.probability <= 1.0
    assert p.robust.nominal.n == 400
    assert p.to_json()["robust"]["nominal_plan"]["probability"] == p.robust.probability


def test_simulate_returns_named_arrays():
    exp = kickflip.paper_experiment()
    tr = kickflip.simulate(exp, "rigid", ["rebound"], t_end_s=0.3, fs_hz=200)
    ref = simulate_internal(exp, "rigid", ("rebound",), t_end_s=0.3, fs_hz=200)
    np.testing.assert_array_equal(tr.time_s, ref.time_s)
    for k, name in enumerate(("roll_deg", "pitch_deg", "yaw_deg")):
        np.testing.assert_array_equal(getattr(tr, name), ref.euler_deg[:, k])
    for k, name in enumerate(("rate_x_dps", "rate_y_dps", "rate_z_dps")):
        np.testing.assert_array_equal(getattr(tr, name), ref.rates_dps[:, k])
    assert tr.effects == ("rebound",) and tr.model == "rigid"
    # a parameter by name changes the flight; the paper model is the other physics
    stronger = kickflip.simulate(exp, values={"rebound.torque_Nm": -0.05}, effects="rebound", t_end_s=0.3)
    assert stronger.roll_deg[-1] < tr.roll_deg[-1] - 1.0
    assert kickflip.simulate(exp, "paper", t_end_s=0.3).model == "paper"


@pytest.mark.slow
def test_estimate_and_diagnose_take_a_path_or_a_loaded_recording(tmp_path):
    from kickflip.sensing.data import lab_paths

    csv_path, toml_path = lab_paths("flip-scuff")
    att = kickflip.estimate(kickflip.load_recording(csv_path, toml_path))
    att2 = kickflip.estimate(str(csv_path), "ekf-rts")  # the experiment beside it
    np.testing.assert_allclose(att.euler_deg, att2.euler_deg)
    assert att.euler_deg.shape == (len(att.time_s), 3)
    # the simulated scuff flip holds toe friction and air drag: with both as candidates, both are
    # named and the extended model reaches the noise floor
    d = kickflip.diagnose(csv_path, candidates=["toe_friction", "air_drag"])
    assert set(d.causes) == {"toe_friction", "air_drag"}
    assert d.extended_chi2 <= d.rule.floor_chi2


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda r: kickflip.lab_recording("flip-nope"), "unknown lab recording 'flip-nope'"),
        (lambda r: kickflip.load_recording(42), "must be a file path"),
        (lambda r: kickflip.load_recording("/nonexistent/flip.csv"), "no such recording file"),
        (lambda r: kickflip.simulate(model="rigidd"), "unknown model 'rigidd'"),
        (lambda r: kickflip.simulate(fs_hz=-5), "output rate"),
        (lambda r: kickflip.simulate(t_end_s=1e3), "end time"),
        (lambda r: kickflip.simulate(values={"force.scale": 1.0}), "unknown model parameter 'force.scale'"),
        (lambda r: kickflip.simulate(values={"rebound.decay_s": 9.0}), "rebound.decay_s must be within"),
        (lambda r: kickflip.simulate(experiment=3.5), "experiment must be"),
        (lambda r: kickflip.estimate(r, filter="magic"), "unknown filter 'magic'"),
        (lambda r: kickflip.estimate(object()), "recording must come from"),
        (lambda r: kickflip.fit(r, effects=["warp_drive"]), "unknown effect 'warp_drive'"),
        (lambda r: kickflip.fit(r, effects="gyroscopic_coupling"), "applies only to model"),
        (lambda r: kickflip.fit(r, starts=0), "starts must be"),
        (lambda r: kickflip.diagnose(r, baseline="cubic"), "unknown model 'cubic'"),
        (lambda r: kickflip.diagnose(r, workers=0), "workers must be"),
        (lambda r: kickflip.plan(vary="spin"), "unknown factor 'spin'"),
        (lambda r: kickflip.plan(objective="style"), "style"),
        (lambda r: kickflip.plan(robust="maybe"), "robust must be"),
        (lambda r: kickflip.plan(robust="evaluate", mc=10), "at least 100 flips"),
        (lambda r: kickflip.plan(solver="newton"), "unknown solver 'newton'"),
        (lambda r: kickflip.plan(starts=0), "starts must be"),
        (
            lambda r: kickflip.plan(calibration={"rebound.torque_Nm": -0.01}),
            "calibration must be a Calibration",
        ),
        (lambda r: kickflip.plan(target_time_s=0.01), "target time"),
        (lambda r: kickflip.plan(force_noise=-1.0), "force_rel"),
    ],
)
def test_wrong_arguments_are_one_clear_input_error(flip5n, call, message):
    with pytest.raises(kickflip.InputError) as info:
        call(flip5n)
    text = str(info.value)
    assert message in text and "\n" not in text


# ----------------------------------------------------------------------------- the examples


@pytest.mark.slow
def test_example_calibrate_then_plan_writes_no_file(tmp_path):
    """The acceptance script of the API, as a user runs it (a fresh process outside the
    repository): diagnose flip-5N, calibrate the board with the causes found, plan for it; no file
    appears in the working folder or the temporary folder, and the plan lands the kickflip."""
    r = _python([str(EXAMPLES / "calibrate_and_plan.py")], tmp_path, TMPDIR=str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "the base model misses table_contact, rebound, air_drag" in r.stdout
    plan_line = next(line for line in r.stdout.splitlines() if line.startswith("plan:"))
    roll = float(plan_line.split("roll ")[1].split(" deg")[0])
    assert abs(roll + 360.0) <= 2.0
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_example_sweep_writes_force_by_point_csv(tmp_path):
    out = tmp_path / "sweep.csv"
    r = _python([str(EXAMPLES / "sweep_force_point.py"), str(out)], tmp_path)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(out.open()))
    forces = sorted({float(row["force_N"]) for row in rows})
    points = sorted({float(row["point_y_mm"]) for row in rows})
    assert len(rows) == len(forces) * len(points) >= 9
    # each cell is the flick with that force and point through the same model as `simulate`
    row = rows[len(rows) // 2]
    exp = kickflip.paper_experiment()
    x, _, z = exp.flick.point_m
    flick = exp.with_flick(force_N=float(row["force_N"]), point_m=(x, float(row["point_y_mm"]) / 1e3, z))
    ref = kickflip.simulate(flick, t_end_s=exp.plan.target_time_s, fs_hz=1000.0)
    assert float(row["roll_at_target_deg"]) == pytest.approx(ref.roll_deg[-1], abs=1e-3)
    # more force at the same point rolls the board further (the roll is negative)
    at_point = {
        float(row["force_N"]): float(row["roll_at_target_deg"])
        for row in rows
        if row["point_y_mm"] == rows[0]["point_y_mm"]
    }
    rolls = [at_point[f] for f in forces]
    assert all(b < a for a, b in zip(rolls, rolls[1:], strict=False))


@pytest.mark.slow
def test_example_diagnose_folder_names_the_cause_and_reports_a_bad_file(tmp_path):
    from kickflip.sensing.data import lab_paths

    folder = tmp_path / "session"
    folder.mkdir()
    for path in lab_paths("flip-scuff"):
        (folder / path.name).write_bytes(path.read_bytes())
    (folder / "broken.csv").write_text("time_s,acc_x_g\n0,1\n")
    (folder / "broken.toml").write_bytes(lab_paths("flip-scuff")[1].read_bytes())
    r = _python([str(EXAMPLES / "diagnose_folder.py"), str(folder)], tmp_path)
    assert r.returncode == 0, r.stderr
    lines = {line.split("|")[1].strip(): line for line in r.stdout.splitlines() if line.startswith("| ")}
    assert "toe_friction" in lines["flip-scuff.csv"]
    assert "missing column" in lines["broken.csv"]


def test_find_tricks_reads_a_session_with_no_rest_and_finds_its_tricks():
    """A riding session (no rest at the start) loads through the API, and `find_tricks` gives
    the tricks the independent simulator's truth lists, in time order, with their kinds."""
    street = Path(__file__).parent / "data" / "street"
    truth = json.loads((street / "truth.json").read_text())["session-3"]["tricks"]
    rec = kickflip.load_recording(street / "session-3.csv")
    report = kickflip.find_tricks(rec)
    assert [t.kind for t in report.tricks] == [t["kind"] for t in truth]
    period = 1.0 / json.loads((street / "truth.json").read_text())["session-3"]["sample_rate_hz"]
    for found, true in zip(report.tricks, truth, strict=True):
        assert abs(found.landing_s - true["landing_s"]) <= 2.5 * period
    with pytest.raises(kickflip.InputError):
        kickflip.fit(rec, effects=["rebound"])  # a lab fit needs a rest window and one flick
