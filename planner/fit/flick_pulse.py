"""The flick's pulse without a force sensor: one shape for the street fit and the street plan.

A pulse of impulse ``J`` (N s) from ``onset`` for ``d`` s of shape ``a``:

    F(t) = (J / d) ((1 - a) (pi / 2) sin(pi s) + 2 a sin(pi s)^2),    s = (t - onset) / d in (0, 1),

zero outside: a half-sine at ``a = 0``, a raised cosine at ``a = 1``, flatter than a half-sine below
0 (positive throughout down to ``a = -0.5``).  Its area is ``J`` for every shape; the part from
``s0`` to ``s1`` is ``J (P(s1) - P(s0))`` with

    P(s) = (1 - a) (1 - cos(pi s)) / 2 + a (s - sin(2 pi s) / (2 pi))

(`flick_pulse_integral`, exact: what the pulse gives within a window that cuts it).

An RK4 step takes the force at its start, middle and end with Simpson's weights, exact to O(h^5)
for a smooth force but only to O(h^2) times the slope's jump (``pi^2 J / (2 d^2)`` for a
half-sine) across the pulse's start and end, which fall inside a step wherever the onset and the
duration put them; `rk4_pulse_points` corrects the middle value so that every step delivers its
exact share of the impulse.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np


def _unit_shape(s, shape, sin: Callable):
    """The pulse of unit impulse and unit duration at fractions ``s`` of it (inside (0, 1))."""
    v = sin(np.pi * s)
    return (1.0 - shape) * 0.5 * np.pi * v + 2.0 * shape * v**2


def _unit_area(s, shape, sin: Callable, cos: Callable):
    """``P(s)``: the unit pulse's area from its start to the fraction ``s`` (within [0, 1])."""
    return (1.0 - shape) * 0.5 * (1.0 - cos(np.pi * s)) + shape * (s - sin(2.0 * np.pi * s) / (2.0 * np.pi))


def flick_pulse(impulse, onset, duration, shape, t):
    """The pulse (CasADi): ``impulse`` N s over ``[onset, onset + duration]`` of ``shape``, N."""
    s = (t - onset) / duration
    inside = ca.logic_and(s > 0, s < 1)
    return ca.if_else(inside, impulse / duration * _unit_shape(s, shape, ca.sin), 0.0)


def flick_pulse_integral(impulse, onset, duration, shape, t0, t1):
    """The pulse's integral from ``t0`` to ``t1`` (CasADi, closed form), N s: ``impulse`` when the
    pulse lies within them."""

    def fraction(t):
        return ca.fmin(ca.fmax((t - onset) / duration, 0.0), 1.0)

    return impulse * (
        _unit_area(fraction(t1), shape, ca.sin, ca.cos) - _unit_area(fraction(t0), shape, ca.sin, ca.cos)
    )


def rk4_pulse_points(impulse, onset, duration, shape, t0, h, eps: float):
    """The pulse (CasADi) at an RK4 step's points ``t0 + eps h``, ``t0 + h / 2`` and
    ``t0 + (1 - eps) h`` (a 3-vector), the middle value moved so that Simpson's weights
    ``(1, 4, 1) h / 6`` give the pulse's exact integral over the step (`flick_pulse_integral`)."""
    ends = [flick_pulse(impulse, onset, duration, shape, t0 + frac * h) for frac in (eps, 1.0 - eps)]
    mid = flick_pulse(impulse, onset, duration, shape, t0 + 0.5 * h)
    exact = flick_pulse_integral(impulse, onset, duration, shape, t0, t0 + h)
    simpson = h / 6.0 * (ends[0] + 4.0 * mid + ends[1])
    return ca.vertcat(ends[0], mid + 1.5 * (exact - simpson) / h, ends[1])


def pulse_numeric(impulse: float, onset: float, duration: float, t_s, shape: float = 1.0) -> np.ndarray:
    """The pulse (NumPy) at times ``t_s``, N."""
    s = (np.asarray(t_s, float) - onset) / duration
    inside = (s > 0) & (s < 1)
    return np.where(inside, impulse / duration * _unit_shape(np.clip(s, 0.0, 1.0), shape, np.sin), 0.0)


def peak_share(shape):
    """The pulse's peak over its mean force: ``(1 - a) pi / 2 + 2 a`` for shape ``a``."""
    return (1.0 - shape) * 0.5 * np.pi + 2.0 * shape
