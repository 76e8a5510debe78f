"""What the attitude filters need from a recording of any kind: its flights and a bias.

`estimate` gates the accelerometer off in free flight (it reads about 0 g there,
not gravity).  Which samples are flight is decided by physics on every recording:

- a lab recording (rest at the start, one flick found by `sensing.events`) keeps its
  events when the samples after the flick really fall freely (the lever-arm-corrected
  specific force about 0 g, `flight.free_fall_force`);
- any other recording is a session: its flights are the tricks `find_tricks` finds
  (possibly none: a long orientation trial has no flight, and the filter runs with the
  accelerometer gate alone).

`board_recording` turns a recording into board axes (``[sensor] axes``), exactly:
a signed permutation moves the saturation flags with the axes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.rotations import gravity_tilt
from kickflip.sensing.events import Events, detect_events
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import RestCalibration, calibrate_rest
from kickflip.sensing.sessions import detector, flight
from kickflip.sensing.sessions.mounting import axes_matrix
from kickflip.sensing.sessions.report import TrickReport
from kickflip.sensing.sessions.still import still_mask

#: a lab flip's flight is real when at least this share of its samples fall freely
FREE_SHARE = 0.5
#: the initial tilt of a session without rest: mean specific force over this long, s
START_S = 0.2


def board_recording(rec: Recording, axes: tuple[str, str, str]) -> Recording:
    """``rec`` in board axes (identity axes: ``rec`` itself)."""
    if tuple(axes) == ("x", "y", "z"):
        return rec
    m = axes_matrix(axes)
    flags = np.abs(m).T
    return replace(
        rec,
        acc_g=rec.acc_g @ m.T,
        gyro_dps=rec.gyro_dps @ m.T,
        gyro_saturated=(rec.gyro_saturated.astype(float) @ flags) > 0,
        acc_saturated=(rec.acc_saturated.astype(float) @ flags) > 0,
    )


def lab_flight_confirmed(rec: Recording, exp: Experiment, rest: RestCalibration, events: Events) -> bool:
    """True when the samples from the flick's end to the landing fall freely."""
    t = rec.time_s
    landing = events.landing_s if events.landing_s is not None else np.inf
    sel = (t >= events.flight_start_s) & (t < landing)
    if sel.sum() < 3:
        return False
    w = np.radians(rec.gyro_dps - rest.gyro_bias_dps)
    f = flight.free_fall_force(t, w, rec.acc_g, np.asarray(exp.sensor.position_m, float))
    return bool(np.mean(f[sel] < detector.FREE_FALL_G) >= FREE_SHARE)


def trick_events(report: TrickReport) -> tuple[Events, ...]:
    """One `Events` per trick: the accelerometer is off from the pop to after the landing."""
    return tuple(
        Events(
            flick_start_s=t.pop_s,
            flick_end_s=t.takeoff_s,
            landing_s=t.landing_s,
            flight_start_s=t.free_fall_s,
            fit_start_index=0,
            fit_end_index=0,
            flick_source="pop",
        )
        for t in report.tricks
    )


def session_rest(rec: Recording, report: TrickReport) -> RestCalibration:
    """A stand-in for the rest window of a session: the session's gyro bias and noise (from
    its still stretches, else from riding, then counted as a single sample: an uncertain
    prior) and the tilt of the mean specific force over its first `START_S`."""
    bias = report.gyro_bias
    first = rec.time_s < rec.time_s[0] + START_S
    acc = rec.acc_g[first].mean(axis=0)
    roll, pitch = gravity_tilt(acc)
    m = axes_matrix(tuple(report.mounting["axes"]))
    samples = int(bias["samples"]) if bias["from"] == "still" else 1
    return RestCalibration(
        start_index=0,
        end_index=max(samples, 1),
        gyro_bias_dps=m.T @ np.asarray(bias["bias_dps"], float),
        gyro_noise_dps=np.abs(m.T @ np.asarray(bias["noise_dps"], float)),
        acc_mean_g=acc,
        roll_rad=float(roll),
        pitch_rad=float(pitch),
    )


def filter_inputs(
    rec: Recording, exp: Experiment
) -> tuple[RestCalibration, Events | tuple[Events, ...], str]:
    """``(rest, events, description)`` for `sensing.filters.estimate` on any recording: the lab
    flip's events when its flight is confirmed, else the session's tricks (an empty tuple: no
    flight, the accelerometer gate alone decides)."""
    try:
        rest = calibrate_rest(rec)
    except InputError:
        rest = None
    if rest is not None:
        try:
            events = detect_events(rec, rest)
        except InputError:
            events = None
        if events is not None and lab_flight_confirmed(rec, exp, rest, events):
            landing = "none" if events.landing_s is None else f"{events.landing_s:.3f} s"
            return (
                rest,
                events,
                (
                    f"rest to {rec.time_s[rest.end_index - 1]:.3f} s; flick {events.flick_start_s:.3f}-"
                    f"{events.flick_end_s:.3f} s (from {events.flick_source}); landing {landing}"
                ),
            )
    report = detector.find_tricks(rec, exp)
    if rest is None or not _still_at_start(rec, rest):
        rest = session_rest(rec, report)  # a rest window that is riding would give a riding bias
    flights = trick_events(report)
    where = "rest at the start" if rest.n > 1 else f"gyro bias from {report.gyro_bias['from']}"
    if not flights:
        return rest, (), f"{where}; no flight found: the accelerometer gate alone decides"
    return (
        rest,
        flights,
        (
            f"{where}; {len(flights)} flight(s) (tricks at "
            + ", ".join(f"{t.pop_s:.2f}" for t in report.tricks)
            + " s): the accelerometer is off from each pop to after its landing"
        ),
    )


def _still_at_start(rec: Recording, rest: RestCalibration) -> bool:
    """The lab rest window is still by the session's test too (not a calm start of riding)."""
    n = min(rec.n, rest.end_index + int(rec.fs_hz))
    still = still_mask(rec.time_s[:n], rec.acc_g[:n], rec.gyro_dps[:n])
    return bool(still[: rest.end_index].mean() > 0.8)


def not_one_flip(rec: Recording, exp: Experiment) -> str | None:
    """Why ``rec`` is not one lab flip (rest at the start, a flick, a free flight), or None if it is.

    `fit`, `diagnose` and `plan` model one flick from rest; a riding session (no rest, or more
    than one trick, or no flight after the first motion) would put them on a wrong window."""
    try:
        rest = calibrate_rest(rec)
    except InputError as exc:
        reason = str(exc).split(": ", 1)[-1]
        report = detector.find_tricks(rec, exp)
        return f"{_tricks_text(report)}; {reason}"
    try:
        events = detect_events(rec, rest)
    except InputError as exc:
        return str(exc).split(": ", 1)[-1]
    report = detector.find_tricks(rec, exp)
    if report.tricks:  # a lab flick has no pop; a trick with one is a rider's, not the model's
        return _tricks_text(report)
    if not lab_flight_confirmed(rec, exp, rest, events):
        return (
            f"{_tricks_text(report)}; the first motion after the rest ({events.flick_start_s:.3f} s) "
            "is not followed by a free flight"
        )
    return None


def _tricks_text(report: TrickReport) -> str:
    n = len(report.tricks)
    if not n:
        return "no trick found"
    listed = ", ".join(f"{t.kind} at {t.pop_s:.2f} s" for t in report.tricks[:4])
    return f"a session with {n} trick{'s' if n > 1 else ''} ({listed}{', ...' if n > 4 else ''})"


def require_one_flip(rec: Recording, exp: Experiment, step: str, pick: str) -> None:
    """Refuse (`InputError`) a recording that is not one lab flip (`not_one_flip`): ``step`` (what
    models one flick from rest) cannot run on it; ``pick`` says how to choose one trick of a session."""
    from kickflip.dynamics.errors import InputError

    why = not_one_flip(rec, exp)
    if why is not None:
        raise InputError(f"{rec.source}: not one lab flip ({why}); {step} models one flick from rest: {pick}")
