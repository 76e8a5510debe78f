"""One trick of a session in the model: the trick window and its measured state, the street fit
(the flick a nuisance pulse, both edges), ``kickflip flick`` and ``--trick N``.

The sessions come from ``kickflip.testing.street`` (its own truth model: a half-sine push normal to
the deck, the front foot levelling, torque-free flight), drawn at random from fixed seeds; the truth
compared is the generator's, never the tool's."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import kickflip
from kickflip.dynamics.errors import InputError
from kickflip.planner.fit.street import StreetFitProblem, fit_trick
from kickflip.sensing.sessions.window import pick_trick, trick_window
from kickflip.testing.street import generate_session

CLI = [
    sys.executable,
    "-c",
    "import sys; from kickflip.planner.cli import main; sys.exit(main(sys.argv[1:]))",
]


def _truth(session) -> dict:
    piece = session.pieces[0]
    plan, board = piece.plan, session.board
    yf = plan.flick_point_m[1]
    roll = -yf * piece.flight.feet.flick_N * (2.0 / math.pi) * plan.flick_duration_s
    return {
        "rate_change_dps": math.degrees(roll / board.inertia_kgm2[0]),
        "edge": "heel" if (yf > 0) == (session.stance == "regular") else "toe",
        "onset_s": plan.flick_start_s,
    }


@pytest.fixture(scope="module")
def flip(tmp_path_factory):
    """A regular rider's kickflip at 250 Hz, the IMU misoriented and off-centre (the generator's draw)."""
    session = generate_session(
        7, duration_s=14.0, n_tricks=1, kinds="kickflip", stance="regular", rate_hz=250.0
    )
    csv, toml = session.write(tmp_path_factory.mktemp("street"), "kickflip")
    return session, csv, toml, kickflip.load_recording(csv, toml)


@pytest.fixture(scope="module")
def inference(flip):
    """The street fit through ``kickflip.fit(rec, trick=1)`` (the CLI test runs ``kickflip flick``)."""
    rec = flip[3]
    return kickflip.FlickInference(kickflip.fit(rec, trick=1), rec.experiment.rider.stance)


def test_window_starts_from_the_measured_state(flip):
    session, _, _, rec = flip
    w = trick_window(rec.samples, rec.experiment, 1)
    plan = session.pieces[0].plan
    # the model starts before the toe's push and after the tail strike starts, and ends before the impact
    assert plan.pop_s - 0.01 < w.start_s < plan.flick_start_s
    assert w.end_s < plan.landing_s
    # attitude: world up seen from the board agrees with the truth (heading is not observable)
    t_grid = session.grid_time_s
    k = int(np.searchsorted(t_grid, w.start_s))
    true_rot = Rotation.from_quat(session.grid_quat[k])
    est_rot = Rotation.from_quat([*w.quat0[1:], w.quat0[0]])
    up_true, up_est = true_rot.inv().apply([0, 0, 1.0]), est_rot.inv().apply([0, 0, 1.0])
    assert math.degrees(math.acos(np.clip(up_true @ up_est, -1, 1))) < 4.0
    # body rates from the gyro in board axes: within the gyro's scale errors and what the mount's
    # turn about the deck normal (invisible to gravity, not estimated) mixes in from the other axes
    true_w = session.grid_omega[k]
    mix = math.sin(math.radians(abs(session.imu.tilt_deg[2]) + 1.0)) * np.linalg.norm(true_w)
    assert np.all(np.abs(w.omega0_rps - true_w) < 0.05 * np.abs(true_w) + mix + math.radians(15.0))


def test_trick_number_out_of_range_is_one_clear_error(flip):
    report = kickflip.find_tricks(flip[3])
    for n in (0, 2, -1):
        with pytest.raises(InputError, match=r"--trick .*1 trick \(--trick 1 to 1\)"):
            pick_trick(report, n)


@pytest.mark.study
def test_flick_covers_the_truth_and_finds_the_edge(flip, inference):
    truth = _truth(flip[0])
    fit = inference.fit
    d, se = fit.derived["roll_rate_change_dps"], fit.derived_stderr["roll_rate_change_dps"]
    assert abs(d - truth["rate_change_dps"]) <= 3.0 * se
    assert se < 0.2 * abs(truth["rate_change_dps"])  # determined, not a shrug
    assert fit.edge == truth["edge"] == "heel"
    costs = {e.edge: e.cost for e in fit.edges}
    assert costs["toe"] > 10 * costs["heel"]  # both reported; the wrong edge far worse
    assert abs(fit.params["flick.onset_s"] - truth["onset_s"]) < 0.02


@pytest.mark.study
def test_wrong_edge_alone_never_collapses_silently(flip, inference):
    rec = flip[3]
    w = trick_window(rec.samples, rec.experiment, 1)
    fit = fit_trick(w, rec.experiment, edges=("toe",))
    # a push on the toe side cannot roll a regular kickflip's way: something ends at a bound, and says so
    assert any("bound" in s for s in fit.warnings)
    assert fit.edges[0].at_bound
    assert fit.chi2 > 10 * inference.fit.chi2


@pytest.mark.study
def test_flick_json_and_words(inference):
    data = inference.to_json()
    for key in (
        "flick",
        "determined",
        "not_determined",
        "trade_offs",
        "edges",
        "window",
        "summary",
        "warnings",
    ):
        assert key in data
    for key in ("impulse_Ns", "impulse_se_Ns", "onset_s", "duration_s", "point_m", "direction_world", "edge"):
        assert key in data["flick"]
    assert {"roll_impulse_Nms", "roll_impulse_se_Nms", "point_impulse_correlation"} <= set(data["determined"])
    assert len(data["edges"]) == 2
    assert any("determined: the roll impulse" in s for s in data["summary"])
    json.dumps(data)


def _cli(*args, cwd=None):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.mark.study
def test_flick_command_contract(flip, tmp_path):
    _, csv, toml, _ = flip
    out_json, out_png = tmp_path / "f.json", tmp_path / "f.png"
    r = _cli(
        "flick",
        str(csv),
        "--trick",
        "1",
        "--meta",
        str(toml),
        "--json",
        str(out_json),
        "--plot",
        str(out_png),
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(out_json.read_text())
    assert data["trick"] == 1 and data["flick"]["edge"] == "heel"
    assert out_png.stat().st_size > 10_000
    # out of range: exit 2, one line, nothing written
    bad_json = tmp_path / "g.json"
    r = _cli("flick", str(csv), "--trick", "3", "--meta", str(toml), "--json", str(bad_json))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith("kickflip: error:") and "--trick 3" in lines[-1]
    assert "Traceback" not in r.stderr and not bad_json.exists()


def test_bad_output_refused_before_any_work(flip, tmp_path):
    _, csv, toml, _ = flip
    r = _cli("flick", str(csv), "--trick", "1", "--meta", str(toml), "--plot", str(tmp_path / "f.xyz"))
    assert r.returncode == 2 and "unknown figure format" in r.stderr
    r = _cli("flick", str(csv), "--meta", str(toml))
    assert r.returncode == 2 and "--trick" in r.stderr


def test_session_without_trick_is_refused_naming_the_option(flip):
    _, csv, toml, _ = flip
    r = _cli("fit", str(csv), "--meta", str(toml))
    assert r.returncode == 2
    assert "--trick N" in r.stderr and "not available" not in r.stderr


@pytest.mark.study
def test_coverage_over_draws(tmp_path):
    """The roll-rate change within 3 SE of the truth over fresh draws (the benchmark runs 30)."""
    from benchmarks.flick import one

    rows = [one(seed, tmp_path) for seed in range(400, 403)]
    done = [r for r in rows if "skipped" not in r]
    assert len(done) >= 2
    assert np.mean([abs(r["z"]) <= 3 for r in done]) >= 0.6
    assert all(r["edge_fit"] == r["edge"] for r in done)


@pytest.mark.study
def test_diagnose_trick_says_what_it_found(flip):
    d = kickflip.diagnose(flip[3], trick=1, candidates=["gyro_misalignment"])
    data = d.to_json()
    assert data["trick"] == 1 and set(data["misfit_noise_units"]) == {"feet_on", "free_flight"}
    if not d.causes:
        # never "within the noise" while the base model misses by more
        assert ("within the noise" in d.verdict()) == (d.base.chi2 <= 1.5)
    else:
        assert d.extended.chi2 < d.base.chi2


@pytest.mark.slow
def test_the_solver_counts_a_tricks_times_from_its_window(flip):
    """The least squares stop when a step is small against the size of their variables (`XTOL`): a
    time of the trick counted from the session's start would make that rule looser the later the
    trick (at 3000 s, 300 times looser than at 10 s), and a hard fit stop far from its minimum.  The
    same window on a clock 3000 s later has the same variables."""
    rec = flip[3]
    w = trick_window(rec.samples, rec.experiment, 1)
    late = 3000.0
    t = w.trick
    trick = dataclasses.replace(
        t,
        pop_s=t.pop_s + late,
        takeoff_s=t.takeoff_s + late,
        free_fall_s=t.free_fall_s + late,
        landing_s=t.landing_s + late,
    )
    moved = dataclasses.replace(
        w,
        trick=trick,
        start_s=w.start_s + late,
        end_s=w.end_s + late,
        time_s=w.time_s + late,
        show_time_s=w.show_time_s + late,
    )
    early, later = (StreetFitProblem(x, rec.experiment).box("heel") for x in (w, moved))
    for a, b in ((early.start, later.start), (early.lower, later.lower), (early.upper, later.upper)):
        np.testing.assert_allclose(later.z(b), early.z(a), rtol=1e-9, atol=1e-6)
    # while the times themselves moved with the clock
    times = [i for i, n in enumerate(early.names) if n == "flick.onset_s"]
    np.testing.assert_allclose(later.start[times], early.start[times] + late, rtol=1e-12)
