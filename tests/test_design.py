"""``kickflip design``: the designed flick separates a confounded pair (in units of the noise, from
the model) more than the recording's own flick, within the [plan] bounds; the command's contract."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kickflip.planner.cli import main
from kickflip.sensing.recording import recording_csv_text
from kickflip.testing.hidden_effects import draw_case

TOML = """[board]
length_m = 0.30372
width_m = 0.12
mass_kg = 0.3

[flick]
point_m = [{x}, {y}, 0.0]
direction = [0.0, 0.0, -1.0]
"""


def _ends_after_flick(case, after_s: float):
    """The recording cut ``after_s`` after the flick (the logger stopped: a short flight)."""
    rec, f = case.recording, case.flick
    k = int(np.searchsorted(rec.time_s, f.start_s + f.duration_s + after_s))
    cut = {n: getattr(rec, n)[:k] for n in ("time_s", "acc_g", "gyro_dps", "gyro_saturated", "acc_saturated")}
    return replace(rec, **cut, force_N=None if rec.force_N is None else rec.force_N[:k])


PAIR = ("toe_friction", "gyro_misalignment")


@pytest.fixture(scope="module")
def friction_case():
    """Toe friction hidden in a recording cut 30 ms after the flick, where a gyro misalignment
    reproduces it (the diagnosis reports the pair not identifiable: test_diagnose_hidden), and the
    fit session of that recording."""
    from kickflip.planner.fit import FitSession

    case = draw_case(31, ("toe_friction",), size_x_noise=(3.0, 5.0))
    rec = _ends_after_flick(case, 0.03)
    return case, FitSession(rec, case.experiment, "rigid", ipopt={"max_iter": 60})


@pytest.fixture(scope="module")
def friction_design(friction_case):
    """The design's screen alone (random flicks, best by the refitted separation) moving the flick
    point only: the separation model without the NLP (fast)."""
    from kickflip.planner.design import design_pair

    case, session = friction_case
    return case, design_pair(
        session, case.experiment, PAIR, vary=("point",), starts=12, local=0, seed=3, compiled=False
    )


@pytest.mark.study
def test_designed_flick_separates_the_pair_more_than_the_recorded_flick(friction_design) -> None:
    case, d = friction_design
    cur, des = d.current_separation, d.designed_separation
    # the recording's own flick hardly tells them apart once both are refitted to each other; the
    # designed one must, well beyond the diagnosis's margin (10) and by far more than the own flick
    assert cur.chi2 < 0.1 * des.fixed
    assert des.chi2 > 25 and des.chi2 > 5 * cur.chi2
    # refitting can only bring the two predictions closer than with the parameters held
    assert all(r <= des.fixed * (1 + 1e-6) + 1e-9 for r in des.refit)
    # within the bounds: the point in the [plan] box, the rest of the flick as recorded
    pb = case.experiment.plan
    assert pb.x_range_m[0] - 1e-9 <= d.designed.point_m[0] <= pb.x_range_m[1] + 1e-9
    assert pb.y_range_m[0] - 1e-9 <= d.designed.point_m[1] <= pb.y_range_m[1] + 1e-9
    assert d.designed.force_N == pytest.approx(d.current.force_N)
    assert d.designed.duration_s == pytest.approx(d.current.duration_s)
    assert d.designed.direction == pytest.approx(d.current.direction)
    # the predicted rates stay readable by the gyro
    assert des.peak_rate_dps <= 0.9 * case.experiment.sensor.gyro_range_dps * (1 + 1e-3)


@pytest.mark.study
def test_the_nlp_improves_on_its_screened_start(friction_case, friction_design) -> None:
    from kickflip.planner.design import design_pair

    case, session = friction_case
    screened = friction_design[1]
    d = design_pair(
        session, case.experiment, PAIR, vary=("point",), starts=12, local=1, seed=3, compiled=False
    )
    assert d.solver_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    # the same screen: the local solve starts from its best flick and may only climb (linearised)
    assert min(d.designed_separation.linearised) >= min(screened.designed_separation.linearised) * (1 - 1e-6)
    assert d.designed_separation.chi2 > 25
    pb = case.experiment.plan
    assert pb.x_range_m[0] - 1e-9 <= d.designed.point_m[0] <= pb.x_range_m[1] + 1e-9
    assert pb.y_range_m[0] - 1e-9 <= d.designed.point_m[1] <= pb.y_range_m[1] + 1e-9


@pytest.mark.slow
def test_design_json_keys(friction_design, tmp_path) -> None:
    from kickflip.planner.design.report import DesignReport

    _, d = friction_design

    class _Diag:
        def to_json(self):
            return {"causes": []}

    js = json.loads(json.dumps(DesignReport("<rec>", "rigid", (), 0.2, (d,), _Diag()).to_json()))
    p = js["pairs"][0]
    assert set(p["effects"]) == {"toe_friction", "gyro_misalignment"}
    for key in ("force_N", "point_m", "direction", "duration_s"):
        assert key in p["designed"] and key in p["current"]
    assert p["separation"]["chi2"] == pytest.approx(d.designed_separation.chi2)
    assert p["separation"]["sigma"] == pytest.approx(math.sqrt(d.designed_separation.chi2))
    assert p["current_separation"]["chi2"] < p["separation"]["chi2"]
    assert "separation_meaning" in js and js["diagnosis"] == {"causes": []}


@pytest.fixture(scope="module")
def null_files(tmp_path_factory) -> tuple[Path, Path]:
    case = draw_case(5, ())  # a null recording: nothing confounded
    d = tmp_path_factory.mktemp("design")
    rec = d / "null.csv"
    rec.write_text(recording_csv_text(case.recording))
    meta = d / "null.toml"
    meta.write_text(TOML.format(x=case.flick.point_m[0], y=case.flick.point_m[1]))
    return rec, meta


@pytest.mark.study
def test_a_recording_without_a_confounded_pair_says_so(null_files, tmp_path, capsys) -> None:
    rec, meta = null_files
    out, fig = tmp_path / "design.json", tmp_path / "design.png"
    assert main(["design", str(rec), "--meta", str(meta), "--json", str(out), "--plot", str(fig)]) == 0
    js = json.loads(out.read_text())
    assert js["pairs"] == [] and "no confounded pair" in js["message"]
    assert fig.stat().st_size > 1000
    assert "no confounded pair" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, text",
    [
        (["--vary", "speed"], "unknown factor"),
        (["--vary", "point,scoop"], "not part of the flick"),
        (["--starts", "0"], "--starts 0"),
        (["--plot", "fig.txt"], "unknown figure format"),
        (["--workers", "0"], "--workers 0"),
    ],
)
def test_bad_input_is_one_line_exit_2(null_files, tmp_path, capsys, args, text) -> None:
    rec, meta = null_files
    args = [a if a != "fig.txt" else str(tmp_path / a) for a in args]
    assert main(["design", str(rec), "--meta", str(meta), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error:") and text in err[0]


def test_missing_recording_is_exit_2(tmp_path, capsys) -> None:
    assert main(["design", str(tmp_path / "none.csv")]) == 2
    assert "no such recording file" in capsys.readouterr().err
