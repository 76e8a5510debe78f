"""The flick's pulse without a force sensor: one shape for the street fit and the street plan.

A pulse of impulse ``J`` (N s) from ``onset`` for ``d`` s of shape ``a``:

    F(t) = (J / d) ((1 - a) (pi / 2) sin(pi s) + 2 a sin(pi s)^2),    s = (t - onset) / d in (0, 1),

zero outside: a half-sine at ``a = 0``, a raised cosine at ``a = 1``, flatter than a half-sine below
0 (positive throughout down to ``a = -0.5``).  Its area is ``J`` for every shape; the part from
``s0`` to ``s1`` is ``J (P(s1) - P(s0))`` with

    P(s) = (1 - a) (1 - cos(pi s)) / 2 + a (s - sin(2 pi s) / (2 pi))

(`flick_pulse_integral`, exact: what the pulse gives within a window that cuts it).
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


def pulse_numeric(impulse: float, onset: float, duration: float, t_s, shape: float = 1.0) -> np.ndarray:
    """The pulse (NumPy) at times ``t_s``, N."""
    s = (np.asarray(t_s, float) - onset) / duration
    inside = (s > 0) & (s < 1)
    return np.where(inside, impulse / duration * _unit_shape(np.clip(s, 0.0, 1.0), shape, np.sin), 0.0)


def peak_share(shape):
    """The pulse's peak over its mean force: ``(1 - a) pi / 2 + 2 a`` for shape ``a``."""
    return (1.0 - shape) * 0.5 * np.pi + 2.0 * shape
