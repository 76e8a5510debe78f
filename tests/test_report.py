"""``kickflip report`` and the report.md writer.

A saved result must be drawn from its own numbers (not from defaults), its
kind told from its keys, and anything else refused with one line, exit 2.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.simulate import simulate
from kickflip.planner.cli import main
from kickflip.planner.commands.report import load_result, render, result_kind
from kickflip.planner.report import FigureRef, Report, Section, StageStatus, markdown_table, write_report

# a plan that is NOT the paper's default flick, so drawing the defaults instead would show
_FLICK = {
    "force_N": 6.2,
    "point_m": [0.080, 0.050, 0.0],
    "direction": [0.1, -0.05, -0.99373],
    "start_s": 0.029,
    "duration_s": 0.030,
}


def _plan_json(tmp_path: Path, **extra) -> Path:
    d = np.asarray(_FLICK["direction"])
    data = {
        **_FLICK,
        "direction": list(d / np.linalg.norm(d)),
        "target_time_s": 0.329,
        "roll_deg": -300.0,
        "pitch_deg": 10.0,
        "max_abs_pitch_deg": 20.0,
        "model": "rigid",
        "target_roll_deg": -360.0,
        **extra,
    }
    p = tmp_path / "plan.json"
    p.write_text(json.dumps(data))
    return p


def test_plan_figure_is_the_saved_flick_resimulated(tmp_path):
    path = _plan_json(tmp_path)
    kind, data = load_result(path)
    assert kind == "plan"
    fig = render(kind, data, str(path))
    roll_line = fig.axes[0].lines[0]
    exp = default_experiment().with_flick(
        force_N=_FLICK["force_N"],
        point_m=tuple(_FLICK["point_m"]),
        direction=tuple(data["direction"]),
        duration_s=_FLICK["duration_s"],
    )
    tr = simulate(exp, "rigid", t_end_s=0.329, fs_hz=2000.0)
    # same model and step: agreement to integration rounding; 0.01 deg is far below any plotting detail
    # and far below the ~10 deg a wrong force, point or direction would give
    assert roll_line.get_ydata()[-1] == pytest.approx(tr.euler_deg[-1, 0], abs=0.01)
    # the paper's two plans are drawn beside it (made from the experiment, not from the plan)
    labels = [line.get_label() for line in fig.axes[0].lines]
    assert any("7.1N" in lab for lab in labels) and any("69.5" in lab for lab in labels)


def test_kinds_told_by_keys():
    diag = {"causes": [], "candidates": [], "baseline_rms_dps": 1, "extended_rms_dps": 1, "gain": 0}
    fit = {"effects": [], "params": {}, "stderr": {}, "rms_dps": 1.0, "baseline_rms_dps": 2.0}
    assert result_kind(diag) == "diagnose"
    assert result_kind(fit) == "fit"
    assert result_kind({**_FLICK, "target_time_s": 0.3, "max_abs_pitch_deg": 3}) == "plan"


@pytest.mark.slow
def test_report_command_writes_the_figure_where_asked(tmp_path, capsys):
    path = _plan_json(tmp_path)
    out_dir = tmp_path / "figs"
    out_dir.mkdir()
    assert main(["report", str(path), "--out", str(out_dir)]) == 0
    png = out_dir / "plan.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in capsys.readouterr().out
    assert main(["report", str(path), "--out", str(tmp_path / "x.png")]) == 0
    assert (tmp_path / "x.png").is_file()


@pytest.mark.parametrize(
    "content, message",
    [
        ("not json at all", "not a JSON file"),
        ("[1, 2, 3]", "expected a JSON object"),
        ('{"hello": 1}', "not a fit, diagnose or plan result"),
        ('{"causes": [], "candidates": []}', "missing key(s) baseline_rms_dps"),
        (None, "no such result file"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "r.json"
    if content is not None:
        path.write_text(content)
    before = path.read_bytes() if content is not None else None
    assert main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("kickflip: error: ") and message in err
    assert "Traceback" not in err
    if before is not None:
        assert path.read_bytes() == before  # the input is never modified
    assert not (tmp_path / "r.png").exists()


def test_bad_out_is_one_line_exit_2(tmp_path, capsys):
    path = _plan_json(tmp_path)
    assert main(["report", str(path), "--out", str(tmp_path / "fig.txt")]) == 2
    assert main(["report", str(path), "--out", str(tmp_path / "nowhere") + "/"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(e.startswith("kickflip: error: ") for e in err)


def test_markdown_table_escapes_and_checks_rows():
    table = markdown_table(("a", "b"), [("x|y", 1.5)])
    assert table.splitlines() == ["| a | b |", "|---|---|", "| x\\|y | 1.5 |"]
    with pytest.raises(ValueError):
        markdown_table(("a", "b"), [(1,)])


def test_report_lists_stages_and_flags_an_incomplete_run(tmp_path):
    (tmp_path / "f.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    rep = Report(
        "demo",
        stages=(
            StageStatus("estimate", "ok", 1.0),
            StageStatus("fit", "not run", 0.0, "module x is missing"),
        ),
        sections=(Section("Estimate", ("text",), (), (FigureRef("f.png", "a figure"),)),),
    )
    text = write_report(tmp_path, rep).read_text()
    assert "**Incomplete run.**" in text and "fit (not run: module x is missing)" in text
    assert "![a figure](f.png)" in text
    assert "| fit | not run | 0.0 | module x is missing |" in text
    complete = Report("demo", stages=(StageStatus("estimate", "ok", 1.0),))
    assert "Incomplete" not in write_report(tmp_path, complete).read_text()


def test_report_refuses_missing_figures(tmp_path):
    rep = Report("demo", sections=(Section("S", figures=(FigureRef("absent.png", "x"),)),))
    with pytest.raises(FileNotFoundError):
        write_report(tmp_path, rep)
    assert not (tmp_path / "report.md").exists()
