"""The fit's force record and window: the stretch of the record keeps its impulse, the spline
through the samples, the sample touched by the landing left out."""

from __future__ import annotations

import numpy as np
import pytest

from kickflip.planner.fit.data import prepare
from kickflip.planner.fit.force import STRETCH, record_force_model
from kickflip.sensing.data import load_lab
from kickflip.sensing.events import detect_events
from kickflip.sensing.rest import calibrate_rest


def _pulse(t, start=0.1, duration=0.035, peak=6.0):
    s = np.clip((t - start) / duration, 0.0, 1.0)
    return np.where((t > start) & (t < start + duration), peak * np.sin(np.pi * s) ** 2, 0.0)


@pytest.mark.parametrize("stretch", [1.0 - STRETCH, 1.0, 1.0 + STRETCH])
def test_the_stretch_widens_the_pulse_about_its_centroid_and_keeps_its_impulse(stretch):
    t = np.arange(0.0, 0.3, 1 / 200)
    model = record_force_model(t, _pulse(t))
    fine = np.linspace(0.0, 0.3, 6001)
    f1 = model.numeric({"force.scale": 1.0, "force.shift_s": 0.0})(fine)
    fs = model.numeric({"force.scale": 1.0, "force.shift_s": 0.0, "force.stretch": stretch})(fine)
    impulse = [np.trapezoid(f, fine) for f in (f1, fs)]
    assert impulse[1] == pytest.approx(impulse[0], rel=1e-4)
    mean = [np.trapezoid(fine * f, fine) / i for f, i in zip((f1, fs), impulse, strict=True)]
    assert mean[1] == pytest.approx(mean[0], abs=1e-5)
    width = [
        np.sqrt(np.trapezoid((fine - m) ** 2 * f, fine) / i)
        for f, m, i in zip((f1, fs), mean, impulse, strict=True)
    ]
    assert width[1] / width[0] == pytest.approx(stretch, rel=0.02)


def test_the_record_between_samples_follows_a_smooth_pulse():
    """A cubic spline through 200 Hz samples of a smooth 35 ms pulse: the impulse's time and width
    within a tenth of a millisecond of the pulse's (linear interpolation of the samples widens it
    by 0.3 ms)."""
    t = np.arange(0.0, 0.3, 1 / 200) + 0.0013
    model = record_force_model(t, _pulse(t))
    fine = np.linspace(0.0, 0.3, 6001)
    f = model.numeric({"force.scale": 1.0, "force.shift_s": 0.0})(fine)
    g = _pulse(fine)
    for w in (f, g):
        w /= np.trapezoid(w, fine)
    mean_f, mean_g = np.trapezoid(fine * f, fine), np.trapezoid(fine * g, fine)
    assert abs(mean_f - mean_g) < 1e-4
    sd_f = np.sqrt(np.trapezoid((fine - mean_f) ** 2 * f, fine))
    sd_g = np.sqrt(np.trapezoid((fine - mean_g) ** 2 * g, fine))
    assert abs(sd_f - sd_g) < 1e-4


def test_the_sample_before_the_detected_landing_is_not_fitted():
    rec, exp = load_lab("flip-5N")
    rest = calibrate_rest(rec)
    events = detect_events(rec, rest)
    assert events.landing_s is not None
    data = prepare(rec, exp, rest, events)
    t = np.asarray(rec.time_s)
    k_land = int(np.searchsorted(t, events.landing_s))
    assert data.time_s[-1] == pytest.approx(t[k_land - 2])
