"""The filmstrip (paper's Figure 6 view) draws the board at the right moments, the right way up."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.dynamics.board import PAPER_BOARD
from kickflip.dynamics.rotations import quat_angle, quat_conjugate, quat_from_rotvec, quat_multiply
from kickflip.planner.plots.filmstrip import (
    ROLL_MOMENTS_DEG,
    Flip,
    attitude_at,
    crossing_times,
    deck_faces,
    filmstrip_figure,
)


def _roll_about_x(roll_deg: np.ndarray) -> np.ndarray:
    rv = np.zeros((len(roll_deg), 3))
    rv[:, 0] = np.radians(roll_deg)
    return quat_from_rotvec(rv)


def test_moments_of_a_uniform_roll_are_exact():
    # roll = -1200 deg/s * (t - 0.05) after a rest: it passes -90k deg at 0.05 + 0.075 k s.
    # Linear between samples, so linear interpolation is exact (to rounding), even on jittered times.
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.002, 0.006, 200))
    roll = -1200.0 * np.clip(t - 0.05, 0.0, None)
    got = crossing_times(t, roll)
    want = [0.05 + 0.075 * k for k in (1, 2, 3, 4)]
    assert got == pytest.approx(want, abs=1e-9)


def test_moments_of_a_curved_roll_within_interpolation_error():
    # roll = -360 (t/T)^2 reaches -90k at T sqrt(k/4); linear interpolation over a step h errs by at
    # most |r''| h^2 / 8 in angle, i.e. that divided by the local rate |r'| in time.
    T, h = 0.4, 0.004
    t = np.arange(0.0, 0.5, h)
    roll = -360.0 * (t / T) ** 2
    got = np.array(crossing_times(t, roll))
    want = T * np.sqrt(np.array([1, 2, 3, 4]) / 4)
    r2 = 720.0 / T**2
    rate = 720.0 * want / T**2
    assert np.all(np.abs(got - want) <= r2 * h**2 / 8 / rate + 1e-12)


def test_first_passage_of_a_noisy_roll_and_unreached_moments():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    roll = np.array([0.0, -100.0, -80.0, -120.0, -200.0])  # passes -90 at 0.09, again later
    got = crossing_times(t, roll)
    assert got[0] == pytest.approx(0.09)
    assert got[1] == pytest.approx(0.375)  # -120 -> -200 over 0.3..0.4 s: -180 at 3/4 of the interval
    assert got[2] is None and got[3] is None


def test_heelflip_targets_pass_upwards():
    t = np.linspace(0.0, 0.4, 41)
    roll = 1000.0 * t
    assert crossing_times(t, roll, (90.0, 360.0)) == pytest.approx([0.09, 0.36])


def test_attitude_between_samples_is_the_interpolated_rotation():
    t = np.array([0.0, 0.01, 0.02])
    q = _roll_about_x(np.array([0.0, -40.0, -80.0]))
    mid = attitude_at(t, q, 0.0125)
    want = _roll_about_x(np.array([-50.0]))[0]
    assert np.degrees(quat_angle(quat_multiply(quat_conjugate(want), mid))) == pytest.approx(0.0, abs=1e-9)


def test_deck_faces_turn_with_the_roll():
    # body z (grip normal) -> world: at roll -90 deg it points to +y (R_x(-90) z = (0, 1, 0)),
    # at -180 down; the nose face stays at +x for a pure roll.
    def normal(poly):
        n = np.cross(poly[1] - poly[0], poly[2] - poly[0])
        return n / np.linalg.norm(n)

    for roll, grip in ((0.0, (0, 0, 1)), (-90.0, (0, 1, 0)), (-180.0, (0, 0, -1)), (-270.0, (0, -1, 0))):
        f = deck_faces(PAPER_BOARD, _roll_about_x(np.array([roll]))[0])
        assert normal(f["grip"]) == pytest.approx(grip, abs=1e-12)
        assert normal(f["nose"]) == pytest.approx((1, 0, 0), abs=1e-12)
        assert f["nose"][:, 0] == pytest.approx(np.full(4, PAPER_BOARD.length_m / 2))


def test_figure_titles_name_the_moments_and_the_missing_ones():
    t = np.linspace(0.0, 0.4, 201)
    full = Flip("planned", t, _roll_about_x(-1000.0 * t))
    short = Flip("measured", t, _roll_about_x(-700.0 * t))  # ends at -280 deg: no -360 moment
    fig = filmstrip_figure([full, short], PAPER_BOARD)
    titles = [ax.get_title() for ax in fig.axes]
    assert len(titles) == 2 * len(ROLL_MOMENTS_DEG)
    assert titles[3].startswith("roll -360° at 0.360 s")
    assert "not reached" in titles[7] and "not reached" not in titles[6]
    assert "closest -280° at 0.400 s" in titles[7]


def test_end_frame_shows_how_a_short_flip_ended():
    t = np.linspace(0.0, 0.4, 201)
    short = Flip("measured", t, _roll_about_x(-700.0 * t), end_label="landing")
    full = Flip("planned", t, _roll_about_x(-1000.0 * t))
    fig = filmstrip_figure([short, full], PAPER_BOARD)
    titles = [ax.get_title() for ax in fig.axes]
    n = len(ROLL_MOMENTS_DEG) + 1
    assert len(titles) == 2 * n
    assert titles[n - 1] == "landing at 0.400 s\nroll -280°, pitch 0°"
    assert titles[2 * n - 1] == "end at 0.400 s\nroll -400°, pitch 0°"  # no empty frame
    assert all(ax.collections for ax in fig.axes)  # every frame draws the board
