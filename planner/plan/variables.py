"""The plan's decision variables by name: the layout of the plan vector ``z`` and their scales.

``force_N``      flick force magnitude, N
``point_x_m``    application point, body x, m
``point_y_m``    application point, body y, m
``tilt_x``       direction tilt: the world-frame direction is ``(tilt_x, tilt_y, -1) / norm``
``tilt_y``
``duration_s``   flick duration, s (the start is the experiment's)

`PLAN` is the one `dynamics.layout.VariableLayout` that every planning function
(flight, screen, NLP, robustness, sweeps) reads these positions from.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from kickflip.dynamics.layout import VariableLayout

PLAN = VariableLayout.scalars("force_N", "point_x_m", "point_y_m", "tilt_x", "tilt_y", "duration_s")
#: the direction's two tilts (free together: the ``direction`` group)
TILTS = ("tilt_x", "tilt_y")
#: typical sizes of the decision variables, for scaling inside the solvers
VAR_SCALE = PLAN.pack(force_N=5.0, point_x_m=0.05, point_y_m=0.05, tilt_x=0.3, tilt_y=0.3, duration_s=0.02)


def plan_values(z: np.ndarray) -> dict[str, float]:
    """The named values of a plan vector ``z`` (PLAN.size,)."""
    return {n: float(v) for n, v in PLAN.unpack(np.asarray(z, float)).items()}


def with_values(z: np.ndarray, values: Mapping[str, float]) -> np.ndarray:
    """A copy of plan ``z`` (or plans (PLAN.size, B)) with the named values replaced."""
    out = np.array(z, float)
    for name, v in values.items():
        out[PLAN.index(name)] = v
    return out
