"""What an effect is: its parameters and its terms in the one symbolic model.

An `Effect` subclass owns everything about one effect: its parameters
(`Param`: name, unit, neutral value, bounds, scale and typical size), its
description, the models it applies to, its CasADi term on its channel and the
measurements that separate it from its look-alikes.  The model
(`kickflip.dynamics.model`) loops over the registered effects
(`kickflip.dynamics.effects`) and calls their term methods; nothing looks an
effect up by its name.

Channels (an effect overrides the hooks of its channel; the others are identities):

``torque``      a term in Euler's equations: an extra body torque (`Effect.torque_Nm`) or a
                change of the effective principal inertia (`Effect.inertia_kgm2`);
``constraint``  a constraint on the rates: a gate on the body angular acceleration
                (`Effect.angular_accel`);
``sensor``      a transform of the true body rates into gyro readings (`Effect.gyro_reading`),
                in two stages: ``frame`` (rotations of the rate vector into the sensor frame)
                before ``axes`` (errors of each sensor axis);
``input``       a transform of the measured force record: its delay (`Effect.input_delay_s`);
``accelerometer`` a term of the accelerometer's prediction: the specific force at the sensor
                (`Effect.accel_reading`, `Model.specific_force`).  The fits and the diagnosis
                use the gyro rates only, so an effect of this channel is never a diagnosis
                candidate (`kickflip.planner.diagnosis.search.candidates_for`).

Where an effect applies (`Effect.applies_to`): ``"lab"`` (the seed paper's set-up: a plate flicked
off a table with a force sensor) and/or ``"street"`` (a street board in a rider's session).  The
diagnosis takes its candidates from the effects of its setting only, so the lab's candidate list
does not change when street effects are added to the library.

An effect is "off" when its parameters hold their neutral values; the terms
must then vanish (zero torque, unit scale, open gate, no delay), so one model
serves every combination of effects.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import casadi as ca

#: the channels an effect can act through (module docstring)
CHANNELS: tuple[str, ...] = ("torque", "constraint", "sensor", "input", "accelerometer")
#: the settings a recording comes from (`Effect.applies_to`)
SETTINGS: tuple[str, ...] = ("lab", "street")
#: the stages of the sensor channel, applied in this order
SENSOR_STAGES: tuple[str, ...] = ("frame", "axes")


@dataclass(frozen=True)
class Param:
    """One scalar parameter of the shared vector ``theta``.

    Parameters
    ----------
    name : str
        Full name, ``"<effect>.<quantity>_<unit>"`` for an effect parameter.
    unit : str
        Unit (``"1"`` for a dimensionless number).
    default : float
        Neutral value: the effect is off (for a base parameter: its default).
    lower, upper : float
        Bounds of a fit.
    scale : float
        Magnitude used to scale the parameter inside optimisers.
    description : str
        One line.
    typical : float or None
        Plausible "on" value used when an effect is switched on without values
        (``simulate --effects``) and as the first start of a fit; None: the
        neutral value.
    within_fit_window : bool
        A time that a fit bounds by the recording's fit window (outside it the
        parameter has no effect on the data).
    start_scan_s : tuple of float or None
        A time whose fit cost is multimodal: the fit starts from the best of a
        scan of this span (s, relative to the flick end) instead of ``typical``.
    start_scan_whole_flick : bool
        The scan also covers the whole flick, from its start (a contact the
        flick can end at any time after the kick begins).
    """

    name: str
    unit: str
    default: float
    lower: float
    upper: float
    scale: float
    description: str = ""
    typical: float | None = None
    within_fit_window: bool = False
    start_scan_s: tuple[float, float] | None = None
    start_scan_whole_flick: bool = False


class ThetaView:
    """Named read access to a parameter vector (CasADi SX/MX or numpy).

    Parameters
    ----------
    theta : casadi.SX, casadi.MX or numpy.ndarray
        The parameter vector.
    index : Mapping[str, int]
        Position of each parameter name in ``theta`` (`ParameterLayout.index`).
    """

    def __init__(self, theta: Any, index: Mapping[str, int]) -> None:
        self.theta = theta
        self._index = index

    def __getitem__(self, name: str) -> Any:
        """The entry ``name`` of theta."""
        return self.theta[self._index[name]]

    def vector(self, *names: str) -> ca.SX | ca.MX:
        """The entries ``names`` as one column (CasADi ``vertcat``)."""
        return ca.vertcat(*(self[n] for n in names))


@dataclass(frozen=True)
class DynamicsContext:
    """The quantities a term in Euler's equations may use (CasADi SX).

    Attributes
    ----------
    t_s : casadi.SX
        Time, s.
    force_N : casadi.SX
        Flick force magnitude (after the input channel), N.
    omega_rps : casadi.SX
        Body angular velocity (3), rad/s.
    rotation : casadi.SX
        Body-to-world rotation matrix (3 x 3).
    point_m : casadi.SX
        Flick point in the body frame (3), m.
    force_world_N : casadi.SX
        Flick force in the world frame (3), N.
    inertia_kgm2 : casadi.SX
        Effective principal inertia (3), kg m^2 (after the inertia terms).
    theta : ThetaView
        The parameters, by name.
    """

    t_s: ca.SX
    force_N: ca.SX
    omega_rps: ca.SX
    rotation: ca.SX
    point_m: ca.SX
    force_world_N: ca.SX
    inertia_kgm2: ca.SX
    theta: ThetaView

    def with_inertia(self, inertia_kgm2: ca.SX) -> DynamicsContext:
        """The same context with another effective inertia."""
        return replace(self, inertia_kgm2=inertia_kgm2)


@dataclass(frozen=True)
class AccelContext:
    """The quantities an accelerometer term may use (CasADi SX, body frame).

    Attributes
    ----------
    omega_rps : casadi.SX
        Body angular velocity (3), rad/s.
    omega_dot_rps2 : casadi.SX
        Body angular acceleration (3), rad/s^2.
    theta : ThetaView
        The parameters, by name.
    """

    omega_rps: ca.SX
    omega_dot_rps2: ca.SX
    theta: ThetaView


class Effect:
    """A candidate effect: subclass it, set the class attributes, override the hooks of its channel.

    Attributes
    ----------
    name : str
        The effect's name (``docs/interfaces.md``); its parameters are named ``"<name>.*"``.
    channel : str
        One of `CHANNELS`.
    summary : str
        One line: what the effect is (listings such as ``--help``).
    description : str
        What the effect is, with its formula.
    params : tuple of Param
        Its parameters, in the order they take in ``theta``.
    models : tuple of str
        The models it applies to.
    sensor_stage : str
        Sensor channel only: one of `SENSOR_STAGES`.
    onset_at_flick_end : bool
        The term switches on when the flick ends (a fit of it frees the flick end when asked).
    isolated_by : str or None
        The measurement that isolates this effect from any other (removes it or measures it
        alone), named when it is confounded with an effect that has no pair-specific measurement.
    isolation_rank : int
        When both confounded effects have ``isolated_by``, the one with the lower rank is named
        (the library ranks 0 to 3; an effect that does not set it comes after them).
    separated_from : Mapping[str, str]
        The measurement that separates it from a specific look-alike (effect name -> text);
        a pair is given by one of its two effects only.
    forms : Mapping[str, tuple of str]
        Alternative forms of the effect (form name -> the parameters held at their neutral
        values in that form), simplest first; empty for an effect of one form.  A fit of the
        effect tries its forms and keeps the one the data support (`planner.fit.forms`); the
        effect keeps its one name whichever form is fitted.
    applies_to : tuple of str
        The settings (`SETTINGS`) whose recordings it is a diagnosis candidate for.
    candidate : bool
        A cause the diagnosis looks for (default); False for a rider's input that the planner
        chooses (the scoop), which is simulated and can be fitted but is never a candidate cause.
    """

    name: ClassVar[str]
    channel: ClassVar[str]
    summary: ClassVar[str]
    description: ClassVar[str]
    params: ClassVar[tuple[Param, ...]]
    models: ClassVar[tuple[str, ...]] = ("rigid", "paper")
    sensor_stage: ClassVar[str] = "axes"
    onset_at_flick_end: ClassVar[bool] = False
    isolated_by: ClassVar[str | None] = None
    isolation_rank: ClassVar[int] = 10
    separated_from: ClassVar[Mapping[str, str]] = {}
    forms: ClassVar[Mapping[str, tuple[str, ...]]] = {}
    applies_to: ClassVar[tuple[str, ...]] = ("lab",)
    candidate: ClassVar[bool] = True

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    @property
    def param_names(self) -> tuple[str, ...]:
        """The full names of its parameters, in ``theta`` order."""
        return tuple(p.name for p in self.params)

    def typical_values(self, flick_end_s: float) -> dict[str, float]:
        """Plausible "on" values (name -> value) for a flick ending at ``flick_end_s``.

        Parameters
        ----------
        flick_end_s : float
            Time the flick force ends, s (effects timed by the flick override this method).

        Returns
        -------
        dict
            Every parameter's `Param.typical` (its neutral value when None).
        """
        return {p.name: float(p.default if p.typical is None else p.typical) for p in self.params}

    def form_of(self, values: Mapping[str, float]) -> str:
        """The form (`forms`) of fitted ``values`` (name -> value): the first form whose held
        parameters all sit at their neutral values; ``""`` for an effect of one form."""
        neutral = {p.name: p.default for p in self.params}
        for form, held in self.forms.items():
            if all(abs(float(values.get(n, neutral[n])) - neutral[n]) <= 1e-12 for n in held):
                return form
        return ""

    def describe_form(self, values: Mapping[str, float]) -> str:
        """The form of fitted ``values`` in words with its sizes (e.g. ``"ringing, 38 Hz, decay
        12 1/s"``); ``""`` for an effect of one form."""
        return self.form_of(values)

    def form_starts(self, form: str, values: Mapping[str, float], residual: Any) -> list[dict[str, float]]:
        """Starting values of a fit in ``form`` (one of `forms`, not the simplest) from the fit of
        the simplest form: its fitted ``values`` and ``residual`` (`planner.fit.forms.OnsetResidual`,
        what that fit leaves on the effect's axis after its onset); empty when the residual gives
        no reason to try the form.  The default: no starts (a form is tried only when asked)."""
        return []

    def form_admissible(self, form: str, values: Mapping[str, float], span_s: float) -> bool:
        """Whether fitted ``values`` are the richer ``form`` in earnest over a recording whose effect
        acts for ``span_s`` seconds (a fit of a ringing form that ends without an oscillation is
        another shape, not that form).  The default: always."""
        return True

    # -------------------------------------------------------------- the channel hooks
    def inertia_kgm2(self, ctx: DynamicsContext, inertia_kgm2: ca.SX) -> ca.SX:
        """Torque channel: the effective principal inertia (3) given the inertia so far."""
        return inertia_kgm2

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX | None:
        """Torque channel: an extra body torque (3), N m; None for no term."""
        return None

    def angular_accel(self, ctx: DynamicsContext, omega_dot: ca.SX) -> ca.SX:
        """Constraint channel: the body angular acceleration (3) after this constraint, rad/s^2."""
        return omega_dot

    def gyro_reading(self, rates: ca.SX, theta: ThetaView) -> ca.SX:
        """Sensor channel: the rates (3) after this stage of the sensor, rad/s."""
        return rates

    def input_delay_s(self, theta: ThetaView) -> Any:
        """Input channel: the delay of the force record behind the IMU clock, s; None for none."""
        return None

    def accel_reading(self, ctx: AccelContext, specific_force_mps2: ca.SX) -> ca.SX:
        """Accelerometer channel: the specific force (3, body frame, m/s^2) after this term."""
        return specific_force_mps2
