"""``kickflip demo``: the orchestration on the embedded lab data.

The full demo (every recording, every candidate effect) takes minutes, so the
end-to-end test runs the real stages on one recording with two diagnosis
candidates and a small plan screen; what it checks does not depend on the
reduction: every stage runs, every figure the report links exists and is a
PNG, the saved results are what the other commands read, and the plan
reaches its target.
"""

from __future__ import annotations

import json
import re
import sys

import pytest

from kickflip.planner.calibration import load_calibration
from kickflip.planner.cli import main
from kickflip.planner.commands.demo import STAGES, run_demo
from kickflip.planner.commands.report import load_result

PNG = b"\x89PNG\r\n\x1a\n"


def _linked_figures(text: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)


@pytest.fixture(scope="module")
def reduced_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    # one candidate, the seed paper's table constraint (decisive on flip-5N: the base model's worst
    # misfit is the pitch rate in flight), keeps the diagnosis to two fits
    report, text, path = run_demo(
        out, ("flip-5N",), candidates=("table_contact",), plan_starts=64, plan_local=1
    )
    return out, report, text, path


@pytest.mark.slow
def test_every_stage_runs_and_the_report_links_real_figures(reduced_demo):
    out, report, text, path = reduced_demo
    assert [s.name for s in report.stages] == [name for name, _ in STAGES]
    assert all(s.status == "ok" for s in report.stages), report.stages
    md = path.read_text()
    figures = _linked_figures(md)
    want = {
        "simulate.png",
        "attitude-flip-5N.png",
        "diagnose-flip-5N.png",
        "fit-flip-5N.png",
        "plan.png",
        "filmstrip.png",
    }
    assert want <= set(figures)
    for name in figures:
        assert (out / name).read_bytes()[:8] == PNG
    assert "Incomplete" not in md
    assert "| flip-5N |" in text  # the summary has the recording's row


@pytest.mark.slow
def test_saved_results_are_what_the_other_commands_read(reduced_demo):
    out, _, _, _ = reduced_demo
    assert load_result(out / "diagnose-flip-5N.json")[0] == "diagnose"
    kind, fit = load_result(out / "fit-flip-5N.json")
    assert kind == "fit"
    diag = json.loads((out / "diagnose-flip-5N.json").read_text())
    assert fit["effects"] == diag["causes"]  # the board is calibrated with the causes diagnosed
    load_calibration(str(out / "fit-flip-5N.json"))  # the planner's --calibration accepts it
    kind, plan = load_result(out / "plan.json")
    assert kind == "plan"
    # the acceptance line for plans: the target roll within +-2 deg
    assert plan["roll_deg"] == pytest.approx(plan["target_roll_deg"], abs=2.0)


def test_a_missing_stage_module_is_named_not_skipped(tmp_path, monkeypatch, capsys):
    # None in sys.modules makes "import kickflip.planner.diagnosis" raise ModuleNotFoundError
    monkeypatch.setitem(sys.modules, "kickflip.planner.diagnosis", None)
    rc = main(["demo", "--out", str(tmp_path), "--recordings", "flip-5N"])
    assert rc == 1
    captured = capsys.readouterr()
    md = (tmp_path / "report.md").read_text()
    status = {m[0]: m[1] for m in re.findall(r"^\| ([^|]+?) \| (ok|partial|failed|not run) \|", md, re.M)}
    assert status["diagnose each recording"] == "not run"
    assert status["calibrate the board"] == "not run"  # it needs the causes
    assert status["plan the perfect flip"] == "not run"
    assert status["estimate attitude"] == "ok"
    assert status["draw the filmstrip"] == "partial"  # the measured flip only
    assert "module kickflip.planner.diagnosis is missing" in md
    assert "**Incomplete run.**" in md
    assert "diagnose each recording NOT RUN: module kickflip.planner.diagnosis is missing" in captured.err
    for name in _linked_figures(md):
        assert (tmp_path / name).is_file()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--recordings", "flip-nope"], "unknown lab recording 'flip-nope'"),
        (["--recordings", ","], "give at least one recording"),
    ],
)
def test_bad_arguments_are_one_line_exit_2(tmp_path, capsys, argv, message):
    assert main(["demo", "--out", str(tmp_path / "d"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("kickflip: error: ") and message in err
    assert not (tmp_path / "d").exists()  # refused before any work


def test_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["demo", "--out", str(f)]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_an_output_folder_that_cannot_be_made_is_bad_input(tmp_path, capsys):
    # a folder inside a regular file can never be created: exit 2 and one line, before any work
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["demo", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error: --out")


@pytest.mark.slow
def test_saved_fit_and_diagnosis_are_redrawn_from_their_numbers(reduced_demo):
    from kickflip.planner.commands.report import refit_saved, render

    out, _, _, _ = reduced_demo
    kind, fit = load_result(out / "fit-flip-5N.json")
    r, _, _ = refit_saved(fit, "fit", None, fit["effects"], fit["params"], fit["model"])
    # every saved parameter held at its value: only the shooting nodes are solved (IPOPT tolerance
    # ~1e-8), so the residual is the saved one to far better than 0.1 %
    assert r.rms_dps == pytest.approx(fit["rms_dps"], rel=1e-3)
    assert r.baseline_rms_dps == pytest.approx(fit["baseline_rms_dps"], rel=1e-3)
    kind, diag = load_result(out / "diagnose-flip-5N.json")
    fig = render(kind, diag, "diag")
    assert ", ".join(diag["causes"]) in fig._suptitle.get_text()


def test_the_raw_log_of_a_flip_is_recognised_as_the_same_samples():
    from dataclasses import replace

    from kickflip.planner.demo.pipeline import load_lab_flips, same_samples

    flips = {f.name: f for f in load_lab_flips(("flip-5N", "flip-5N-raw", "flip-2.2N"))}
    csv, raw = flips["flip-5N"], flips["flip-5N-raw"]
    assert same_samples(raw, csv)  # the CSV rounds the counts to 1e-4 deg/s: within half a count
    assert not same_samples(flips["flip-2.2N"], csv)
    # one gyro sample off by a whole count (1/16.4 deg/s) is a different recording
    gyro = raw.flip.samples.gyro_dps.copy()
    gyro[80, 1] += 1.0 / raw.flip.experiment.sensor.gyro_lsb_per_dps
    samples = replace(raw.flip.samples, gyro_dps=gyro)
    assert not same_samples(replace(raw, flip=replace(raw.flip, samples=samples)), csv)
