"""The detector's takeoff and landing on single street flips (`kickflip.testing.street_flip`: its
own truth model, its own IMU with a low-pass filter and an analogue front end that clips before
the filter), against the generator's instants.

The street fit starts at the takeoff and ends before the landing impact: a takeoff dated inside
the pop or a landing dated inside the impact puts readings the model does not describe into the
fit.  The detector works on the logged clock; the readings lag the motion by the filter's stated
delay (``[sensor] delay_ms``), which the fit takes off.  Tolerance: a sample period (the events are
dated between samples)."""

from __future__ import annotations

import kickflip
from kickflip.testing.street_flip import generate_street_flip


def _events(seed: int, tmp_path, **options):
    """The generator's plan, the detected trick, the stated filter delay and the sample period."""
    f = generate_street_flip(seed, **options)
    csv, toml = f.write(tmp_path, f"flip{seed}")
    rec = kickflip.load_recording(csv, toml)
    report = kickflip.find_tricks(rec)
    assert len(report.tricks) == 1
    return f.pieces[0].plan, report.tricks[0], rec.experiment.sensor.delay_ms * 1e-3, 1.0 / f.imu.rate_hz


def test_a_landing_at_100_hz_is_not_dated_inside_the_impact(tmp_path):
    """In the impact the lever-arm terms of its own angular acceleration can pass the free-fall test
    for a sample: the flight does not go on there (its torque is far from torque-free rotation)."""
    plan, trick, delay, period = _events(9, tmp_path, rate_hz=100.0)
    assert plan.landing_s - 2.0 * period <= trick.landing_s - delay <= plan.landing_s + 0.5 * period


def test_a_takeoff_at_100_hz_is_not_dated_inside_the_pop(tmp_path):
    """The tail strike's filtered reading dips below the takeoff level while the ground still pushes
    (the sensor's front end clipped the deck's ringing before its low-pass filter): the spike counts
    as over once it stays down beyond the filter's memory."""
    plan, trick, delay, period = _events(80015, tmp_path)
    assert period > 9e-3  # a 100 Hz draw
    assert trick.takeoff_s - delay >= plan.takeoff_s - period
    assert trick.takeoff_s - delay <= plan.flick_start_s


def test_the_fit_ends_with_a_reading_logged_before_the_landing(tmp_path):
    """A reading logged at t holds the board's motion up to t (the low-pass filter responds at once,
    if slowly), while the detector reads the landing through that filter a delay late: the last
    reading the fit compares must be logged before the board landed, the delay taken off."""
    from kickflip.sensing.sessions.window import trick_window

    f = generate_street_flip(10, rate_hz=200.0, lpf_hz=40.0)
    rec = kickflip.load_recording(*f.write(tmp_path, "flip10"))
    delay = rec.experiment.sensor.delay_ms * 1e-3
    assert delay > 4e-3  # the filter's delay is most of a sample period
    w = trick_window(rec.samples, rec.experiment, 1)
    assert w.time_s[-1] + delay < f.pieces[0].plan.landing_s
