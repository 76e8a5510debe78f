"""The library of candidate effects (spec section 5) and the parameter layout.

Every model shares one parameter vector ``theta``: the base parameters
(flick point and direction, inertia, mass, flick end time) followed by the
parameters of *every* effect.  An effect is "off" when its parameters hold
their neutral values (zero torque, unit scale, no lag, ...), so one symbolic
model serves every combination of effects: fitting an effect means freeing
its parameters, nothing is rebuilt.

Each effect acts through one of three channels:

``torque``  a term in Euler's equations (rebound, air_drag, toe_friction,
            inertia, gyroscopic_coupling) or a constraint on the rates
            (table_contact);
``sensor``  a transform of the true body rates into gyro readings
            (gyro_scale, gyro_misalignment);
``input``   a transform of the measured force record (force_lag).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.errors import InputError


@dataclass(frozen=True)
class Param:
    """One scalar parameter: name, unit, neutral/default value and bounds."""

    name: str
    unit: str
    default: float
    lower: float
    upper: float
    #: typical magnitude, used to scale the parameter inside optimisers
    scale: float
    description: str = ""


@dataclass(frozen=True)
class Effect:
    """A candidate effect: its name (spec section 5), channel and parameters."""

    name: str
    channel: str  # "torque" | "sensor" | "input"
    description: str
    params: tuple[Param, ...]
    #: models the effect applies to
    models: tuple[str, ...] = ("rigid", "paper")

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


#: Width of the smooth table-contact release switch, s.
CONTACT_SWITCH_WIDTH_S = 1.5e-3

BASE_PARAMS: tuple[Param, ...] = (
    Param("point_x_m", "m", 0.0895, -0.5, 0.5, 0.1, "flick point, body x"),
    Param("point_y_m", "m", 0.0425, -0.2, 0.2, 0.05, "flick point, body y"),
    Param("point_z_m", "m", 0.0, -0.1, 0.1, 0.01, "flick point, body z"),
    Param("dir_x", "1", 0.0, -1.0, 1.0, 1.0, "flick direction, world x (unit vector)"),
    Param("dir_y", "1", 0.0, -1.0, 1.0, 1.0, "flick direction, world y"),
    Param("dir_z", "1", -1.0, -1.0, 1.0, 1.0, "flick direction, world z"),
    Param("inertia_x_kgm2", "kg m^2", 3.6e-4, 1e-7, 10.0, 1e-3, "principal inertia, roll"),
    Param("inertia_y_kgm2", "kg m^2", 2.3e-3, 1e-7, 10.0, 1e-3, "principal inertia, pitch"),
    Param("inertia_z_kgm2", "kg m^2", 2.7e-3, 1e-7, 10.0, 1e-3, "principal inertia, yaw"),
    Param("mass_kg", "kg", 0.3, 1e-3, 100.0, 0.3, "board mass"),
    Param("flick_end_s", "s", 0.054, -10.0, 1e3, 0.1, "time the flick force ends"),
)

EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        Effect(
            "rebound",
            "torque",
            "elastic torque about the roll axis after the flick ends (the deck springs back): "
            "tau_x = torque_Nm * exp(-(t - t_end)/decay_s) for t > t_end",
            (
                Param("rebound.torque_Nm", "N m", 0.0, -0.5, 0.5, 0.01, "initial rebound torque"),
                Param("rebound.decay_s", "s", 0.05, 0.002, 1.0, 0.05, "decay time"),
            ),
        ),
        Effect(
            "table_contact",
            "torque",
            "pitch held by the table edge until the board leaves it at release_s: "
            "the pitch acceleration is gated by a smooth switch",
            (
                Param(
                    "table_contact.release_s", "s", -1.0, -1.0, 100.0, 0.1, "time the board leaves the table"
                ),
            ),
        ),
        Effect(
            "air_drag",
            "torque",
            "aerodynamic torque opposing rotation, quadratic in the rate: tau_i = -c_i w_i |w_i|",
            (
                Param("air_drag.cx_Nms2", "N m s^2", 0.0, 0.0, 1e-2, 1e-5, "roll drag coefficient"),
                Param("air_drag.cy_Nms2", "N m s^2", 0.0, 0.0, 1e-1, 1e-4, "pitch drag coefficient"),
                Param("air_drag.cz_Nms2", "N m s^2", 0.0, 0.0, 1e-1, 1e-4, "yaw drag coefficient"),
            ),
        ),
        Effect(
            "toe_friction",
            "torque",
            "tangential friction at the toe during the flick, mu times the flick force, in the deck "
            "plane perpendicular to the lever arm: tau_z = mu F |r_xy|",
            (Param("toe_friction.mu", "1", 0.0, -1.5, 1.5, 0.1, "signed friction coefficient"),),
        ),
        Effect(
            "inertia",
            "torque",
            "mass distribution differs from the uniform plate: principal inertias scaled",
            (
                Param("inertia.scale_x", "1", 1.0, 0.2, 5.0, 0.1, "roll inertia scale"),
                Param("inertia.scale_y", "1", 1.0, 0.2, 5.0, 0.1, "pitch inertia scale"),
                Param("inertia.scale_z", "1", 1.0, 0.2, 5.0, 0.1, "yaw inertia scale"),
            ),
        ),
        Effect(
            "gyro_scale",
            "sensor",
            "gyroscope scale-factor error: reading = (1 + k_i) w_i",
            (
                Param("gyro_scale.kx", "1", 0.0, -0.2, 0.2, 0.01, "x scale error"),
                Param("gyro_scale.ky", "1", 0.0, -0.2, 0.2, 0.01, "y scale error"),
                Param("gyro_scale.kz", "1", 0.0, -0.2, 0.2, 0.01, "z scale error"),
            ),
        ),
        Effect(
            "gyro_misalignment",
            "sensor",
            "sensor axes rotated relative to the board axes by a small rotation vector: reading = R(rot)^T w",
            (
                Param("gyro_misalignment.rx_rad", "rad", 0.0, -0.2, 0.2, 0.01, "about x"),
                Param("gyro_misalignment.ry_rad", "rad", 0.0, -0.2, 0.2, 0.01, "about y"),
                Param("gyro_misalignment.rz_rad", "rad", 0.0, -0.2, 0.2, 0.01, "about z"),
            ),
        ),
        Effect(
            "force_lag",
            "input",
            "time offset between the force sensor and the IMU clock: force(t) = record(t - lag_s)",
            (Param("force_lag.lag_s", "s", 0.0, -0.05, 0.05, 0.005, "force record delay"),),
        ),
        Effect(
            "gyroscopic_coupling",
            "torque",
            "the w x (I w) term of Euler's equations, which the paper model omits (gain 1 = full)",
            (Param("gyroscopic_coupling.gain", "1", 0.0, 0.0, 2.0, 1.0, "gyroscopic term gain"),),
            models=("paper",),
        ),
    )
}

EFFECT_NAMES: tuple[str, ...] = tuple(EFFECTS)


class ParameterLayout:
    """Names, defaults, bounds and scales of the shared parameter vector ``theta``."""

    def __init__(self) -> None:
        params: list[Param] = list(BASE_PARAMS)
        for effect in EFFECTS.values():
            params.extend(effect.params)
        self.params: tuple[Param, ...] = tuple(params)
        self.names: tuple[str, ...] = tuple(p.name for p in params)
        self.index: dict[str, int] = {n: i for i, n in enumerate(self.names)}
        self.size = len(params)
        self.default = np.array([p.default for p in params], float)
        self.lower = np.array([p.lower for p in params], float)
        self.upper = np.array([p.upper for p in params], float)
        self.scale = np.array([p.scale for p in params], float)

    def __len__(self) -> int:
        return self.size

    def indices(self, names: Iterable[str]) -> list[int]:
        return [self.index[n] for n in names]

    def vector(self, values: dict[str, float] | None = None, base: np.ndarray | None = None) -> np.ndarray:
        """A theta vector: ``base`` (default: neutral) with ``values`` overriding by name."""
        theta = np.array(self.default if base is None else base, float, copy=True)
        for name, value in (values or {}).items():
            if name not in self.index:
                raise InputError(f"unknown model parameter {name!r}")
            theta[self.index[name]] = float(value)
        return theta

    def as_dict(self, theta: Sequence[float], names: Iterable[str] | None = None) -> dict[str, float]:
        names = self.names if names is None else tuple(names)
        return {n: float(theta[self.index[n]]) for n in names}


LAYOUT = ParameterLayout()


def parse_effects(text: str | Sequence[str] | None, model: str = "rigid") -> tuple[str, ...]:
    """Parse ``"a,b"`` (or a sequence) into validated effect names, in order, no repeats."""
    if text is None:
        return ()
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s).strip() for s in text]
    out: list[str] = []
    for name in items:
        if not name:
            continue
        if name not in EFFECTS:
            raise InputError(f"unknown effect {name!r}; known effects: {', '.join(EFFECT_NAMES)}")
        if model not in EFFECTS[name].models:
            raise InputError(f"effect {name!r} applies only to model(s) {', '.join(EFFECTS[name].models)}")
        if name not in out:
            out.append(name)
    return tuple(out)


def effect_param_names(effects: Iterable[str]) -> tuple[str, ...]:
    """All parameter names of the given effects, in layout order."""
    names: list[str] = []
    for e in effects:
        names.extend(EFFECTS[e].param_names)
    return tuple(names)


def typical_values(effect: str, flick_end_s: float) -> dict[str, float]:
    """Plausible 'on' values of an effect for simulation (``simulate --effects``)
    when no fitted values are given: sizes seen on the seed paper's board."""
    table: dict[str, dict[str, float]] = {
        "rebound": {"rebound.torque_Nm": -0.008, "rebound.decay_s": 0.06},
        "table_contact": {"table_contact.release_s": flick_end_s},
        "air_drag": {"air_drag.cx_Nms2": 2e-6, "air_drag.cy_Nms2": 2e-5, "air_drag.cz_Nms2": 2e-5},
        "toe_friction": {"toe_friction.mu": 0.3},
        "inertia": {"inertia.scale_x": 1.3, "inertia.scale_y": 1.0, "inertia.scale_z": 1.0},
        "gyro_scale": {"gyro_scale.kx": 0.02, "gyro_scale.ky": 0.02, "gyro_scale.kz": 0.02},
        "gyro_misalignment": {
            "gyro_misalignment.rx_rad": 0.0,
            "gyro_misalignment.ry_rad": 0.02,
            "gyro_misalignment.rz_rad": 0.02,
        },
        "force_lag": {"force_lag.lag_s": 0.01},
        "gyroscopic_coupling": {"gyroscopic_coupling.gain": 1.0},
    }
    return dict(table[effect])
