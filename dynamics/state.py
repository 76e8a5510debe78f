"""A model's state vector: named slices and the form of its attitude.

Every model's state is ``[attitude, body rates (p, q, r) rad/s, position (world, m),
velocity (world, m/s)]``; the attitude is a quaternion (w, x, y, z) body to world
(model ``rigid``) or the ZYX Euler angles roll, pitch, yaw in rad (model ``paper``).
`StateLayout` holds the slices (`dynamics.layout.VariableLayout`) and the
`AttitudeForm`, which knows what differs between the two attitudes: the state from
Euler angles, Euler angles from states, the attitude integrated from measured rates,
and the smooth roll and pitch measures the planner optimises.  Callers ask the
model's layout (``get_model(name).layout``) instead of testing the model's name.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.rotations import (
    euler_to_quat,
    quat_from_rotvec,
    quat_multiply,
    quat_to_euler_unwrapped_deg,
)


class AttitudeForm(ABC):
    """How a model stores its attitude, and what callers need to know of it."""

    #: ``"quaternion"`` or ``"euler"``
    kind: str
    #: the names of the attitude's state entries
    names: tuple[str, ...]
    #: largest |pitch| a pitch measure stands for, deg (sin pitch is flat at 90 deg)
    measure_limit_deg: float

    @property
    def size(self) -> int:
        return len(self.names)

    @abstractmethod
    def from_euler(self, roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
        """The attitude of ZYX Euler angles (numpy)."""

    @abstractmethod
    def euler_deg(self, attitude: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """ZYX Euler angles (N, 3) in degrees, roll and yaw unwrapped, of attitudes (N, size) whose
        unit quaternions (the model's ``quat``) are ``quat`` (N, 4)."""

    @abstractmethod
    def integrate_rates(self, attitude0: np.ndarray, rates_rps: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
        """Attitudes (K, size) after each interval, from ``attitude0`` turned by the body rates
        ``rates_rps`` (K, 3; the rate over each interval) for ``dt_s`` (K,) as the model's kinematics
        integrate them (numpy)."""

    def renormalised(self, attitude: Any) -> Any:
        """The attitude after an integration step, projected back onto its manifold (CasADi)."""
        return attitude

    @abstractmethod
    def pitch_measure(self, attitude: Any) -> Any:
        """A smooth measure of pitch, monotone in it (CasADi; unclipped)."""

    def clip_measure(self, measure: Any) -> Any:
        """The pitch measure limited to its valid range (CasADi)."""
        return measure

    @abstractmethod
    def measure_to_pitch(self, measure: Any) -> Any:
        """Pitch in rad of a (clipped) pitch measure (CasADi)."""

    @abstractmethod
    def measure_to_deg(self, measure: np.ndarray) -> np.ndarray:
        """Pitch in degrees of pitch measures (numpy)."""

    @abstractmethod
    def deg_to_measure(self, pitch_deg: Any) -> Any:
        """The pitch measure of a pitch in degrees (numpy)."""

    @abstractmethod
    def roll_parts(self, attitude: Any) -> tuple[Any, Any]:
        """Two smooth functions of the attitude that give its roll (CasADi): see `unwrap_roll`."""

    @abstractmethod
    def heading_parts(self, attitude: Any) -> tuple[Any, Any]:
        """Two smooth functions of the attitude that give its heading (the ZYX yaw: where the nose
        points) as `roll_parts` give the roll; `unwrap_roll` and `roll_gradient` take either pair."""

    @abstractmethod
    def unwrap_roll(self, a: Any, b: Any) -> Any:
        """The unwrapped roll (1 x K, rad) along a trajectory from its `roll_parts` rows ``a``, ``b``
        (or the unwrapped heading from its `heading_parts`)."""

    @abstractmethod
    def roll_gradient(self, a: Any, b: Any, da: Any, db: Any) -> Any:
        """The gradient (d x K) of the unwrapped roll from the `roll_parts` ``a``, ``b`` (1 x K) and
        their gradients ``da``, ``db`` (d x K)."""


class Quaternion(AttitudeForm):
    """Unit quaternion ``(w, x, y, z)``, body to world; renormalised after each step.

    Pitch measure ``sin(pitch) = 2 (w y - x z)``; roll ``atan2(s, c)`` with ``s = 2 (w x + y z)``,
    ``c = 1 - 2 (x^2 + y^2)``, unwrapped by summing the angle of ``(s1 + i c1)`` relative to
    ``(s0 + i c0)`` from knot to knot (smooth while one step turns the board by less than 180 deg).
    """

    kind = "quaternion"
    names = ("qw", "qx", "qy", "qz")
    measure_limit_deg = 89.0

    def from_euler(self, roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
        # the formula of `dynamics.model.euler_to_quat_sx`, in numpy (a CasADi Function per call is slow)
        return [float(v) for v in euler_to_quat(roll_rad, pitch_rad, yaw_rad)]

    def euler_deg(self, attitude: np.ndarray, quat: np.ndarray) -> np.ndarray:
        return quat_to_euler_unwrapped_deg(quat)

    def integrate_rates(self, attitude0: np.ndarray, rates_rps: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
        q = np.asarray(attitude0, float).copy()
        qs = []
        for k in range(len(dt_s)):  # a few hundred samples: a numpy quaternion chain, not a hot path
            q = quat_multiply(q, quat_from_rotvec(rates_rps[k] * dt_s[k]))
            qs.append(q)
        return np.asarray(qs).reshape(len(dt_s), 4)

    def renormalised(self, attitude: Any) -> Any:
        return attitude / ca.norm_2(attitude)

    def pitch_measure(self, attitude: Any) -> Any:
        w, qx, qy, qz = (attitude[i, :] for i in range(4))
        return 2 * (w * qy - qx * qz)

    def clip_measure(self, measure: Any) -> Any:
        return ca.fmin(1.0, ca.fmax(-1.0, measure))

    def measure_to_pitch(self, measure: Any) -> Any:
        return ca.asin(measure)

    def measure_to_deg(self, measure: np.ndarray) -> np.ndarray:
        return np.degrees(np.arcsin(np.clip(np.asarray(measure, float), -1, 1)))

    def deg_to_measure(self, pitch_deg: Any) -> Any:
        return (
            np.sin(np.radians(pitch_deg))
            if isinstance(pitch_deg, np.ndarray)
            else math.sin(math.radians(pitch_deg))
        )

    def roll_parts(self, attitude: Any) -> tuple[Any, Any]:
        w, qx, qy, qz = (attitude[i, :] for i in range(4))
        return 2 * (w * qx + qy * qz), 1 - 2 * (qx**2 + qy**2)

    def heading_parts(self, attitude: Any) -> tuple[Any, Any]:
        w, qx, qy, qz = (attitude[i, :] for i in range(4))
        return 2 * (w * qz + qx * qy), 1 - 2 * (qy**2 + qz**2)

    def unwrap_roll(self, a: Any, b: Any) -> Any:
        s0, c0, s1, c1 = a[:, :-1], b[:, :-1], a[:, 1:], b[:, 1:]
        ds = ca.atan2(s1 * c0 - c1 * s0, c1 * c0 + s1 * s0)
        roll0 = ca.atan2(a[0, 0], b[0, 0])
        return ca.horzcat(roll0, roll0 + ca.cumsum(ds, 1))

    def roll_gradient(self, a: Any, b: Any, da: Any, db: Any) -> Any:
        nd = da.shape[0]
        r2 = a**2 + b**2
        cd, sd, rd = (ca.repmat(v, nd, 1) for v in (b, a, r2))
        return (da * cd - db * sd) / rd


class EulerAngles(AttitudeForm):
    """ZYX Euler angles roll, pitch, yaw (rad), integrated as they are: the roll is already
    unwrapped and the pitch is its own measure."""

    kind = "euler"
    names = ("roll", "pitch", "yaw")
    measure_limit_deg = math.inf

    def from_euler(self, roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
        return [roll_rad, pitch_rad, yaw_rad]

    def euler_deg(self, attitude: np.ndarray, quat: np.ndarray) -> np.ndarray:
        return np.degrees(attitude)

    def integrate_rates(self, attitude0: np.ndarray, rates_rps: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
        # the paper model's kinematics: body rates integrated as Euler-angle rates
        return np.asarray(attitude0, float)[None, :] + np.cumsum(rates_rps * dt_s[:, None], axis=0)

    def pitch_measure(self, attitude: Any) -> Any:
        return attitude[1, :]

    def measure_to_pitch(self, measure: Any) -> Any:
        return measure

    def measure_to_deg(self, measure: np.ndarray) -> np.ndarray:
        return np.degrees(np.asarray(measure, float))

    def deg_to_measure(self, pitch_deg: Any) -> Any:
        return np.radians(pitch_deg) if isinstance(pitch_deg, np.ndarray) else math.radians(pitch_deg)

    def roll_parts(self, attitude: Any) -> tuple[Any, Any]:
        return attitude[0, :], 0

    def heading_parts(self, attitude: Any) -> tuple[Any, Any]:
        return attitude[2, :], 0

    def unwrap_roll(self, a: Any, b: Any) -> Any:
        return a

    def roll_gradient(self, a: Any, b: Any, da: Any, db: Any) -> Any:
        return da


QUATERNION = Quaternion()
EULER_ANGLES = EulerAngles()
_TAIL = (
    ("rates", ("p", "q", "r")),
    ("position", ("pos_x", "pos_y", "pos_z")),
    ("velocity", ("vel_x", "vel_y", "vel_z")),
)


def _part(name: str) -> property:
    """The slice of a part of the state (`StateLayout.vector`'s field ``name``)."""
    return property(lambda self: self.vector[name], doc=f"The slice of the {name} entries.")


@dataclass(frozen=True)
class StateLayout:
    """The state vector of a model: ``attitude`` (the `AttitudeForm`'s entries), ``rates``,
    ``position``, ``velocity``, as named slices of one `VariableLayout` (``vector``).

    The rotational states (attitude and rates) come first: the rotation never depends on the
    position and velocity, so the fit carries only ``rotational``."""

    form: AttitudeForm
    vector: VariableLayout = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "vector", VariableLayout.of(("attitude", self.form.names), *_TAIL))
        assert self.attitude.start == 0 and self.rates.start == self.attitude.stop  # `rotational`

    @property
    def nx(self) -> int:
        return self.vector.size

    @property
    def names(self) -> tuple[str, ...]:
        """One name per state entry."""
        return self.vector.labels()

    attitude = _part("attitude")
    rates = _part("rates")
    position = _part("position")
    velocity = _part("velocity")

    @property
    def rotational(self) -> slice:
        """Attitude and rates (the first entries)."""
        return slice(0, self.rates.stop)

    @property
    def n_rotational(self) -> int:
        return self.rates.stop

    def attitude_of(self, xs: np.ndarray) -> np.ndarray:
        """The attitude entries of states (..., nx)."""
        return np.asarray(xs)[..., self.attitude]

    def rates_of(self, xs: np.ndarray) -> np.ndarray:
        """The body rates (..., 3), rad/s, of states (..., nx)."""
        return np.asarray(xs)[..., self.rates]

    def state(
        self,
        attitude: Any,
        rates: Any = (0.0, 0.0, 0.0),
        position: Any = (0.0, 0.0, 0.0),
        velocity: Any = (0.0, 0.0, 0.0),
    ) -> np.ndarray:
        """The state vector (nx,) of its parts (rates, position, velocity default to zero)."""
        return self.vector.pack(attitude=attitude, rates=rates, position=position, velocity=velocity)

    def join(self, **parts: Any) -> Any:
        """The CasADi state (or its derivative) of its parts: ``attitude``, ``rates``, ``position``,
        ``velocity``."""
        return self.vector.join(**parts)

    def with_attitude(self, x: Any, attitude: Any) -> Any:
        """The CasADi state ``x`` with its attitude entries replaced."""
        a = self.attitude
        return ca.vertcat(x[: a.start], attitude, x[a.stop :])


RIGID_STATE = StateLayout(QUATERNION)
PAPER_STATE = StateLayout(EULER_ANGLES)
