"""The flick's pulse shape shared by the street fit and the street plan: its integral is exact."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

from kickflip.planner.fit.flick_pulse import (
    flick_pulse,
    flick_pulse_integral,
    peak_share,
    pulse_numeric,
    rk4_pulse_points,
)


def _value(expr) -> float:
    return float(ca.evalf(ca.SX(expr)))


@pytest.mark.parametrize("shape", [-0.5, 0.0, 0.37, 1.0])
def test_the_pulse_integral_is_the_area_of_the_pulse(shape):
    rng = np.random.default_rng(7)
    impulse, onset, duration = rng.uniform(0.5, 3.0), rng.uniform(0.0, 0.1), rng.uniform(0.004, 0.15)
    # the whole pulse: its impulse, to rounding
    whole = flick_pulse_integral(impulse, onset, duration, shape, onset - 0.01, onset + duration + 0.01)
    assert _value(whole) == pytest.approx(impulse, rel=1e-12)
    # a window that cuts it, against an adaptive quadrature of the pulse itself
    for t0, t1 in ((onset + 0.3 * duration, onset + 2 * duration), (onset - 1.0, onset + 0.55 * duration)):
        # (the pulse is zero outside its span: the quadrature over the part within the window)
        a, b = max(t0, onset), min(t1, onset + duration)
        ref, err = quad(lambda t: float(pulse_numeric(impulse, onset, duration, t, shape)), a, b, limit=200)
        assert err < 1e-10 * impulse
        assert _value(flick_pulse_integral(impulse, onset, duration, shape, t0, t1)) == pytest.approx(
            ref, rel=1e-9
        )


def test_the_symbolic_and_numeric_pulses_are_one_shape():
    t = np.linspace(-0.01, 0.06, 71)
    for shape in (-0.5, 0.0, 1.0):
        symbolic = [_value(flick_pulse(1.2, 0.0, 0.04, shape, float(tk))) for tk in t]
        np.testing.assert_allclose(symbolic, pulse_numeric(1.2, 0.0, 0.04, t, shape), rtol=1e-12, atol=1e-12)
        # the peak over the mean force, at the middle
        assert pulse_numeric(1.2, 0.0, 0.04, 0.02, shape) == pytest.approx(peak_share(shape) * 1.2 / 0.04)


@pytest.mark.parametrize("shape", [-0.5, 0.0, 1.0])
def test_rk4_steps_that_cut_the_pulse_deliver_its_exact_impulse(shape):
    """A step grid that does not follow the pulse (the fit's: the samples' times, the onset and the
    duration free) cuts its start and end; RK4's Simpson weights on the corrected points deliver
    the exact impulse up to every knot, where the pulse's own values at the points miss it."""
    impulse, onset, duration, h = 1.7, 0.0123, 0.0271, 2.5e-3
    knots = np.arange(0.0, 0.05, h)
    eps = 1e-7
    exact, corrected, plain = [], [0.0], [0.0]
    for t0 in knots[:-1]:
        pts = ca.evalf(rk4_pulse_points(impulse, onset, duration, shape, t0, h, eps)).full().ravel()
        raw = [_value(flick_pulse(impulse, onset, duration, shape, t0 + f * h)) for f in (eps, 0.5, 1 - eps)]
        corrected.append(corrected[-1] + h / 6 * (pts[0] + 4 * pts[1] + pts[2]))
        plain.append(plain[-1] + h / 6 * (raw[0] + 4 * raw[1] + raw[2]))
        exact.append(_value(flick_pulse_integral(impulse, onset, duration, shape, 0.0, t0 + h)))
    np.testing.assert_allclose(corrected[1:], exact, rtol=0, atol=1e-12 * impulse)
    # the plain points miss by the slope's jump at a cut edge times h^2 (a raised cosine, shape 1,
    # has none: its miss is of higher order)
    if shape < 1.0:
        assert np.max(np.abs(np.array(plain[1:]) - exact)) > 1e-4 * impulse
    # inside the pulse, away from its edges, the correction is RK4's own O(h^5) error
    t0 = onset + 0.4 * duration
    pts = ca.evalf(rk4_pulse_points(impulse, onset, duration, shape, t0, h, eps)).full().ravel()
    mid = _value(flick_pulse(impulse, onset, duration, shape, t0 + 0.5 * h))
    assert pts[1] == pytest.approx(mid, rel=1e-3)
