"""The library of candidate effects (spec section 5): one `Effect` class per effect.

Adding an effect to the library is one class here and its entry in
`BUILTIN_EFFECTS` (whose order is the order of the parameters in ``theta``);
an effect defined elsewhere is registered with
`kickflip.dynamics.effects.register` or `kickflip.dynamics.effects.extra_effects`.
"""

from __future__ import annotations

import casadi as ca

from kickflip.dynamics.effect import DynamicsContext, Effect, Param, ThetaView

#: Width of the smooth table-contact release switch, s.
CONTACT_SWITCH_WIDTH_S = 1.5e-3

_IMU_ALONE = (
    "a rotation of the IMU alone at a known rate and axis (rate table or turntable), which "
    "measures the sensor error without any board dynamics"
)


def rotvec_to_rotmat(v: ca.SX) -> ca.SX:
    """Rotation matrix of a rotation vector (Rodrigues; smooth at zero)."""
    th2 = ca.dot(v, v) + 1e-30
    th = ca.sqrt(th2)
    k = ca.skew(v)
    a = ca.if_else(th > 1e-6, ca.sin(th) / th, 1 - th2 / 6)
    b = ca.if_else(th > 1e-6, (1 - ca.cos(th)) / th2, 0.5 - th2 / 24)
    return ca.SX.eye(3) + a * k + b * (k @ k)


class Rebound(Effect):
    """The deck springing back after the flick: a decaying roll torque."""

    name = "rebound"
    channel = "torque"
    summary = "elastic roll torque after the flick ends (the deck springs back)"
    description = (
        "elastic torque about the roll axis after the flick ends (the deck springs back): "
        "tau_x = torque_Nm * exp(-(t - t_end)/decay_s) for t > t_end"
    )
    params = (
        Param("rebound.torque_Nm", "N m", 0.0, -0.5, 0.5, 0.01, "initial rebound torque", typical=-0.008),
        Param("rebound.decay_s", "s", 0.05, 0.002, 1.0, 0.05, "decay time", typical=0.06),
    )
    onset_at_flick_end = True
    separated_from = {
        "air_drag": (
            "a second flick of a clearly different strength (drag grows with the rate squared, the "
            "rebound with the flick force) or a longer free flight"
        ),
        "toe_friction": "a flick at a different point (the lever arm changes only friction)",
        "gyro_scale": "a rate-table rotation of the IMU at a known rate, or a second flick strength",
    }

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        th = ctx.theta
        t_end, amp, decay = th["flick_end_s"], th["rebound.torque_Nm"], th["rebound.decay_s"]
        tau_x = ca.if_else(ctx.t_s >= t_end, amp * ca.exp(-(ctx.t_s - t_end) / decay), 0)
        return ca.vertcat(tau_x, 0, 0)


class TableContact(Effect):
    """The table edge holding the board's pitch until it leaves the table."""

    name = "table_contact"
    channel = "constraint"
    summary = "pitch held by the table edge until the board leaves it"
    description = (
        "pitch held by the table edge until the board leaves it at release_s: "
        "the pitch acceleration is gated by a smooth switch"
    )
    params = (
        Param(
            "table_contact.release_s",
            "s",
            -1.0,
            -1.0,
            100.0,
            0.1,
            "time the board leaves the table",
            within_fit_window=True,
            start_scan_s=(-0.01, 0.06),
        ),
    )
    isolated_by = "a flick of the board away from the table edge (no contact), to isolate the other effect"
    isolation_rank = 1

    def typical_values(self, flick_end_s: float) -> dict[str, float]:
        """The board leaves the table when the flick ends."""
        return {"table_contact.release_s": float(flick_end_s)}

    def angular_accel(self, ctx: DynamicsContext, omega_dot: ca.SX) -> ca.SX:
        # 0 while the table edge holds pitch, 1 once the board has left it
        release = ctx.theta["table_contact.release_s"]
        gate = 0.5 * (1 + ca.tanh((ctx.t_s - release) / CONTACT_SWITCH_WIDTH_S))
        return ca.vertcat(omega_dot[0], gate * omega_dot[1], omega_dot[2])


class AirDrag(Effect):
    """Aerodynamic torque opposing the rotation, quadratic in the rate."""

    name = "air_drag"
    channel = "torque"
    summary = "aerodynamic torque opposing rotation, quadratic in the rate"
    description = "aerodynamic torque opposing rotation, quadratic in the rate: tau_i = -c_i w_i |w_i|"
    params = (
        Param("air_drag.cx_Nms2", "N m s^2", 0.0, 0.0, 1e-2, 1e-5, "roll drag coefficient", typical=2e-6),
        Param("air_drag.cy_Nms2", "N m s^2", 0.0, 0.0, 1e-1, 1e-4, "pitch drag coefficient", typical=2e-5),
        Param("air_drag.cz_Nms2", "N m s^2", 0.0, 0.0, 1e-1, 1e-4, "yaw drag coefficient", typical=2e-5),
    )
    separated_from = {"gyro_scale": "a second flick of a clearly different strength or a longer flight"}

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        c = ctx.theta.vector("air_drag.cx_Nms2", "air_drag.cy_Nms2", "air_drag.cz_Nms2")
        omega = ctx.omega_rps
        absw = ca.sqrt(omega**2 + 1e-8)  # smooth |w| for differentiability
        return -c * omega * absw


class ToeFriction(Effect):
    """Tangential friction at the toe during the flick."""

    name = "toe_friction"
    channel = "torque"
    summary = "friction at the toe during the flick, a yaw torque"
    description = (
        "tangential friction at the toe during the flick, mu times the flick force, in the deck "
        "plane perpendicular to the lever arm: tau_z = mu F |r_xy|"
    )
    params = (Param("toe_friction.mu", "1", 0.0, -1.5, 1.5, 0.1, "signed friction coefficient", typical=0.3),)
    separated_from = {
        "gyro_misalignment": (
            "a flick at a different point (friction torque scales with the lever arm, a sensor "
            "misalignment does not) or a turntable rotation of the IMU about a known axis"
        ),
    }

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        r = ctx.point_m
        arm = ca.sqrt(r[0] ** 2 + r[1] ** 2 + 1e-12)
        return ca.vertcat(0, 0, ctx.theta["toe_friction.mu"] * ctx.force_N * arm)


class Inertia(Effect):
    """A mass distribution other than the uniform plate's."""

    name = "inertia"
    channel = "torque"
    summary = "principal inertias scaled (mass distribution other than a uniform plate)"
    description = "mass distribution differs from the uniform plate: principal inertias scaled"
    params = (
        Param("inertia.scale_x", "1", 1.0, 0.2, 5.0, 0.1, "roll inertia scale", typical=1.3),
        Param("inertia.scale_y", "1", 1.0, 0.2, 5.0, 0.1, "pitch inertia scale", typical=1.0),
        Param("inertia.scale_z", "1", 1.0, 0.2, 5.0, 0.1, "yaw inertia scale", typical=1.0),
    )
    isolated_by = "a swing (pendulum) test of the board, which measures its inertias directly"
    isolation_rank = 2

    def inertia_kgm2(self, ctx: DynamicsContext, inertia_kgm2: ca.SX) -> ca.SX:
        return inertia_kgm2 * ctx.theta.vector("inertia.scale_x", "inertia.scale_y", "inertia.scale_z")


class GyroScale(Effect):
    """Scale-factor error of each gyro axis."""

    name = "gyro_scale"
    channel = "sensor"
    summary = "gyroscope scale-factor error per axis"
    description = "gyroscope scale-factor error: reading = (1 + k_i) w_i"
    params = (
        Param("gyro_scale.kx", "1", 0.0, -0.2, 0.2, 0.01, "x scale error", typical=0.02),
        Param("gyro_scale.ky", "1", 0.0, -0.2, 0.2, 0.01, "y scale error", typical=0.02),
        Param("gyro_scale.kz", "1", 0.0, -0.2, 0.2, 0.01, "z scale error", typical=0.02),
    )
    sensor_stage = "axes"
    isolated_by = _IMU_ALONE
    isolation_rank = 0
    separated_from = {
        "inertia": (
            "a rate-table or turntable rotation of the IMU at a known rate (scale factor), or a swing "
            "(pendulum) test of the board (inertia)"
        ),
        "gyro_misalignment": "rotations of the IMU about each of its axes at a known rate (rate table)",
    }

    def gyro_reading(self, rates: ca.SX, theta: ThetaView) -> ca.SX:
        return (1 + theta.vector("gyro_scale.kx", "gyro_scale.ky", "gyro_scale.kz")) * rates


class GyroMisalignment(Effect):
    """The IMU mounted rotated relative to the board's axes."""

    name = "gyro_misalignment"
    channel = "sensor"
    summary = "sensor axes rotated relative to the board axes"
    description = (
        "sensor axes rotated relative to the board axes by a small rotation vector: reading = R(rot)^T w"
    )
    params = (
        Param("gyro_misalignment.rx_rad", "rad", 0.0, -0.2, 0.2, 0.01, "about x", typical=0.0),
        Param("gyro_misalignment.ry_rad", "rad", 0.0, -0.2, 0.2, 0.01, "about y", typical=0.02),
        Param("gyro_misalignment.rz_rad", "rad", 0.0, -0.2, 0.2, 0.01, "about z", typical=0.02),
    )
    sensor_stage = "frame"
    isolated_by = _IMU_ALONE
    isolation_rank = 0

    def gyro_reading(self, rates: ca.SX, theta: ThetaView) -> ca.SX:
        rot = theta.vector("gyro_misalignment.rx_rad", "gyro_misalignment.ry_rad", "gyro_misalignment.rz_rad")
        # the sensor frame is the body frame rotated by rot: readings are R(rot)^T omega
        return rotvec_to_rotmat(rot).T @ rates


class ForceLag(Effect):
    """A clock offset between the force sensor and the IMU."""

    name = "force_lag"
    channel = "input"
    summary = "time offset between the force sensor and the IMU clock"
    description = "time offset between the force sensor and the IMU clock: force(t) = record(t - lag_s)"
    params = (Param("force_lag.lag_s", "s", 0.0, -0.05, 0.05, 0.005, "force record delay", typical=0.01),)
    isolated_by = "a tap on the force sensor seen by the accelerometer (measures the clock offset)"
    isolation_rank = 3
    separated_from = {
        "toe_friction": (
            "a sharp tap on the force sensor recorded by the accelerometer too (measures the clock offset)"
        ),
    }

    def input_delay_s(self, theta: ThetaView):
        return theta["force_lag.lag_s"]


class GyroscopicCoupling(Effect):
    """The gyroscopic term the seed paper's model leaves out."""

    name = "gyroscopic_coupling"
    channel = "torque"
    summary = "the w x (I w) term the paper model omits"
    description = "the w x (I w) term of Euler's equations, which the paper model omits (gain 1 = full)"
    params = (
        Param("gyroscopic_coupling.gain", "1", 0.0, 0.0, 2.0, 1.0, "gyroscopic term gain", typical=1.0),
    )
    models = ("paper",)

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        omega = ctx.omega_rps
        return -(ctx.theta["gyroscopic_coupling.gain"] * ca.cross(omega, ctx.inertia_kgm2 * omega))


def smooth_pulse(t: ca.SX, start: ca.SX, duration: ca.SX) -> ca.SX:
    """A raised-cosine pulse of unit peak, ``sin^2(pi (t - start) / duration)`` inside
    ``[start, start + duration]`` and 0 outside: continuous with its first derivative (in ``t``,
    ``start`` and ``duration``), so its edges need not be knots of an integration grid."""
    s = (t - start) / duration
    return ca.if_else(ca.logic_and(s > 0, s < 1), ca.sin(ca.pi * s) ** 2, 0)


class Scoop(Effect):
    """The back foot's scoop: a second force, at the tail, that turns the board's heading."""

    name = "scoop"
    channel = "torque"
    summary = "the back foot's scoop: a force at the tail (a rider's input, set by the planner)"
    description = (
        "the back foot's scoop: a force of peak force_N along the world-frame unit vector dir at the "
        "body point (point_x_m, point_y_m, 0), a raised-cosine pulse from start_s for duration_s: "
        "tau = r x (R^T F(t) dir); a shove-it, varial or tre flip turns the nose's heading with it"
    )
    params = (
        Param("scoop.force_N", "N", 0.0, -1e3, 1e3, 10.0, "peak scoop force", typical=1.0),
        Param("scoop.point_x_m", "m", -0.1, -0.8, 0.8, 0.1, "scoop point, body x (the tail)"),
        Param("scoop.point_y_m", "m", 0.0, -0.2, 0.2, 0.05, "scoop point, body y"),
        Param("scoop.dir_x", "1", 0.0, -1.0, 1.0, 1.0, "scoop direction, world x (unit vector)"),
        Param("scoop.dir_y", "1", 1.0, -1.0, 1.0, 1.0, "scoop direction, world y"),
        Param("scoop.dir_z", "1", 0.0, -1.0, 1.0, 1.0, "scoop direction, world z"),
        Param("scoop.start_s", "s", 0.0, -10.0, 1e3, 0.01, "scoop start", typical=0.0),
        Param("scoop.duration_s", "s", 0.04, 1e-3, 1.0, 0.01, "scoop duration"),
    )
    #: a rider's input that the planner chooses, not a cause that the diagnosis looks for
    candidate = False

    def typical_values(self, flick_end_s: float) -> dict[str, float]:
        """A light scoop across the tail, ending with the flick."""
        out = super().typical_values(flick_end_s)
        out["scoop.start_s"] = max(0.0, float(flick_end_s) - out["scoop.duration_s"])
        return out

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        th = ctx.theta
        pulse = smooth_pulse(ctx.t_s, th["scoop.start_s"], th["scoop.duration_s"])
        force_world = th["scoop.force_N"] * pulse * th.vector("scoop.dir_x", "scoop.dir_y", "scoop.dir_z")
        r = ca.vertcat(th["scoop.point_x_m"], th["scoop.point_y_m"], 0)
        return ca.cross(r, ctx.rotation.T @ force_world)


#: the library, in ``theta`` order
BUILTIN_EFFECTS: tuple[Effect, ...] = (
    Rebound(),
    TableContact(),
    AirDrag(),
    ToeFriction(),
    Inertia(),
    GyroScale(),
    GyroMisalignment(),
    ForceLag(),
    GyroscopicCoupling(),
    Scoop(),
)
