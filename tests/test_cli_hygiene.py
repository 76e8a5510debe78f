"""What the command line says about itself: version, usage, effect names, filters, stated
defaults, hints that tell something new, and the fit's work budget."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from kickflip.dynamics.effects import EFFECTS
from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import main
from kickflip.planner.fit.budget import MAX_FIT_WORK, MAX_WINDOW_STEPS, check_fit_work
from kickflip.planner.fit.problem import MAX_STARTS, more_starts_hint
from kickflip.sensing.data import lab_paths


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith("kickflip ")


def test_a_bare_kickflip_prints_the_usage_and_exits_2(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("usage: kickflip")
    assert err[1].startswith("kickflip: error: a command is required") and "fit" in err[1]


@pytest.mark.parametrize("command", ["fit", "simulate", "plan", "sweep"])
def test_effect_names_are_in_the_help(capsys, command):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    out = capsys.readouterr().out
    for name in EFFECTS:
        assert f"  {name} " in out


def test_the_filters_are_documented_with_the_tilt_warning(capsys):
    with pytest.raises(SystemExit):
        main(["estimate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "gyro: gyro integration only" in out and "meaningless in flight" in out


def test_tilt_warns_on_stderr(tmp_path, capsys):
    csv, toml = lab_paths("flip-5N")
    assert (
        main(
            ["estimate", str(csv), "--meta", str(toml), "--filter", "tilt", "--out", str(tmp_path / "a.csv")]
        )
        == 0
    )
    assert "meaningless" in capsys.readouterr().err


def test_the_defaults_that_fill_the_flick_are_stated(tmp_path, capsys):
    meta = tmp_path / "flip.toml"
    meta.write_text('[board]\npreset = "paper"\n\n[flick]\npoint_m = [0.0895, 0.0425, 0.0]\n')
    assert main(["simulate", "--meta", str(meta), "--out", str(tmp_path / "t.csv")]) == 0
    err = capsys.readouterr().err
    assert (
        "[flick] has no force_N, start_s, duration_s: using the seed paper's 5 N from 0.029 s for 25 ms"
        in err
    )
    assert "[board] from preset 'paper'" in err
    meta.write_text(
        "[board]\nlength_m = 0.3\nwidth_m = 0.12\nmass_kg = 0.3\n\n"
        "[flick]\nforce_N = 4.0\nstart_s = 0.03\nduration_s = 0.03\n"
    )
    assert main(["simulate", "--meta", str(meta), "--out", str(tmp_path / "t.csv")]) == 0
    assert "using" not in capsys.readouterr().err


def test_a_recording_with_a_force_column_states_no_flick_default(tmp_path, capsys):
    csv, toml = lab_paths("flip-5N")
    shutil.copy(csv, tmp_path / "f.csv")
    shutil.copy(toml, tmp_path / "f.toml")
    assert (
        main(["estimate", str(tmp_path / "f.csv"), "--filter", "gyro", "--out", str(tmp_path / "a.csv")]) == 0
    )
    assert "seed paper's" not in capsys.readouterr().err
    # without the force column, the flick's size is the [flick] default: said once
    lines = (tmp_path / "f.csv").read_text().splitlines()
    (tmp_path / "f.csv").write_text("\n".join(",".join(ln.split(",")[:7]) for ln in lines) + "\n")
    assert (
        main(["estimate", str(tmp_path / "f.csv"), "--filter", "gyro", "--out", str(tmp_path / "a.csv")]) == 0
    )
    assert "[flick] has no force_N: using the seed paper's 5 N" in capsys.readouterr().err


def test_a_hint_never_repeats_what_was_done():
    assert more_starts_hint(1) == "--starts 5, "
    assert more_starts_hint(5) == "--starts 20, "
    assert more_starts_hint(20) == f"--starts {MAX_STARTS}, "
    assert more_starts_hint(MAX_STARTS) == ""


@pytest.mark.slow
def test_the_unreached_plan_hint_names_only_new_things(capsys):
    assert main(["plan", "--vary", "force", "--target-roll", "-3600", "--starts", "64", "--local", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--vary force,point,direction,duration" in err and "--starts 256 (this run screened 64)" in err


def test_the_fit_budget_refuses_with_the_numbers():
    check_fit_work("lab", 96, 4, 50)  # a lab flip with the most starts
    with pytest.raises(InputError, match="cut the recording"):
        check_fit_work("long", MAX_WINDOW_STEPS // 4 + 1, 4)
    with pytest.raises(InputError, match="at most --starts 10"):
        check_fit_work("window", MAX_FIT_WORK // 40, 4, 20)
    with pytest.raises(InputError, match="time column's unit"):
        check_fit_work("slow", 96, 4000)


def test_fit_on_the_millisecond_recording_answers_at_once(tmp_path, capsys):
    csv, toml = lab_paths("flip-5N")
    lines = Path(csv).read_text().splitlines()
    rows = [lines[0]] + [
        ",".join([f"{float(ln.split(',')[0]) * 1000:g}", *ln.split(",")[1:]]) for ln in lines[1:]
    ]
    (tmp_path / "ms.csv").write_text("\n".join(rows) + "\n")
    shutil.copy(toml, tmp_path / "ms.toml")
    assert main(["fit", str(tmp_path / "ms.csv"), "--json", str(tmp_path / "f.json")]) == 2
    assert "milliseconds? divide by 1000" in capsys.readouterr().err
    assert not (tmp_path / "f.json").exists()
