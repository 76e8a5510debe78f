"""Which measurement separates two candidate effects that one recording cannot tell apart.

Two effects are confounded on a recording when each alone explains its misfit
about equally well and fitting both explains nothing more (or their
parameters come out strongly correlated).  The tool then says so, and names
the extra measurement that would separate them, from how each effect scales.
Each effect owns its measurements (`kickflip.dynamics.effect.Effect.separated_from`
for a specific look-alike, `Effect.isolated_by` for any other); for the library:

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

from kickflip.dynamics.effects import EFFECTS

#: named when neither effect of a pair knows a better measurement
DEFAULT_MEASUREMENT = "a second flick of a clearly different strength, at a different point"


def separating_measurement(a: str, b: str) -> str:
    """What to record to tell effect ``a`` from effect ``b``.

    Parameters
    ----------
    a, b : str
        Names of registered effects.

    Returns
    -------
    str
        The pair's own measurement (`Effect.separated_from` of either effect), else the
        measurement isolating one of them (`Effect.isolated_by`, the lower `Effect.isolation_rank`
        first), else `DEFAULT_MEASUREMENT`.
    """
    ea, eb = EFFECTS[a], EFFECTS[b]
    pair = ea.separated_from.get(b) or eb.separated_from.get(a)
    if pair:
        return pair
    isolating = [e for e in (ea, eb) if e.isolated_by]
    if isolating:
        return min(isolating, key=lambda e: e.isolation_rank).isolated_by  # type: ignore[return-value]
    return DEFAULT_MEASUREMENT
