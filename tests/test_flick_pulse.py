"""The flick's pulse shape shared by the street fit and the street plan: its integral is exact."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

from kickflip.planner.fit.flick_pulse import flick_pulse, flick_pulse_integral, peak_share, pulse_numeric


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
