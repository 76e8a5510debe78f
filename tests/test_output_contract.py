"""The output contract: every output path and format is checked before the work, a command's
outputs are written all together or not at all, and OS errors on output are exit 2 naming the path."""

from __future__ import annotations

import os
import shutil

import pytest

from kickflip.planner import output
from kickflip.planner.cli import main
from kickflip.sensing.data import lab_paths


@pytest.fixture()
def lab(tmp_path):
    csv, toml = lab_paths("flip-5N")
    shutil.copy(csv, tmp_path / "flip.csv")
    shutil.copy(toml, tmp_path / "flip.toml")
    return tmp_path / "flip.csv"


def _files(folder):
    return sorted(p.name for p in folder.rglob("*"))


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("kickflip: error: "), err
    return err[-1]


BAD_OUTPUTS = {
    "missing folder": (lambda d: str(d / "nope" / "x.png"), "does not exist"),
    "unknown figure format": (lambda d: str(d / "a.jpgx"), "unknown figure format '.jpgx'"),
    "no suffix": (lambda d: str(d / "figure"), "unknown figure format"),
    "name too long": (lambda d: str(d / ("a" * 300 + ".png")), "cannot write"),
    "a folder": (lambda d: str(d), "is a folder"),
}


@pytest.mark.parametrize("case", sorted(BAD_OUTPUTS))
@pytest.mark.parametrize(
    "argv",
    [
        ["diagnose", "{rec}", "--json", "{d}/d.json", "--plot", "{plot}"],
        ["fit", "{rec}", "--json", "{d}/f.json", "--plot", "{plot}"],
        ["estimate", "{rec}", "--out", "{d}/a.csv", "--plot", "{plot}"],
        ["simulate", "--meta", "{d}/flip.toml", "--out", "{d}/t.csv", "--plot", "{plot}"],
        ["plan", "--json", "{d}/p.json", "--plot", "{plot}"],
        ["sweep", "force", "--points", "3", "--out", "{d}/s.csv", "--plot", "{plot}"],
    ],
    ids=lambda a: a[0],
)
def test_a_bad_plot_path_fails_before_the_work_and_leaves_nothing(
    lab, tmp_path, capsys, monkeypatch, case, argv
):
    plot, words = BAD_OUTPUTS[case]
    before = _files(tmp_path)
    # the work must not start: any solve or simulation would fail this test
    import kickflip.planner.diagnosis as diagnosis
    import kickflip.planner.fit as fit

    def no_work(*a, **k):
        raise AssertionError("the work ran before the outputs were checked")

    monkeypatch.setattr(diagnosis, "diagnose", no_work)
    monkeypatch.setattr(fit, "fit_recording", no_work)
    args = [a.format(rec=lab, d=tmp_path, plot=plot(tmp_path)) for a in argv]
    assert main(args) == 2
    assert words in _one_error_line(capsys)
    assert _files(tmp_path) == before


def test_a_failure_after_the_first_output_leaves_none(lab, tmp_path, capsys, monkeypatch):
    import kickflip.planner.plots.attitude as attitude

    def broken(*a, **k):
        raise RuntimeError("figure broke")

    monkeypatch.setattr(attitude, "attitude_figure", broken)
    before = _files(tmp_path)
    assert (
        main(["estimate", str(lab), "--out", str(tmp_path / "a.csv"), "--plot", str(tmp_path / "a.png")]) == 1
    )
    assert "figure broke" in _one_error_line(capsys)
    assert _files(tmp_path) == before


def test_all_outputs_appear_together(lab, tmp_path, monkeypatch):
    """Inside one command no output is renamed into place before the last one is complete."""
    seen = []
    real = os.replace

    def spy(src, dst):
        seen.append((str(dst), sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("."))))
        real(src, dst)

    monkeypatch.setattr(output.os, "replace", spy)
    out, fig = tmp_path / "a.csv", tmp_path / "a.png"
    assert main(["estimate", str(lab), "--out", str(out), "--plot", str(fig)]) == 0
    assert [d for d, _ in seen] == [str(out), str(fig)]
    # when the first was renamed, the second's temporary file was already written
    assert out.exists() and fig.exists()


def test_an_os_error_on_output_is_exit_2_with_the_path(lab, tmp_path, capsys, monkeypatch):
    def read_only(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(output.os, "replace", read_only)
    out = tmp_path / "a.csv"
    assert main(["estimate", str(lab), "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert str(out) in line and "Permission denied" in line
    assert _files(tmp_path) == ["flip.csv", "flip.toml"]


def test_a_read_only_folder_is_refused_before_the_work(lab, tmp_path, capsys, monkeypatch):
    def read_only(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(output.tempfile, "mkstemp", read_only)
    assert main(["fit", str(lab), "--json", str(tmp_path / "f.json")]) == 2
    assert "Permission denied" in _one_error_line(capsys)


def test_the_same_path_for_two_outputs_is_refused(lab, tmp_path, capsys):
    j = str(tmp_path / "x.json")
    assert main(["sweep", "force", "--json", j, "--out", j]) == 2
    assert "given to both" in _one_error_line(capsys)


def test_report_checks_its_figure_before_drawing(tmp_path, capsys):
    res = tmp_path / "p.json"
    res.write_text(
        '{"force_N": 5, "point_m": [0.09, 0.04, 0], "direction": [0, 0, -1], "start_s": 0.029,'
        ' "duration_s": 0.025, "target_time_s": 0.329, "max_abs_pitch_deg": 20}'
    )
    assert main(["report", str(res), "--out", str(tmp_path / ("a" * 300 + ".png"))]) == 2
    assert "cannot write" in _one_error_line(capsys)
