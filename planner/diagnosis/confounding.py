"""Which measurement separates two candidate effects that one recording cannot tell apart.

Two effects are confounded on a recording when each alone explains its misfit
about equally well and fitting both explains nothing more (or their
parameters come out strongly correlated).  The tool then says so, and names
the extra measurement that would separate them, from how each effect scales:

* torques that act after the flick (rebound) scale with the flick force,
  while drag scales with the rate squared and sensor errors with the rate:
  a second flick of another strength separates them;
* sensor errors (gyro_scale, gyro_misalignment) are properties of the IMU
  alone: a rate-table or turntable rotation of the IMU, or flipping it on a
  known axis, measures them without any board dynamics;
* the force record's timing (force_lag) against a torque during the flick
  (toe_friction): a tap on the force sensor seen by the accelerometer gives
  the clock offset directly;
* inertia against the force scale or a torque: a swing (pendulum) test of
  the board gives its inertias;
* table_contact: a flick away from the table edge (free board) removes it.
"""

from __future__ import annotations

#: measurement that separates a pair (order-free) of effects
_PAIR: dict[frozenset[str], str] = {
    frozenset({"rebound", "air_drag"}): (
        "a second flick of a clearly different strength (drag grows with the rate squared, the "
        "rebound with the flick force) or a longer free flight"
    ),
    frozenset({"toe_friction", "gyro_misalignment"}): (
        "a flick at a different point (friction torque scales with the lever arm, a sensor "
        "misalignment does not) or a turntable rotation of the IMU about a known axis"
    ),
    frozenset({"gyro_scale", "inertia"}): (
        "a rate-table or turntable rotation of the IMU at a known rate (scale factor), or a swing "
        "(pendulum) test of the board (inertia)"
    ),
    frozenset({"force_lag", "toe_friction"}): (
        "a sharp tap on the force sensor recorded by the accelerometer too (measures the clock offset)"
    ),
    frozenset(
        {"rebound", "toe_friction"}
    ): "a flick at a different point (the lever arm changes only friction)",
    frozenset({"rebound", "gyro_scale"}): (
        "a rate-table rotation of the IMU at a known rate, or a second flick strength"
    ),
    frozenset(
        {"air_drag", "gyro_scale"}
    ): "a second flick of a clearly different strength or a longer flight",
}

_SENSOR = {"gyro_scale", "gyro_misalignment"}


def separating_measurement(a: str, b: str) -> str:
    """What to record to tell effect ``a`` from effect ``b``."""
    key = frozenset({a, b})
    if key in _PAIR:
        return _PAIR[key]
    if key & _SENSOR and not key <= _SENSOR:
        return (
            "a rotation of the IMU alone at a known rate and axis (rate table or turntable), which "
            "measures the sensor error without any board dynamics"
        )
    if key <= _SENSOR:
        return "rotations of the IMU about each of its axes at a known rate (rate table)"
    if "table_contact" in key:
        return "a flick of the board away from the table edge (no contact), to isolate the other effect"
    if "inertia" in key:
        return "a swing (pendulum) test of the board, which measures its inertias directly"
    if "force_lag" in key:
        return "a tap on the force sensor seen by the accelerometer (measures the clock offset)"
    return "a second flick of a clearly different strength, at a different point"
