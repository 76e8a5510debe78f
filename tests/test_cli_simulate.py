"""The command-line contract of `kickflip simulate` (spec section 6).

Bad input or usage: exit 2, exactly one stderr line ``kickflip: error: ...``, no traceback, no
output written.  Outputs are written to a temporary file and renamed (a failed run leaves an
existing output as it was, and no temporary files); inputs are never modified; the CSV has
exactly the columns of the spec.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import main
from kickflip.planner.output import atomic_write

COLUMNS = ["time_s", "roll_deg", "pitch_deg", "yaw_deg", "rate_x_dps", "rate_y_dps", "rate_z_dps"]
GOOD = """[board]
length_m = 0.30372
width_m = 0.120
mass_kg = 0.300

[flick]
point_m = [0.0895, 0.0425, 0.0]
direction = [0.0, 0.0, -1.0]
force_N = 5.0
start_s = 0.029
duration_s = 0.025
"""


@pytest.fixture
def meta(tmp_path: Path) -> Path:
    p = tmp_path / "exp.toml"
    p.write_text(GOOD, encoding="utf-8")
    return p


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir()) if p.is_file()}


def _assert_one_line_error(capsys, rc: int, expect_rc: int = 2) -> str:
    out, err = capsys.readouterr()
    assert rc == expect_rc
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    assert lines[0].startswith("kickflip: error: "), err
    assert "Traceback" not in err and out == ""
    return lines[0]


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


# ----------------------------------------------------------------------------- success


def test_writes_exact_columns_without_touching_the_input(tmp_path, meta, capsys):
    before = _snapshot(tmp_path)
    out = tmp_path / "traj.csv"
    assert main(["simulate", "--meta", str(meta), "--out", str(out), "--fs", "200", "--t-end", "0.3"]) == 0
    header, data = _read_csv(out)
    assert header == COLUMNS
    assert data.shape[1] == len(COLUMNS) and np.all(np.isfinite(data))
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.3) and np.all(np.diff(t) > 0)
    assert np.allclose(np.diff(t), 1 / 200.0, atol=2e-6)
    assert data[-1, 1] < -100  # it flipped: roll well negative (a kickflip rolls to -360 deg)
    # the input is byte-for-byte and time-stamp unchanged; nothing but the output appeared
    after = _snapshot(tmp_path)
    assert after.pop("traj.csv")
    assert after == before
    assert capsys.readouterr().err == ""


def test_existing_output_is_replaced_whole(tmp_path, meta):
    out = tmp_path / "traj.csv"
    out.write_text("old contents\n")
    assert main(["simulate", "--meta", str(meta), "--out", str(out), "--model", "paper"]) == 0
    header, data = _read_csv(out)
    assert header == COLUMNS and len(data) > 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp.toml", "traj.csv"]


def test_plot_with_both_models(tmp_path, meta):
    out, fig = tmp_path / "traj.csv", tmp_path / "fig.png"
    args = ["simulate", "--meta", str(meta), "--out", str(out), "--plot", str(fig), "--compare"]
    assert main(args) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 10_000


def test_effects_and_params_change_the_result(tmp_path, meta):
    base, reb = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", "--meta", str(meta), "--out", str(base)]) == 0
    args = ["simulate", "--meta", str(meta), "--out", str(reb), "--effects", "rebound"]
    assert main([*args, "--param", "rebound.torque_Nm=-0.02"]) == 0
    _, a = _read_csv(base)
    _, b = _read_csv(reb)
    # a negative rebound torque after the flick speeds the (negative) roll up
    assert b[-1, 4] < a[-1, 4] - 10


# ----------------------------------------------------------------------------- bad input


BAD_ARGS = {
    "missing-meta-flag": ["simulate", "--out", "{out}"],
    "missing-out-flag": ["simulate", "--meta", "{meta}"],
    "no-such-meta": ["simulate", "--meta", "{dir}/absent.toml", "--out", "{out}"],
    "meta-is-folder": ["simulate", "--meta", "{dir}", "--out", "{out}"],
    "unknown-model": ["simulate", "--meta", "{meta}", "--model", "quaternion", "--out", "{out}"],
    "fs-negative": ["simulate", "--meta", "{meta}", "--fs", "-5", "--out", "{out}"],
    "fs-not-number": ["simulate", "--meta", "{meta}", "--fs", "fast", "--out", "{out}"],
    "fs-too-high": ["simulate", "--meta", "{meta}", "--fs", "1e7", "--out", "{out}"],
    "t-end-zero": ["simulate", "--meta", "{meta}", "--t-end", "0", "--out", "{out}"],
    "t-end-huge": ["simulate", "--meta", "{meta}", "--t-end", "1e6", "--out", "{out}"],
    "unknown-effect": ["simulate", "--meta", "{meta}", "--effects", "wind", "--out", "{out}"],
    "effect-of-other-model": [
        "simulate",
        "--meta",
        "{meta}",
        "--effects",
        "gyroscopic_coupling",
        "--out",
        "{out}",
    ],
    "param-no-equals": ["simulate", "--meta", "{meta}", "--param", "rebound", "--out", "{out}"],
    "param-unknown": ["simulate", "--meta", "{meta}", "--param", "spin=3", "--out", "{out}"],
    "param-not-number": ["simulate", "--meta", "{meta}", "--param", "rebound.decay_s=long", "--out", "{out}"],
    "param-nan": ["simulate", "--meta", "{meta}", "--param", "rebound.decay_s=nan", "--out", "{out}"],
    "param-out-of-bounds": ["simulate", "--meta", "{meta}", "--param", "mass_kg=0", "--out", "{out}"],
    "out-folder-missing": ["simulate", "--meta", "{meta}", "--out", "{dir}/nowhere/traj.csv"],
    "out-is-folder": ["simulate", "--meta", "{meta}", "--out", "{dir}"],
    "out-is-the-input": ["simulate", "--meta", "{meta}", "--out", "{meta}"],
    "plot-folder-missing": ["simulate", "--meta", "{meta}", "--out", "{out}", "--plot", "{dir}/no/f.png"],
    "unknown-command": ["simulat", "--meta", "{meta}"],
    "unknown-flag": ["simulate", "--meta", "{meta}", "--out", "{out}", "--speed", "3"],
}


@pytest.mark.parametrize("name", BAD_ARGS)
def test_bad_usage_is_one_line_exit_2_and_writes_nothing(tmp_path, meta, capsys, name):
    out = tmp_path / "traj.csv"
    out.write_text("previous result\n")
    before = _snapshot(tmp_path)
    argv = [a.format(meta=meta, out=out, dir=tmp_path) for a in BAD_ARGS[name]]
    _assert_one_line_error(capsys, main(argv))
    # the previous output and the input are untouched, and no temporary file is left behind
    assert _snapshot(tmp_path) == before


BAD_FILES = {
    "point-off-deck": GOOD.replace("[0.0895, 0.0425, 0.0]", "[0.0895, 0.09, 0.0]"),
    "zero-direction": GOOD.replace("[0.0, 0.0, -1.0]", "[0.0, 0.0, 0.0]"),
    "negative-mass": GOOD.replace("mass_kg = 0.300", "mass_kg = -0.3"),
    "missing-width": GOOD.replace("width_m = 0.120\n", ""),
    "wrong-type": GOOD.replace("force_N = 5.0", 'force_N = "five"'),
    "bad-plan-range": GOOD + "\n[plan]\nx_range_m = [0.13, 0.06]\n",
    "not-toml": "this is not toml = = =\n",
}


@pytest.mark.parametrize("name", BAD_FILES)
def test_bad_experiment_file_is_one_line_exit_2(tmp_path, capsys, name):
    meta = tmp_path / "bad.toml"
    meta.write_text(BAD_FILES[name], encoding="utf-8")
    out = tmp_path / "traj.csv"
    line = _assert_one_line_error(capsys, main(["simulate", "--meta", str(meta), "--out", str(out)]))
    assert "bad.toml" in line  # says which file
    assert not out.exists()
    assert meta.read_text(encoding="utf-8") == BAD_FILES[name]


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    """The atomic writer under a failure half-way through writing (disk full, interrupt...)."""
    target = tmp_path / "result.csv"
    target.write_text("complete old result\n")

    def half(p: Path) -> None:
        p.write_text("half a ")
        raise OSError("disk full")

    with pytest.raises(InputError, match="result.csv: cannot write \\(disk full\\)"):
        atomic_write(target, half)
    assert target.read_text() == "complete old result\n"
    assert [p.name for p in tmp_path.iterdir()] == ["result.csv"]


def test_real_console_process_exit_codes(tmp_path, meta):
    """The installed ``kickflip`` console script (a separate process, as a user runs it, from a folder
    outside the repository): 0 and 2, no traceback."""
    script = shutil.which("kickflip", path=str(Path(sys.executable).parent))
    assert script is not None, f"no kickflip console script beside {sys.executable}: is kickflip installed?"
    env = dict(os.environ, KICKFLIP_DEBUG="0")
    out = tmp_path / "traj.csv"
    work = tmp_path / "elsewhere"
    work.mkdir()
    cmd = [script, "simulate", "--meta", str(meta)]

    def run(*extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([*cmd, *extra], capture_output=True, text=True, env=env, cwd=work, timeout=120)

    ok = run("--out", str(out))
    assert ok.returncode == 0, ok.stderr
    assert _read_csv(out)[0] == COLUMNS
    bad = run("--out", str(out), "--fs", "-1")
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and bad.stderr.startswith("kickflip: error: ")
    assert "Traceback" not in bad.stderr
