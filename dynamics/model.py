"""The symbolic rigid-body models, built once in CasADi (SX Functions).

Two models share one parameter vector (`dynamics.effects.LAYOUT`) and one
integrator:

``rigid``  the physics of spec section 2.  State (13):
           ``x = [q (w, x, y, z) body-to-world, omega (p, q, r) body rad/s,
           position (world, m), velocity (world, m/s)]``.
           Euler's equations with the gyroscopic term,
           ``I omega_dot = tau - omega x (I omega)``, quaternion kinematics
           ``q_dot = q (x) (0, omega) / 2``.
``paper``  the seed paper's simplified model.  State (12):
           ``x = [roll, pitch, yaw (rad), omega (rad/s), position, velocity]``.
           Per-axis ``alpha = tau / I`` (no gyroscopic term unless the effect
           ``gyroscopic_coupling`` gives it a gain) and body rates integrated
           as Euler-angle rates.

The effect terms come from the registered effects (`kickflip.dynamics.effects`):
each model loops over the effects that apply to it and adds their terms
(inertia, torques, rate constraints, sensor stages); a model is built once per
effect registry.

The flick is a force of magnitude ``F`` (input, N) along the world-frame unit
vector ``u`` (theta) at the body-frame point ``r`` (theta); body torque
``tau = r x (R^T F u)``.  Gravity acts at the centre of mass: no torque.

Every model exposes the same Functions:

``ode(x, F, t, theta) -> xdot``
``step(x, F0, Fm, F1, t0, h, theta) -> x_next``  (classic RK4; F and t at t0, t0+h/2, t0+h,
                                               one-sided at the step's ends)
``gyro(x, theta) -> rates``  body rates as the gyro reads them (sensor effects), rad/s
``quat(x) -> q``  attitude quaternion, body to world
``accel(x, F, t, theta) -> (omega_dot, a_com)``  body angular acceleration and
world acceleration of the centre of mass (for accelerometer synthesis).
``specific_force(x, F, t, theta) -> f``  what the accelerometer reads (body frame, m/s^2): the
specific force of the centre of mass ``R^T (a_com - g)`` after the accelerometer effects
(`kickflip.dynamics.effect.Effect.accel_reading`: the lever arm).  The fits use the gyro rates
only; this is the accelerometer's prediction for simulation and tests.

and its state layout (`dynamics.state.StateLayout`: named slices of the state, and the
attitude's form), so callers never need the model's name to read a state.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from kickflip.dynamics.effect import SENSOR_STAGES, AccelContext, DynamicsContext
from kickflip.dynamics.effects import LAYOUT, registry, registry_cache
from kickflip.dynamics.state import PAPER_STATE, RIGID_STATE, StateLayout

GRAVITY_MPS2 = 9.80665
MODEL_NAMES = ("rigid", "paper")
#: one-sided limits at a step's ends: times t0 + eps h and t0 + h - eps h (as in step_forces)
ONE_SIDED_EPS = 1e-7


def quat_to_rotmat(q: ca.SX) -> ca.SX:
    """Body-to-world rotation matrix of a (unit) quaternion ``(w, x, y, z)``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def euler_to_rotmat(roll: ca.SX, pitch: ca.SX, yaw: ca.SX) -> ca.SX:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (seed paper equations 1-3)."""
    cr, sr = ca.cos(roll), ca.sin(roll)
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    rz = ca.vertcat(ca.horzcat(cy, -sy, 0), ca.horzcat(sy, cy, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cp, 0, sp), ca.horzcat(0, 1, 0), ca.horzcat(-sp, 0, cp))
    rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, cr, -sr), ca.horzcat(0, sr, cr))
    return rz @ ry @ rx


def euler_to_quat_sx(roll: ca.SX, pitch: ca.SX, yaw: ca.SX) -> ca.SX:
    cr, sr = ca.cos(roll / 2), ca.sin(roll / 2)
    cp, sp = ca.cos(pitch / 2), ca.sin(pitch / 2)
    cy, sy = ca.cos(yaw / 2), ca.sin(yaw / 2)
    return ca.vertcat(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _omega_dot(
    R: ca.SX, omega: ca.SX, F: ca.SX, t: ca.SX, theta: ca.SX, model: str, gyroscopic: bool
) -> tuple[ca.SX, ca.SX]:
    """Body angular acceleration and world acceleration of the centre of mass.

    The flick torque ``r x (R^T F u)`` and, if ``gyroscopic``, the full ``omega x (I omega)`` term,
    then the terms of every registered effect of ``model`` (`kickflip.dynamics.effect.Effect`):
    effective inertia, extra torques, constraints on the rates, in registry order."""
    th = LAYOUT.view(theta)
    effects = registry().for_model(model)
    r = th.vector("point_x_m", "point_y_m", "point_z_m")
    u = th.vector("dir_x", "dir_y", "dir_z")
    f_world = F * u
    tau = ca.cross(r, R.T @ f_world)
    inertia = th.vector("inertia_x_kgm2", "inertia_y_kgm2", "inertia_z_kgm2")
    ctx = DynamicsContext(t, F, omega, R, r, f_world, inertia, th)
    for e in effects:
        inertia = e.inertia_kgm2(ctx, inertia)
    ctx = ctx.with_inertia(inertia)
    for e in effects:
        term = e.torque_Nm(ctx)
        if term is not None:
            tau = tau + term
    if gyroscopic:
        tau = tau - ca.cross(omega, inertia * omega)
    wdot = tau / inertia
    for e in effects:
        wdot = e.angular_accel(ctx, wdot)
    a_com = f_world / th["mass_kg"] + ca.DM([0.0, 0.0, -GRAVITY_MPS2])
    return wdot, a_com


def _gyro_reading(omega: ca.SX, theta: ca.SX, model: str) -> ca.SX:
    """The rates as the gyro reads them: the sensor effects of ``model``, stage by stage."""
    th = LAYOUT.view(theta)
    sensors = [e for e in registry().for_model(model) if e.channel == "sensor"]
    rates = omega
    for stage in SENSOR_STAGES:
        for e in sensors:
            if e.sensor_stage == stage:
                rates = e.gyro_reading(rates, th)
    return rates


def _accel_reading(R: ca.SX, omega: ca.SX, wdot: ca.SX, a_com: ca.SX, theta: ca.SX, model: str) -> ca.SX:
    """The specific force the accelerometer reads (body frame, m/s^2): ``R^T (a_com - g)`` at the
    centre of mass, then the accelerometer effects of ``model`` in registry order."""
    th = LAYOUT.view(theta)
    f = R.T @ (a_com - ca.DM([0.0, 0.0, -GRAVITY_MPS2]))
    ctx = AccelContext(omega, wdot, th)
    for e in registry().for_model(model):
        if e.channel == "accelerometer":
            f = e.accel_reading(ctx, f)
    return f


def _specific_force_function(R: ca.SX, omega, wdot, a_com, x, F, t, theta, model: str) -> ca.Function:
    f = _accel_reading(R, omega, wdot, a_com, theta, model)
    return ca.Function("specific_force", [x, F, t, theta], [f], ["x", "F", "t", "theta"], ["f"])


@dataclass(frozen=True)
class Model:
    """One symbolic model and its CasADi Functions (see module docstring)."""

    name: str
    layout: StateLayout
    ode: ca.Function
    step: ca.Function
    gyro: ca.Function
    quat: ca.Function
    accel: ca.Function
    specific_force: ca.Function

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.layout.nx

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.layout.names

    def initial_state(self, roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
        """At rest (omega = 0, at the origin) in the given ZYX attitude."""
        attitude = self.layout.form.from_euler(roll_rad, pitch_rad, yaw_rad)
        return [float(v) for v in self.layout.state(attitude)]

    def attitude_to_euler_deg(self, xs: np.ndarray, quat: np.ndarray | None = None) -> np.ndarray:
        """ZYX Euler angles (N, 3) in degrees, roll and yaw unwrapped, of states ``xs`` (N, nx);
        ``quat`` (N, 4): their quaternions from `quat` when already computed."""
        xs = np.asarray(xs, float)
        if quat is None:
            quat = np.asarray(self.quat.map(len(xs))(xs.T)).T
        return self.layout.form.euler_deg(self.layout.attitude_of(xs), quat)


def rk4_step(ode: ca.Function, layout: StateLayout) -> ca.Function:
    """One RK4 step of ``ode(x, F, t, theta)`` with the force at the step's start, middle and end:
    ``step(x, F0, Fm, F1, t0, h, theta) -> x_next`` (the attitude renormalised)."""
    x = ca.SX.sym("x", layout.nx)
    f0, fm, f1 = ca.SX.sym("F0"), ca.SX.sym("Fm"), ca.SX.sym("F1")
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    theta = ca.SX.sym("theta", LAYOUT.size)
    # Time-switched terms (the rebound torque starts at flick_end_s, a grid knot) are evaluated
    # one-sided at the step's ends, like the force (see integrators.step_forces): a step ending
    # at the switch sees it off, the next step sees it on, and RK4 keeps its fourth order.
    eps = ONE_SIDED_EPS * h
    k1 = ode(x, f0, t0 + eps, theta)
    k2 = ode(x + h / 2 * k1, fm, t0 + h / 2, theta)
    k3 = ode(x + h / 2 * k2, fm, t0 + h / 2, theta)
    k4 = ode(x + h * k3, f1, t0 + h - eps, theta)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xn = layout.with_attitude(xn, layout.form.renormalised(xn[layout.attitude]))
    return ca.Function(
        "step", [x, f0, fm, f1, t0, h, theta], [xn], ["x", "F0", "Fm", "F1", "t0", "h", "theta"], ["xn"]
    )


def _build_rigid() -> Model:
    lay = RIGID_STATE
    x = ca.SX.sym("x", lay.nx)
    F, t = ca.SX.sym("F"), ca.SX.sym("t")
    theta = ca.SX.sym("theta", LAYOUT.size)
    q, omega, vel = x[lay.attitude], x[lay.rates], x[lay.velocity]
    R = quat_to_rotmat(q)
    wdot, a_com = _omega_dot(R, omega, F, t, theta, "rigid", gyroscopic=True)
    w, qx, qy, qz = q[0], q[1], q[2], q[3]
    p, qq, rr = omega[0], omega[1], omega[2]
    qdot = 0.5 * ca.vertcat(
        -qx * p - qy * qq - qz * rr,
        w * p + qy * rr - qz * qq,
        w * qq - qx * rr + qz * p,
        w * rr + qx * qq - qy * p,
    )
    xdot = lay.join(attitude=qdot, rates=wdot, position=vel, velocity=a_com)
    rates = _gyro_reading(omega, theta, "rigid")
    ode = ca.Function("ode_rigid", [x, F, t, theta], [xdot], ["x", "F", "t", "theta"], ["xdot"])
    return Model(
        name="rigid",
        layout=lay,
        ode=ode,
        step=rk4_step(ode, lay),
        gyro=ca.Function("gyro", [x, theta], [rates], ["x", "theta"], ["rates"]),
        quat=ca.Function("quat", [x], [q / ca.norm_2(q)], ["x"], ["q"]),
        accel=ca.Function(
            "accel", [x, F, t, theta], [wdot, a_com], ["x", "F", "t", "theta"], ["wdot", "a_com"]
        ),
        specific_force=_specific_force_function(R, omega, wdot, a_com, x, F, t, theta, "rigid"),
    )


def _build_paper() -> Model:
    lay = PAPER_STATE
    x = ca.SX.sym("x", lay.nx)
    F, t = ca.SX.sym("F"), ca.SX.sym("t")
    theta = ca.SX.sym("theta", LAYOUT.size)
    ang, omega, vel = x[lay.attitude], x[lay.rates], x[lay.velocity]
    R = euler_to_rotmat(ang[0], ang[1], ang[2])
    # no gyroscopic term unless the effect gyroscopic_coupling gives it a gain
    wdot, a_com = _omega_dot(R, omega, F, t, theta, "paper", gyroscopic=False)
    # the paper's kinematics: body rates integrated as Euler-angle rates
    xdot = lay.join(attitude=omega, rates=wdot, position=vel, velocity=a_com)
    rates = _gyro_reading(omega, theta, "paper")
    ode = ca.Function("ode_paper", [x, F, t, theta], [xdot], ["x", "F", "t", "theta"], ["xdot"])
    return Model(
        name="paper",
        layout=lay,
        ode=ode,
        step=rk4_step(ode, lay),
        gyro=ca.Function("gyro", [x, theta], [rates], ["x", "theta"], ["rates"]),
        quat=ca.Function("quat", [x], [euler_to_quat_sx(ang[0], ang[1], ang[2])], ["x"], ["q"]),
        accel=ca.Function(
            "accel", [x, F, t, theta], [wdot, a_com], ["x", "F", "t", "theta"], ["wdot", "a_com"]
        ),
        specific_force=_specific_force_function(R, omega, wdot, a_com, x, F, t, theta, "paper"),
    )


@registry_cache(maxsize=8)
def get_model(name: str) -> Model:
    """The model ``rigid`` or ``paper``, built once per process and effect registry."""
    if name == "rigid":
        return _build_rigid()
    if name == "paper":
        return _build_paper()
    from kickflip.dynamics.errors import InputError

    raise InputError(f"unknown model {name!r}; choose from {', '.join(MODEL_NAMES)}")
