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

and its state layout (`dynamics.state.StateLayout`: named slices of the state, and the
attitude's form), so callers never need the model's name to read a state.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from kickflip.dynamics.effects import CONTACT_SWITCH_WIDTH_S, LAYOUT
from kickflip.dynamics.state import PAPER_STATE, RIGID_STATE, StateLayout

GRAVITY_MPS2 = 9.80665
MODEL_NAMES = ("rigid", "paper")
#: one-sided limits at a step's ends: times t0 + eps h and t0 + h - eps h (as in step_forces)
ONE_SIDED_EPS = 1e-7


def _p(theta: ca.SX, name: str) -> ca.SX:
    return theta[LAYOUT.index[name]]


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


def rotvec_to_rotmat(v: ca.SX) -> ca.SX:
    """Rotation matrix of a rotation vector (Rodrigues; smooth at zero)."""
    th2 = ca.dot(v, v) + 1e-30
    th = ca.sqrt(th2)
    k = ca.skew(v)
    a = ca.if_else(th > 1e-6, ca.sin(th) / th, 1 - th2 / 6)
    b = ca.if_else(th > 1e-6, (1 - ca.cos(th)) / th2, 0.5 - th2 / 24)
    return ca.SX.eye(3) + a * k + b * (k @ k)


def _torques(R: ca.SX, omega: ca.SX, F: ca.SX, t: ca.SX, theta: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """External body torque, effective inertia and the world flick force."""
    r = ca.vertcat(_p(theta, "point_x_m"), _p(theta, "point_y_m"), _p(theta, "point_z_m"))
    u = ca.vertcat(_p(theta, "dir_x"), _p(theta, "dir_y"), _p(theta, "dir_z"))
    f_world = F * u
    f_body = R.T @ f_world
    tau = ca.cross(r, f_body)

    # rebound: decaying roll torque once the flick has ended
    t_end = _p(theta, "flick_end_s")
    amp = _p(theta, "rebound.torque_Nm")
    decay = _p(theta, "rebound.decay_s")
    tau_rebound = ca.if_else(t >= t_end, amp * ca.exp(-(t - t_end) / decay), 0)

    # toe friction: tangential in the deck plane, perpendicular to the lever arm
    mu = _p(theta, "toe_friction.mu")
    arm = ca.sqrt(r[0] ** 2 + r[1] ** 2 + 1e-12)
    tau_friction = mu * F * arm

    # air drag, quadratic in the rate (smooth |w| for differentiability)
    c = ca.vertcat(
        _p(theta, "air_drag.cx_Nms2"), _p(theta, "air_drag.cy_Nms2"), _p(theta, "air_drag.cz_Nms2")
    )
    absw = ca.sqrt(omega**2 + 1e-8)
    tau_drag = -c * omega * absw

    tau = tau + ca.vertcat(tau_rebound, 0, tau_friction) + tau_drag
    inertia = ca.vertcat(
        _p(theta, "inertia_x_kgm2") * _p(theta, "inertia.scale_x"),
        _p(theta, "inertia_y_kgm2") * _p(theta, "inertia.scale_y"),
        _p(theta, "inertia_z_kgm2") * _p(theta, "inertia.scale_z"),
    )
    return tau, inertia, f_world


def _contact_gate(t: ca.SX, theta: ca.SX) -> ca.SX:
    """0 while the table edge holds pitch, 1 once the board has left it."""
    release = _p(theta, "table_contact.release_s")
    return 0.5 * (1 + ca.tanh((t - release) / CONTACT_SWITCH_WIDTH_S))


def _omega_dot(
    R: ca.SX, omega: ca.SX, F: ca.SX, t: ca.SX, theta: ca.SX, gyro_gain: ca.SX
) -> tuple[ca.SX, ca.SX]:
    tau, inertia, f_world = _torques(R, omega, F, t, theta)
    i_omega = inertia * omega
    wdot = (tau - gyro_gain * ca.cross(omega, i_omega)) / inertia
    gate = _contact_gate(t, theta)
    wdot = ca.vertcat(wdot[0], gate * wdot[1], wdot[2])
    a_com = f_world / _p(theta, "mass_kg") + ca.DM([0.0, 0.0, -GRAVITY_MPS2])
    return wdot, a_com


def _gyro_reading(omega: ca.SX, theta: ca.SX) -> ca.SX:
    scale = 1 + ca.vertcat(_p(theta, "gyro_scale.kx"), _p(theta, "gyro_scale.ky"), _p(theta, "gyro_scale.kz"))
    rot = ca.vertcat(
        _p(theta, "gyro_misalignment.rx_rad"),
        _p(theta, "gyro_misalignment.ry_rad"),
        _p(theta, "gyro_misalignment.rz_rad"),
    )
    # the sensor frame is the body frame rotated by rot: readings are R(rot)^T omega
    return scale * (rotvec_to_rotmat(rot).T @ omega)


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


def _rk4(ode: ca.Function, layout: StateLayout) -> ca.Function:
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
    wdot, a_com = _omega_dot(R, omega, F, t, theta, gyro_gain=ca.SX(1.0))
    w, qx, qy, qz = q[0], q[1], q[2], q[3]
    p, qq, rr = omega[0], omega[1], omega[2]
    qdot = 0.5 * ca.vertcat(
        -qx * p - qy * qq - qz * rr,
        w * p + qy * rr - qz * qq,
        w * qq - qx * rr + qz * p,
        w * rr + qx * qq - qy * p,
    )
    xdot = lay.join(attitude=qdot, rates=wdot, position=vel, velocity=a_com)
    ode = ca.Function("ode_rigid", [x, F, t, theta], [xdot], ["x", "F", "t", "theta"], ["xdot"])
    return Model(
        name="rigid",
        layout=lay,
        ode=ode,
        step=_rk4(ode, lay),
        gyro=ca.Function("gyro", [x, theta], [_gyro_reading(omega, theta)], ["x", "theta"], ["rates"]),
        quat=ca.Function("quat", [x], [q / ca.norm_2(q)], ["x"], ["q"]),
        accel=ca.Function(
            "accel", [x, F, t, theta], [wdot, a_com], ["x", "F", "t", "theta"], ["wdot", "a_com"]
        ),
    )


def _build_paper() -> Model:
    lay = PAPER_STATE
    x = ca.SX.sym("x", lay.nx)
    F, t = ca.SX.sym("F"), ca.SX.sym("t")
    theta = ca.SX.sym("theta", LAYOUT.size)
    ang, omega, vel = x[lay.attitude], x[lay.rates], x[lay.velocity]
    R = euler_to_rotmat(ang[0], ang[1], ang[2])
    gain = _p(theta, "gyroscopic_coupling.gain")
    wdot, a_com = _omega_dot(R, omega, F, t, theta, gyro_gain=gain)
    # the paper's kinematics: body rates integrated as Euler-angle rates
    xdot = lay.join(attitude=omega, rates=wdot, position=vel, velocity=a_com)
    ode = ca.Function("ode_paper", [x, F, t, theta], [xdot], ["x", "F", "t", "theta"], ["xdot"])
    return Model(
        name="paper",
        layout=lay,
        ode=ode,
        step=_rk4(ode, lay),
        gyro=ca.Function("gyro", [x, theta], [_gyro_reading(omega, theta)], ["x", "theta"], ["rates"]),
        quat=ca.Function("quat", [x], [euler_to_quat_sx(ang[0], ang[1], ang[2])], ["x"], ["q"]),
        accel=ca.Function(
            "accel", [x, F, t, theta], [wdot, a_com], ["x", "F", "t", "theta"], ["wdot", "a_com"]
        ),
    )


@cache
def get_model(name: str) -> Model:
    """The model ``rigid`` or ``paper``, built once per process."""
    if name == "rigid":
        return _build_rigid()
    if name == "paper":
        return _build_paper()
    from kickflip.dynamics.errors import InputError

    raise InputError(f"unknown model {name!r}; choose from {', '.join(MODEL_NAMES)}")
