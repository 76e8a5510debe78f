"""The plan's decision variables by name: the layout of the plan vector ``z`` and their scales.

The flick (the front foot's toe):

``force_N``          flick force magnitude, N
``point_x_m``        application point, body x, m
``point_y_m``        application point, body y, m
``tilt_x``           direction tilt: the world-frame direction is ``(tilt_x, tilt_y, -1) / norm``
``tilt_y``
``duration_s``       flick duration, s (the start is the experiment's)

The scoop (the back foot, `dynamics.effect_library.Scoop`; zero force unless the plan frees it):

``scoop_N``          peak scoop force, N, signed: positive pushes the tail towards world +y
``scoop_x_m``        scoop point, body x, m (on the tail: negative; body y is 0)
``scoop_tilt_x``     direction tilts: the world-frame direction is
``scoop_tilt_z``     ``(scoop_tilt_x, 1, scoop_tilt_z) / norm`` (times the sign of ``scoop_N``)
``scoop_start_s``    start of the scoop's raised-cosine pulse, s
``scoop_duration_s`` its duration, s

`PLAN` is the one `dynamics.layout.VariableLayout` that every planning function
(flight, screen, NLP, robustness, sweeps) reads these positions from.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from kickflip.dynamics.layout import VariableLayout

#: the flick's variables, then the scoop's
FLICK_VARIABLES = ("force_N", "point_x_m", "point_y_m", "tilt_x", "tilt_y", "duration_s")
SCOOP_VARIABLES = (
    "scoop_N",
    "scoop_x_m",
    "scoop_tilt_x",
    "scoop_tilt_z",
    "scoop_start_s",
    "scoop_duration_s",
)
PLAN = VariableLayout.scalars(*FLICK_VARIABLES, *SCOOP_VARIABLES)
#: the direction's two tilts (free together: the ``direction`` group)
TILTS = ("tilt_x", "tilt_y")
#: the scoop direction's two tilts (free together: the ``scoop_direction`` group)
SCOOP_TILTS = ("scoop_tilt_x", "scoop_tilt_z")
#: typical sizes of the decision variables, for scaling inside the solvers
VAR_SCALE = PLAN.pack(
    force_N=5.0,
    point_x_m=0.05,
    point_y_m=0.05,
    tilt_x=0.3,
    tilt_y=0.3,
    duration_s=0.02,
    scoop_N=100.0,
    scoop_x_m=0.05,
    scoop_tilt_x=0.3,
    scoop_tilt_z=0.3,
    scoop_start_s=0.02,
    scoop_duration_s=0.02,
)


def plan_values(z: np.ndarray) -> dict[str, float]:
    """The named values of a plan vector ``z`` (PLAN.size,)."""
    return {n: float(v) for n, v in PLAN.unpack(np.asarray(z, float)).items()}


def with_values(z: np.ndarray, values: Mapping[str, float]) -> np.ndarray:
    """A copy of plan ``z`` (or plans (PLAN.size, B)) with the named values replaced."""
    out = np.array(z, float)
    for name, v in values.items():
        out[PLAN.index(name)] = v
    return out


def scoop_direction(tilt_x: float, tilt_z: float) -> np.ndarray:
    """World-frame unit direction of the scoop's positive force ``(tilt_x, 1, tilt_z) / norm``."""
    v = np.array([tilt_x, 1.0, tilt_z])
    return v / np.linalg.norm(v)
