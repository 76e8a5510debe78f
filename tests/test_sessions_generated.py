"""`find_tricks` on sessions of the project's own street generator (`kickflip.testing.street`, which
shares no code with the detector): seeded, drawn at random, 100 Hz with held repeats to 1000 Hz, and
sessions without any trick."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.dynamics.experiment import load_experiment
from kickflip.planner.cli import main
from kickflip.sensing.recording import load_recording
from kickflip.sensing.sessions import find_tricks
from kickflip.testing.street import generate_session

#: the kinds without a shove-flip combination (those are checked by the benchmark)
PLAIN = ("ollie", "kickflip", "heelflip", "shove_it")


def _found(session, tmp_path):
    csv, toml = session.write(tmp_path, f"s{session.seed}")
    exp = load_experiment(toml)
    return find_tricks(load_recording(csv, exp.sensor, rest=False), exp), csv, toml


@pytest.mark.parametrize("seed", [31, 32])
def test_a_session_without_tricks_gives_none(seed: int, tmp_path, capsys) -> None:
    """Riding, carving, bumps and curb drops are not tricks: an empty list, exit 0."""
    session = generate_session(seed, trick_free=True, duration_s=40.0)
    assert session.truth["tricks"] == []
    report, csv, toml = _found(session, tmp_path)
    assert report.tricks == ()
    assert main(["tricks", str(csv), "--meta", str(toml)]) == 0
    assert "no tricks" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed, rate_hz, held",
    [
        (11, 100.0, 0.3),
        pytest.param(
            12,
            1000.0,
            0.0,
            marks=pytest.mark.xfail(
                strict=True,
                reason="known miss: the sensor position fitted to the flights and scoops is 0.05 m along "
                "x against 0.27 m, so the first shove-it's yawing flight is cut at 3.97 s (landing 4.25 s) "
                "and its landing is read as a second pop",
            ),
        ),
        (13, 400.0, 0.0),
    ],
)
def test_generated_tricks_kinds_airtime_and_roll(seed: int, rate_hz: float, held: float, tmp_path) -> None:
    """Every trick found once, of its kind; airtime within the sample spacing (held repeats widen
    it) and 5 ms; roll within 15 deg (riding bias, the landing instant)."""
    session = generate_session(
        seed, duration_s=25.0, rate_hz=rate_hz, held_prob=held, n_tricks=3, kinds=PLAIN, gyro_range_dps=2000.0
    )
    truth = session.truth["tricks"]
    assert truth
    report, _, _ = _found(session, tmp_path)
    assert len(report.tricks) == len(truth), (report.kinds, [t["kind"] for t in truth])
    period = 1.0 / rate_hz * (3.0 if held else 1.0)
    for x, trick in zip(truth, report.tricks, strict=True):
        assert trick.kind == x["kind"]
        assert abs(trick.airtime_s - x["airtime_s"]) <= period + 0.005
        assert abs(trick.roll_deg - x["roll_deg"]) < 15.0
    assert np.all(np.diff([t.pop_s for t in report.tricks]) > 0)


@pytest.mark.slow
def test_a_four_g_accelerometer_keeps_doubles(tmp_path) -> None:
    """With a +-4 g accelerometer a double flip's lever-arm terms and its tail strike clip: still
    every trick found once, of its kind, its roll within 15 deg (bias, the landing instant)."""
    kinds = ("double_kickflip", "double_heelflip", "tre_flip", "kickflip")
    session = generate_session(
        21, duration_s=25.0, rate_hz=400.0, accel_range_g=4.0, gyro_range_dps=2000.0, n_tricks=3, kinds=kinds
    )
    truth = session.truth["tricks"]
    report, _, _ = _found(session, tmp_path)
    assert report.kinds == [x["kind"] for x in truth]
    for x, trick in zip(truth, report.tricks, strict=True):
        assert abs(trick.roll_deg - x["roll_deg"]) < 15.0


@pytest.mark.slow
@pytest.mark.parametrize("seed, pop_s", [(50006, 24.331), (50039, 36.180)])
def test_a_100_hz_tre_flip_with_held_rows_is_found(seed: int, pop_s: float, tmp_path) -> None:
    """The two tricks an earlier tricks study missed (its seeds, now retired from the study): tre
    flips at 100 Hz with held rows, one with a +-1000 deg/s gyro clipped through the flight.  The
    precession's lever-arm terms fail the free-fall test at a sample or two in mid-flight; the
    flight must still be one, and the trick a tre flip."""
    duration = float(np.random.default_rng(seed + 7).uniform(25.0, 60.0))
    session = generate_session(seed, duration_s=duration)
    truth = [x for x in session.truth["tricks"] if abs(x["pop_s"] - pop_s) < 0.01]
    assert [x["kind"] for x in truth] == ["tre_flip"]
    report, _, _ = _found(session, tmp_path)
    found = [t for t in report.tricks if abs(t.pop_s - pop_s) < 0.05]
    assert [t.kind for t in found] == ["tre_flip"]
    period = 1.0 / session.imu.rate_hz
    assert abs(found[0].airtime_s - truth[0]["airtime_s"]) <= 3.0 * period
