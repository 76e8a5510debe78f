"""The ``kickflip diagnose`` command: its JSON contract (spec section 6), figure and bad input."""

from __future__ import annotations

import json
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


@pytest.fixture(scope="module")
def null_files(tmp_path_factory) -> tuple[Path, Path]:
    case = draw_case(5, ())  # a null recording: the base model fits to within the noise
    d = tmp_path_factory.mktemp("diag")
    rec = d / "null.csv"
    rec.write_text(recording_csv_text(case.recording))
    meta = d / "null.toml"
    meta.write_text(TOML.format(x=case.flick.point_m[0], y=case.flick.point_m[1]))
    return rec, meta


@pytest.mark.slow
def test_json_contract_and_figure_on_a_null_recording(null_files, tmp_path, capsys) -> None:
    rec, meta = null_files
    before = rec.read_bytes()
    out, fig = tmp_path / "diag.json", tmp_path / "diag.png"
    assert main(["diagnose", str(rec), "--meta", str(meta), "--json", str(out), "--plot", str(fig)]) == 0
    d = json.loads(out.read_text())
    for key in ("baseline_rms_dps", "causes", "extended_rms_dps", "gain", "noise_dps", "candidates"):
        assert key in d
    assert d["causes"] == []  # no effect hidden: claiming one would be a failure
    assert d["not_identifiable"] == []
    assert d["extended_rms_dps"] == d["baseline_rms_dps"] and d["gain"] == 0.0
    # the noise at rest is the recorder's (drawn) gyro noise, measured from the rest window
    assert 0.05 < d["noise_dps"] < 0.5
    assert {c["effect"] for c in d["candidates"]} >= {"rebound", "toe_friction", "force_lag"}
    assert fig.stat().st_size > 10_000
    assert rec.read_bytes() == before  # inputs are never modified
    err = capsys.readouterr().err
    assert "diagnose:" in err and "causes: none" in err


@pytest.mark.parametrize(
    "args, text",
    [
        (["diagnose", "/nonexistent.csv"], "no such recording"),
        (["diagnose", "{rec}", "--meta", "/nonexistent.toml"], "no such experiment"),
        (["diagnose", "{rec}", "--meta", "{meta}", "--baseline", "newton"], "invalid choice"),
        (["diagnose", "{bad}", "--meta", "{meta}"], "bad.csv"),
    ],
)
def test_bad_input_is_one_line_exit_2(null_files, tmp_path, capsys, args, text) -> None:
    rec, meta = null_files
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,acc_x_g\n0,1\n")
    argv = [a.format(rec=rec, meta=meta, bad=bad) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error:") and text in err[0]
    assert "Traceback" not in err[0]


def test_recording_csv_round_trip_keeps_the_flick(null_files) -> None:
    from kickflip.sensing.recording import load_recording

    rec = load_recording(null_files[0])
    assert rec.force_N is not None and np.nanmax(rec.force_N) > 1.0
