"""`find_tricks` and `kickflip tricks` on three street sessions simulated by an independent
simulator (tests/data/street: copied from the developers' shared data, with their truth)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kickflip.dynamics.experiment import load_experiment
from kickflip.planner.cli import main
from kickflip.sensing.recording import load_recording
from kickflip.sensing.sessions import find_tricks
from kickflip.sensing.sessions.mounting import axes_matrix

DATA = Path(__file__).parent / "data" / "street"
TRUTH = json.loads((DATA / "truth.json").read_text())
SESSIONS = sorted(TRUTH)
HEADER = "time_s,acc_x_g,acc_y_g,acc_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps"


def _report(name: str, csv: Path | None = None, toml: Path | None = None):
    exp = load_experiment(toml or DATA / f"{name}.toml")
    rec = load_recording(csv or DATA / f"{name}.csv", exp.sensor, rest=False)
    return find_tricks(rec, exp)


def _matched(name: str, report) -> list[tuple[dict, object]]:
    truth = TRUTH[name]["tricks"]
    assert len(report.tricks) == len(truth), (report.kinds, [t["kind"] for t in truth])
    return list(zip(truth, report.tricks, strict=True))


@pytest.mark.parametrize("name", SESSIONS)
def test_every_trick_found_once_with_its_kind(name: str) -> None:
    report = _report(name)
    for truth, trick in _matched(name, report):
        assert trick.kind == truth["kind"]
        assert trick.landed


@pytest.mark.parametrize("name", SESSIONS)
def test_event_times_within_the_sampling(name: str) -> None:
    """Pop, takeoff and landing within the sample spacing (held repeats widen it), airtime too."""
    period = 1.0 / TRUTH[name]["sample_rate_hz"]
    held = TRUTH[name]["held_repeats"] > 0
    report = _report(name)
    for truth, trick in _matched(name, report):
        assert abs(trick.pop_s - truth["pop_s"]) <= (2.0 if held else 1.0) * period
        assert abs(trick.takeoff_s - truth["takeoff_s"]) <= (2.0 if held else 1.0) * period
        assert abs(trick.landing_s - truth["landing_s"]) <= (2.5 if held else 1.0) * period
        assert abs(trick.airtime_s - truth["airtime_s"]) <= (2.5 if held else 1.0) * period
        assert trick.pop_s < trick.takeoff_s < trick.free_fall_s < trick.landing_s


@pytest.mark.parametrize("name", SESSIONS)
def test_roll_and_heading(name: str) -> None:
    """Body-x integral from pop to landing and the nose's heading change: the riding bias (a few
    deg/s over half a second) and the landing time bound the error; the double flips' gyro sits at
    full scale for most of the flight (rebuilt: the warning says so)."""
    report = _report(name)
    for truth, trick in _matched(name, report):
        if trick.kind.startswith("double"):
            assert trick.saturated_samples > 10 and any("full scale" in w for w in trick.warnings)
        assert abs(trick.roll_deg - truth["roll_deg"]) < 10.0
        assert abs(trick.yaw_deg - truth["yaw_deg"]) < 10.0


def test_mounting_bias_and_position() -> None:
    # session-3 stands still first: bias from there, tilt from gravity there
    r3 = _report("session-3")
    assert r3.gyro_bias["from"] == "still"
    assert r3.sensor_position_from == "given"
    # the truth's tilt is about the sensor axes; the report's about the board's (axes x, -y, -z)
    roll, pitch = r3.mounting["tilt_deg"]
    true_roll, true_pitch, _ = TRUTH["session-3"]["tilt_deg"]
    assert abs(roll - true_roll) < 0.5 and abs(pitch + true_pitch) < 0.5
    assert abs(r3.held_fraction - TRUTH["session-3"]["held_repeats"]) < 0.03
    for name in ("session-1", "session-2"):  # riding from the first sample: bias from riding, said
        r = _report(name)
        assert r.gyro_bias["from"] == "riding"
        assert any("no still stretch" in w for w in r.warnings)
        assert r.sensor_position_from.startswith("estimated")
        assert np.all(np.abs(np.subtract(r.sensor_position_m, TRUTH[name]["sensor_position_m"])) < 0.02)


def _rewrite(
    tmp_path: Path, name: str, transform, axes: list[str], stance: str = "regular"
) -> tuple[Path, Path]:
    """The session with its sensor columns transformed ((N, 3) -> (N, 3) for acc and gyro) and
    an experiment file naming the new axes."""
    d = np.genfromtxt(DATA / f"{name}.csv", delimiter=",", skip_header=1)
    acc, gyro = transform(d[:, 1:4], d[:, 4:7])
    out = np.column_stack([d[:, 0], acc, gyro])
    csv = tmp_path / f"{name}.csv"
    np.savetxt(
        csv, out, delimiter=",", header=HEADER, comments="", fmt=["%.4f"] + ["%.5f"] * 3 + ["%.4f"] * 3
    )
    text = (DATA / f"{name}.toml").read_text()
    old = text.split("axes = ")[1].split("\n")[0]
    text = text.replace(old, json.dumps(axes)).replace('"regular"', f'"{stance}"')
    toml = tmp_path / f"{name}.toml"
    toml.write_text(text)
    return csv, toml


def test_another_mounting_gives_the_same_tricks(tmp_path) -> None:
    """The same board motion logged by a sensor mounted another way (a different signed axis
    permutation, stated in [sensor] axes) gives the same tricks."""
    name = "session-2"
    old = axes_matrix(tuple(load_experiment(DATA / f"{name}.toml").sensor.axes))
    new_axes = ["-y", "z", "-x"]
    new = axes_matrix(tuple(a.lstrip("+") for a in new_axes))
    to_new = new.T @ old  # old sensor -> board -> new sensor

    def transform(acc, gyro):
        return acc @ to_new.T, gyro @ to_new.T

    a = _report(name)
    b = _report(name, *_rewrite(tmp_path, name, transform, new_axes))
    assert b.kinds == a.kinds
    for x, y in zip(a.tricks, b.tricks, strict=True):
        assert abs(x.roll_deg - y.roll_deg) < 0.5 and abs(x.airtime_s - y.airtime_s) < 1e-6


def test_goofy_stance_mirrors_the_flip_direction(tmp_path) -> None:
    """The session mirrored across the board's x-z plane (a goofy rider's motion: rates about x and z
    change sign, specific force along y changes sign) with stance goofy: the same kinds, roll negated."""
    name = "session-2"
    m = axes_matrix(tuple(load_experiment(DATA / f"{name}.toml").sensor.axes))
    mirror_acc = m.T @ np.diag([1.0, -1.0, 1.0]) @ m
    mirror_rate = m.T @ np.diag([-1.0, 1.0, -1.0]) @ m  # angular velocity is a pseudovector

    def transform(acc, gyro):
        return acc @ mirror_acc.T, gyro @ mirror_rate.T

    axes = list(load_experiment(DATA / f"{name}.toml").sensor.axes)
    a = _report(name)
    b = _report(name, *_rewrite(tmp_path, name, transform, axes, stance="goofy"))
    assert b.kinds == a.kinds
    for x, y in zip(a.tricks, b.tricks, strict=True):
        assert abs(x.roll_deg + y.roll_deg) < 1.0


def test_cli_json_plot_and_a_stretch_without_tricks(tmp_path, capsys) -> None:
    csv, toml = DATA / "session-3.csv", DATA / "session-3.toml"
    before = csv.read_bytes()
    out, fig = tmp_path / "tricks.json", tmp_path / "tricks.png"
    assert main(["tricks", str(csv), "--meta", str(toml), "--json", str(out), "--plot", str(fig)]) == 0
    d = json.loads(out.read_text())
    assert [t["kind"] for t in d["tricks"]] == ["ollie", "kickflip", "shove_it"]
    for key in ("kind", "pop_s", "takeoff_s", "landing_s", "airtime_s", "roll_deg", "yaw_deg", "landed"):
        assert all(key in t for t in d["tricks"])
    for key in ("sample_rate_hz", "held_repeats", "dropouts", "gaps", "mounting", "gyro_bias"):
        assert key in d
    assert fig.stat().st_size > 20_000
    assert csv.read_bytes() == before
    # the riding before the first pop (3.77 s): no trick, exit 0, an empty list
    rows = csv.read_text().splitlines()
    quiet = tmp_path / "quiet.csv"
    quiet.write_text("\n".join(r for r in rows if r[0].isalpha() or float(r.split(",")[0]) < 3.6) + "\n")
    out2 = tmp_path / "quiet.json"
    assert main(["tricks", str(quiet), "--meta", str(toml), "--json", str(out2)]) == 0
    assert json.loads(out2.read_text())["tricks"] == []


def test_dropouts_gaps_and_held_rows_are_warnings(tmp_path) -> None:
    """Zero rows, a 60 ms hole and held repeats: warnings, the tricks still found."""
    rows = (DATA / "session-1.csv").read_text().splitlines()
    body = rows[1:]
    out = [rows[0]]
    for i, r in enumerate(body):
        t = float(r.split(",")[0])
        if 5.0 < t < 5.06:
            continue  # a gap while riding
        if i % 97 == 5:
            out.append(f"{t:.4f},0,0,0,0,0,0")  # a dropout (its own time stamp, all zero)
            continue
        out.append(r)
        if i % 31 == 3:
            out.append(f"{t + 0.0005:.4f}," + r.split(",", 1)[1])  # a held repeat
    csv = tmp_path / "session-1.csv"
    csv.write_text("\n".join(out) + "\n")
    a = _report("session-1")
    b = _report("session-1", csv, DATA / "session-1.toml")
    assert b.kinds == a.kinds
    assert b.dropouts > 0 and b.held_repeats > 0 and len(b.gaps_s) == 1
    text = " ".join(b.warnings)
    assert "dropout" in text and "held repeats" in text and "gaps" in text


@pytest.mark.parametrize(
    "content, fragment",
    [
        (b"", "empty"),
        (b"\x00\x01\x02binary", "binary"),
        (
            (
                HEADER + "\n" + "\n".join(f"{0.01 * (25 - i):.3f},0,0,1,0,0,0" for i in range(25)) + "\n"
            ).encode(),
            "strictly increasing",
        ),
    ],
)
def test_bad_recordings_exit_2_with_one_line(tmp_path, capsys, content: bytes, fragment: str) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_bytes(content)
    out = tmp_path / "t.json"
    assert main(["tricks", str(csv), "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kickflip: error:") and fragment in err[0]
    assert not out.exists()


@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_fit_and_diagnose_refuse_a_session_naming_trick_n(command: str, capsys) -> None:
    assert main([command, str(DATA / "session-3.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--trick N" in err[0] and "3 tricks" in err[0]
