"""One trick of a session as the model sees it: its window and the measured state it starts from.

`kickflip tricks` numbers the tricks of a recording from 1; ``--trick N`` picks one
(`pick_trick`).  `trick_window` turns it into what the street fit needs:

- the samples in board axes (``[sensor] axes``, then the residual tilt the detector estimated from
  gravity), the gyro bias of the session removed, rad/s;
- the model's start ``start_s``: the takeoff (the tail leaves the ground), or later when the flick's
  rise leaves room, or a little before the flick's onset when the flick has rolled the board before
  the takeoff (`model_start_s`); from the pop to the takeoff the
  tail is on the ground, which the base model does not describe; the window shown around the trick
  (``show_*``) starts a little before the pop;
- the fit's end ``end_s``: just before the landing impact (the impact is never fitted; with
  ``[sensor] delay_ms`` the last reading is logged before the landing less that delay);
- the measured state at the start: the attitude from the attitude estimate (`sensing.filters`, with
  the session's flights gating the accelerometer) and the body rates from the gyro, interpolated to
  ``start_s``;
- with ``[sensor] delay_ms`` the readings are compared with the model that much earlier (the sensor's
  low-pass filter delays them), as in the lab fit;
- the in-flight gyro noise: from the fourth differences of the rates over the free flight (the
  torque-free motion is smooth on that scale, the white noise is not), never below the quantisation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment
from kickflip.sensing.recording import Recording, gyro_full_scale_dps
from kickflip.sensing.sessions.mounting import tilt_matrix
from kickflip.sensing.sessions.report import Trick, TrickReport

#: the window shown around a trick starts this long before the pop and ends this long after the landing, s
SHOW_LEAD_S = 0.15
SHOW_TAIL_S = 0.15
#: the roll rate's rise starts where it first leaves this share of its change across the flick
RISE_SHARE = 0.03
#: the model starts before the takeoff only when the roll rate there has changed by more than this
#: share of its change across the flick
EARLY_SHARE = 0.3
#: the flick's rise is dated where the roll rate has changed by this share of its change ...
FLICK_SHARE = 0.1
#: ... and the model starts this many times the rise from there to half the change (and a sample
#: period) before it: a half-sine push reaches a tenth of its roll-rate change at 0.2 of its
#: duration and half at 0.5, a raised cosine at 0.31 and 0.5, so the start is before the onset for both
FLICK_LEAD = 2.0
#: the model starts at most this long after the takeoff
MAX_LATE_S = 0.03
#: the flick's rise is looked for until this long after the later of the takeoff and the feet leaving
#: (a free fall dated early must not cut the rise short)
FLICK_SPAN_S = 0.1
#: the fit ends this long (at least one sample period) before the detected landing impact, s
LANDING_GUARD_S = 0.002
#: smallest gyro standard deviation used as a weight: a 16-bit reading's quantisation at the range
QUANTISATION_SHARE = 1.0 / 32768.0 / np.sqrt(12.0)
#: fourth differences of white noise have variance 70 sigma^2
_FOURTH_DIFF_VAR = 70.0


@dataclass(frozen=True)
class TrickWindow:
    """One trick of a recording for the model (times in s on the recording's clock).

    ``time_s`` (K,), ``gyro_rps`` (K, 3): the samples from ``start_s`` to ``end_s`` in board axes,
    bias removed; ``saturated`` (K, 3) the board axis reads a sensor axis at full scale (left out
    of fits, the other axes kept);
    ``sigma_rps`` (3,) the in-flight noise per axis; ``quat0`` (w, x, y, z) the board's attitude at
    ``start_s`` (body to world, from the attitude estimate), ``omega0_rps`` its body rates there (gyro);
    ``quat`` (K, 4) the attitude estimate at ``time_s``; ``free_fall_s`` when the feet are off (the
    detector's estimate); ``show_*`` the samples around the trick (pop - `SHOW_LEAD_S` to landing
    + `SHOW_TAIL_S`), board axes, for figures."""

    index: int
    trick: Trick
    source: str
    start_s: float
    end_s: float
    time_s: np.ndarray
    gyro_rps: np.ndarray
    saturated: np.ndarray
    sigma_rps: np.ndarray
    quat0: np.ndarray
    quat: np.ndarray
    omega0_rps: np.ndarray
    period_s: float
    show_time_s: np.ndarray
    show_gyro_dps: np.ndarray
    tilt_deg: tuple[float, float]
    bias_from: str
    #: (K, 3) the logged axes (after ``[sensor] axes``, before the tilt) at full scale, and the tilt
    #: ``c`` (board = c sensor) that turns them into board axes
    sensor_saturated: np.ndarray | None = None
    tilt_rotation: np.ndarray | None = None

    @property
    def pop_s(self) -> float:
        return self.trick.pop_s

    @property
    def takeoff_s(self) -> float:
        return self.trick.takeoff_s

    @property
    def landing_s(self) -> float:
        return self.trick.landing_s

    @property
    def free_fall_s(self) -> float:
        return self.trick.free_fall_s

    @property
    def noise_dps(self) -> np.ndarray:
        return np.degrees(self.sigma_rps)

    def describe(self) -> str:
        t = self.trick
        return (
            f"trick {self.index}: {t.kind}, pop {t.pop_s:.3f} s, takeoff {t.takeoff_s:.3f} s, landing "
            f"{t.landing_s:.3f} s; the model from {self.start_s:.3f} s to {self.end_s:.3f} s "
            f"(before the landing impact), {len(self.time_s)} samples"
        )


def pick_trick(report: TrickReport, number: int) -> Trick:
    """Trick ``number`` (from 1, as `kickflip tricks` lists them); `InputError` when out of range."""
    n = len(report.tricks)
    if isinstance(number, bool) or not isinstance(number, int | np.integer):
        raise InputError(f"--trick must be a whole number, got {number!r}")
    if not 1 <= number <= n:
        what = "no trick" if n == 0 else f"{n} trick{'s' if n > 1 else ''} (--trick 1 to {n})"
        raise InputError(
            f"{report.source}: --trick {number}: the recording has {what}; kickflip tricks lists them"
        )
    return report.tricks[number - 1]


def in_flight_noise_rps(time_s: np.ndarray, gyro_rps: np.ndarray, floor_rps: float) -> np.ndarray:
    """Per-axis white-noise level of the gyro over a smooth stretch (robust: median absolute
    fourth difference), never below ``floor_rps``."""
    if len(time_s) < 8:
        return np.full(3, floor_rps)
    return np.maximum(fourth_difference_sigma(np.diff(gyro_rps, n=4, axis=0)), floor_rps)


def fourth_difference_sigma(d4: np.ndarray) -> np.ndarray:
    """The white-noise level behind fourth differences ``d4`` (along axis 0; robust: the median
    absolute deviation)."""
    mad = np.median(np.abs(d4 - np.median(d4, axis=0)), axis=0) * 1.4826
    return mad / np.sqrt(_FOURTH_DIFF_VAR)


def _rising(size: np.ndarray, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``size`` made non-decreasing (its running maximum) against ``time_s``, for interpolating the
    time a share is first reached."""
    run = np.maximum.accumulate(size)
    keep = np.concatenate([[True], np.diff(run) > 0])
    return run[keep], time_s[: len(run)][keep]


def model_start_s(time_s: np.ndarray, roll_rate_dps: np.ndarray, trick: Trick, period_s: float) -> float:
    """Where the model starts: the takeoff, or up to `MAX_LATE_S` later while that stays before the
    flick's onset (`FLICK_LEAD`); or earlier when the flick already rolls the board before
    it (the toe can flick while the tail still touches: the roll rate at the takeoff has changed by
    more than `EARLY_SHARE` of its change from the pop across the flick): then a sample period
    before the rise's start (where the roll rate last stood within `RISE_SHARE` of that change),
    never before the pop.  The pop itself rolls the board a little (the tail's scoop), which is no
    flick: from the pop to the takeoff the tail is on the ground, which the model does not describe."""
    seg = (time_s >= trick.pop_s) & (time_s <= max(trick.free_fall_s, trick.takeoff_s) + FLICK_SPAN_S)
    ts, wx = time_s[seg], roll_rate_dps[seg]
    if len(ts) < 4:
        return float(trick.takeoff_s)
    change = wx - wx[0]
    k_end = int(np.argmax(np.abs(change)))
    at_takeoff = float(np.interp(trick.takeoff_s, ts, change))
    if abs(at_takeoff) <= EARLY_SHARE * abs(change[k_end]):
        # the takeoff, or later when the flick's rise leaves room: the takeoff the accelerometer dates
        # can be early by a few samples at a low rate (the tail strike's spike smeared by the
        # low-pass filter), and the samples before the tail leaves the ground are the pop's
        size = np.abs(change[: k_end + 1]) / abs(change[k_end])
        t_10 = float(np.interp(FLICK_SHARE, *_rising(size, ts)))
        t_50 = float(np.interp(0.5, *_rising(size, ts)))
        latest = t_10 - FLICK_LEAD * (t_50 - t_10) - period_s
        return float(max(trick.takeoff_s, min(latest, trick.takeoff_s + MAX_LATE_S)))
    big = np.abs(change[: k_end + 1]) > RISE_SHARE * abs(change[k_end])
    k_rise = int(np.argmax(big)) if big.any() else 0
    rise = float(ts[max(k_rise - 1, 0)]) - period_s
    return float(max(trick.pop_s, min(trick.takeoff_s, rise)))


def session_attitude(rec: Recording, exp: Experiment, report: TrickReport):
    """The attitude estimate of the whole session in board axes (``ekf-rts``, the session's flights
    gating the accelerometer, its bias and noise standing in for a rest window): what every trick's
    window reads its attitude from (`trick_window`'s ``attitude``: estimate once for several tricks)."""
    from kickflip.sensing.filters import estimate
    from kickflip.sensing.sessions.filter_inputs import board_recording, session_rest, trick_events

    board = board_recording(rec, exp.sensor.axes)
    exp_b = replace(exp, sensor=replace(exp.sensor, axes=("x", "y", "z")))
    # the report is of the logged axes; `board` is in board axes already
    in_board = replace(report, mounting={**report.mounting, "axes": ["x", "y", "z"]})
    return estimate(board, exp_b, "ekf-rts", session_rest(board, in_board), trick_events(report))


def trick_window(
    rec: Recording, exp: Experiment, number: int, report: TrickReport | None = None, attitude=None
) -> TrickWindow:
    """Trick ``number`` (from 1) of ``rec`` as the model's window and measured initial state.

    ``rec`` as logged (sensor axes); ``report`` the `find_tricks` report when already at hand;
    ``attitude`` the session's `session_attitude` when already at hand (of the same ``report``)."""
    from kickflip.sensing.sessions.detector import find_tricks
    from kickflip.sensing.sessions.filter_inputs import board_recording
    from kickflip.sensing.sessions.samples import sample_quality

    if report is None:
        report = find_tricks(rec, exp)
    trick = pick_trick(report, number)
    board = board_recording(rec, exp.sensor.axes)
    keep = sample_quality(board).keep
    t = board.time_s[keep]
    tilt_deg = tuple(float(v) for v in report.mounting["tilt_deg"])
    c = tilt_matrix(*np.radians(tilt_deg))
    bias = np.asarray(report.gyro_bias.get("bias_dps", np.zeros(3)), float)
    gyro_dps = (board.gyro_dps[keep] - bias) @ c.T
    # a board axis is saturated where a sensor axis it takes more than a tenth from is at full scale
    sat = (board.gyro_saturated[keep].astype(float) @ (np.abs(c) > 0.1).T) > 0
    period = float(np.median(np.diff(t)))
    start = model_start_s(t, gyro_dps[:, 0], trick, period)
    # with [sensor] delay_ms the detector reads the landing through the low-pass filter, a delay
    # after the board landed, while a reading logged at t holds the board's motion up to t (the
    # filter's response starts at once): the last reading fitted is logged before the landing itself
    delay = float(exp.sensor.delay_ms) * 1e-3
    end = float(trick.landing_s) - delay - max(LANDING_GUARD_S, 0.5 * period)
    sel = (t >= start) & (t <= end)
    if sel.sum() < 10:
        raise InputError(
            f"{rec.source}: trick {number} has {int(sel.sum())} samples from the takeoff to the landing "
            "(at least 10 needed to fit it)"
        )
    ff = (t >= trick.free_fall_s) & (t <= end) & ~sat.any(axis=1)
    floor = np.radians(gyro_full_scale_dps(exp.sensor) * 2 * QUANTISATION_SHARE)
    sigma = in_flight_noise_rps(t[ff], np.radians(gyro_dps[ff]), float(floor))
    att = session_attitude(rec, exp, report) if attitude is None else attitude
    q_s = np.array([np.interp(start, att.time_s, att.quat[:, k]) for k in range(4)])
    q_s /= np.linalg.norm(q_s)
    quat0 = _quat_times_rot_t(q_s, c)
    q_win = np.stack([np.interp(t[sel], att.time_s, att.quat[:, k]) for k in range(4)], axis=1)
    q_win = np.array([_quat_times_rot_t(q / np.linalg.norm(q), c) for q in q_win])
    omega0 = np.radians([np.interp(start, t, gyro_dps[:, k]) for k in range(3)])
    show = (t >= trick.pop_s - SHOW_LEAD_S) & (t <= trick.landing_s + SHOW_TAIL_S)
    # with [sensor] delay_ms the reading logged at t shows the board at t - delay (a low-pass filter's
    # group delay): the model meets the readings there, as the lab fit does
    return TrickWindow(
        index=number,
        trick=trick,
        source=rec.source,
        start_s=start - delay,
        end_s=end - delay,
        time_s=t[sel] - delay,
        gyro_rps=np.radians(gyro_dps[sel]),
        saturated=sat[sel],
        sigma_rps=sigma,
        quat0=quat0,
        quat=q_win,
        omega0_rps=omega0,
        period_s=period,
        show_time_s=t[show],
        show_gyro_dps=gyro_dps[show],
        tilt_deg=tilt_deg,  # type: ignore[arg-type]
        bias_from=str(report.gyro_bias.get("from", "none")),
        sensor_saturated=board.gyro_saturated[keep][sel],
        tilt_rotation=c,
    )


def _quat_times_rot_t(q: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The quaternion of ``R(q) @ c.T``: the board's attitude from the (permuted) sensor frame's,
    with ``c`` the tilt from that frame to the board (``v_board = c v_sensor``)."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat([q[1], q[2], q[3], q[0]]) * Rotation.from_matrix(c.T)
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
