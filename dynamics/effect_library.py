"""The library of candidate effects (spec section 5): one `Effect` class per effect.

Adding an effect to the library is one class here and its entry in
`BUILTIN_EFFECTS` (whose order is the order of the parameters in ``theta``);
an effect defined elsewhere is registered with
`kickflip.dynamics.effects.register` or `kickflip.dynamics.effects.extra_effects`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from kickflip.dynamics.effect import AccelContext, DynamicsContext, Effect, Param, ThetaView

#: Width of the smooth table-contact release switch, s.
CONTACT_SWITCH_WIDTH_S = 1.5e-3

#: a ringing rebound that advances its phase by less than this per decay time, rad, is described as
#: heavily damped (at 0.75 the envelope still holds 12 % where a cosine torque first changes sign;
#: below it the deck swings back once, weakly: damping ratio above 0.8)
RING_MIN_PHASE_PER_DECAY = 0.75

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
    """The deck springing back after the flick: a decaying roll torque, or a ringing deck mode."""

    name = "rebound"
    channel = "torque"
    summary = "elastic roll torque after the flick ends (the deck springs back, or rings)"
    description = (
        "elastic torque about the roll axis after the flick ends (the deck springs back), the free "
        "response of a second-order deck mode: tau_x = exp(-(t - t_end)/decay_s) (torque_Nm "
        "cos(2 pi freq_hz (t - t_end)) + sine_Nm sin(2 pi freq_hz (t - t_end))) for t > t_end; "
        "form 'decaying' (freq_hz = sine_Nm = 0: a plain decaying torque) or 'ringing' (a damped "
        "oscillation of the deck)"
    )
    params = (
        Param("rebound.torque_Nm", "N m", 0.0, -0.5, 0.5, 0.01, "initial rebound torque", typical=-0.008),
        Param("rebound.decay_s", "s", 0.05, 0.002, 1.0, 0.05, "decay time", typical=0.06),
        Param("rebound.freq_hz", "Hz", 0.0, 0.0, 80.0, 10.0, "ringing frequency of the deck mode"),
        Param("rebound.sine_Nm", "N m", 0.0, -0.5, 0.5, 0.01, "ringing: torque of the sine part"),
    )
    onset_at_flick_end = True
    forms = {"decaying": ("rebound.freq_hz", "rebound.sine_Nm"), "ringing": ()}
    separated_from = {
        "air_drag": (
            "a second flick of a clearly different strength (drag grows with the rate squared, the "
            "rebound with the flick force) or a longer free flight"
        ),
        "toe_friction": "a flick at a different point (the lever arm changes only friction)",
        "gyro_scale": "a rate-table rotation of the IMU at a known rate, or a second flick strength",
    }

    def describe_form(self, values) -> str:
        form = self.form_of(values)
        decay = float(values.get("rebound.decay_s", self.params[1].default))
        if form == "ringing":
            freq = float(values["rebound.freq_hz"])
            if 2 * np.pi * freq * decay < RING_MIN_PHASE_PER_DECAY:
                return f"ringing, heavily damped, {freq:.3g} Hz, decay {1e3 * decay:.3g} ms"
            return f"ringing, {freq:.3g} Hz, decay {1.0 / decay:.3g} 1/s"
        return f"{form}, decay {1e3 * decay:.3g} ms"

    def form_starts(self, form, values, residual) -> list[dict[str, float]]:
        """The ringing form starts from the damped sine of the roll-rate residual after the flick
        end (``residual.ring``, rad/s): the torque that makes the rate ring so is ``-I_x`` times its
        derivative (``residual.inertia_x_kgm2``), added to the decaying torque or alone."""
        ring = residual.ring
        if form != "ringing" or ring.freq_hz <= 0:
            return []
        dc, ds = ring.derivative()
        a_missing, b_missing = -residual.inertia_x_kgm2 * dc, -residual.inertia_x_kgm2 * ds
        lo, hi = self.params[0].lower, self.params[0].upper
        common = {
            "rebound.freq_hz": ring.freq_hz,
            "rebound.decay_s": float(np.clip(ring.decay_s, 0.003, 0.9)),
        }
        plain = float(values.get("rebound.torque_Nm", 0.0))
        return [
            {
                **common,
                "rebound.torque_Nm": float(np.clip(plain + a_missing, lo, hi)),
                "rebound.sine_Nm": b_missing,
            },
            {**common, "rebound.torque_Nm": float(np.clip(a_missing, lo, hi)), "rebound.sine_Nm": b_missing},
        ]

    def form_admissible(self, form, values, span_s) -> bool:
        """A ringing rebound swings back within the recording: at least half a cycle after the flick
        end.  A heavily damped mode (the free response of a deck whose damping ratio is near 1: the
        torque keeps its sign for about a decay time, then swings back weakly) is this form too;
        whether the data need it over the plain decay is the form's score (`planner.fit.forms`)."""
        if form != "ringing":
            return True
        return float(values["rebound.freq_hz"]) * span_s >= 0.5

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        th = ctx.theta
        t_end, decay = th["flick_end_s"], th["rebound.decay_s"]
        s = ctx.t_s - t_end
        phase = 2 * ca.pi * th["rebound.freq_hz"] * s
        ring = th["rebound.torque_Nm"] * ca.cos(phase) + th["rebound.sine_Nm"] * ca.sin(phase)
        tau_x = ca.if_else(ctx.t_s >= t_end, ca.exp(-s / decay) * ring, 0)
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
            # the kick lifts the board off the table edge at any time from its start on: a board
            # that leaves early in the flick has its release there, outside a span about its end
            start_scan_whole_flick=True,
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
    applies_to = ("lab", "street")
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
    applies_to = ("lab", "street")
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
    applies_to = ("lab", "street")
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


# ----------------------------------------------------------------------------- street boards
#
# The effects of a street board in a rider's session (`Effect.applies_to` = "street"): candidates
# of the diagnosis of a street trick only, so the lab's candidates stay as they were.  Their times
# are on the fit's clock, like ``table_contact.release_s``.

#: Width of the smooth feet-off switch of `FootDrag`, s (the foot leaves over a few milliseconds).
FEET_OFF_SWITCH_WIDTH_S = 3.0e-3
#: Upper bound of a street effect's time, s: a trick anywhere in a day-long session
STREET_TIME_MAX_S = 1.0e5


class TailContact(Effect):
    """The tail's ground contact during the pop: a pitch impulse delivered while the tail is down.

    The back foot drives the tail into the ground and the ground stops it; what the board takes
    from the contact is a pitch impulse ``J`` (N m s, positive nose-up) over the contact, which
    ends when the tail leaves the ground at ``release_s``.  The sign is the data's: the ground's
    push up at the tail, behind the centre of mass, takes nose-up rate out (``J < 0``, as the
    street flip generator's spring-damper ground does in every draw); a back foot still driving
    the tail down adds nose-up rate (``J > 0``).  The tool's form is a smooth pulse
    (raised cosine) of pitch torque over ``[release_s - duration_s, release_s]``::

        tau_y = -J / d * (1 - cos(2 pi s)),  s = (t - release_s + d) / d in (0, 1)

    (negative ``tau_y`` is nose-up: body y across, x to the nose, z up).  Its integral is ``-J``,
    so the pitch rate jumps by ``-J / I_y`` over the contact, nothing else changes.

    Bounds: ``|J|`` up to 2 N m s (a street board's pitch rate changes by at most about
    20 rad/s), contact 2-30 ms.  Typical: -0.1 N m s over 8 ms (about 60 deg/s of nose-up pitch
    rate taken out on a street board of 0.092 kg m^2).

    Separating measurement: a pitch-rate step confined to the pop, with the vertical specific-force
    spike of the tail strike at the same instant (the accelerometer dates it); the front foot's
    drag (`FootDrag`) acts in proportion to the pitch rate until the feet are off, and a sensor
    scale error in proportion to the rate at every instant.
    """

    name = "tail_contact"
    channel = "torque"
    summary = "the tail's ground contact during the pop: a pitch impulse (nose-up positive)"
    description = (
        "the tail's ground contact during the pop: a pitch impulse J (nose-up positive) over the "
        "contact, tau_y = -J/d (1 - cos 2 pi s), s = (t - release_s + d)/d in (0, 1)"
    )
    params = (
        Param(
            "tail_contact.impulse_Nms", "N m s", 0.0, -2.0, 2.0, 0.05, "pitch impulse, nose-up", typical=-0.1
        ),
        Param(
            "tail_contact.release_s",
            "s",
            -1.0,
            -1.0,
            STREET_TIME_MAX_S,
            0.1,
            "time the tail leaves the ground",
            within_fit_window=True,
            start_scan_s=(-0.08, 0.0),
        ),
        Param("tail_contact.duration_s", "s", 0.008, 0.002, 0.03, 0.005, "contact duration", typical=0.008),
    )
    models = ("rigid",)
    applies_to = ("street",)
    separated_from = {
        "foot_drag": (
            "the pitch rate through the pop at 400 Hz or more with the accelerometer (the tail's impulse "
            "is a step at the tail strike, dated by its vertical specific-force spike; the foot's drag "
            "follows the pitch rate until the feet are off)"
        ),
        "gyro_scale": "a rate-table rotation of the IMU at a known rate (a scale error acts at every rate)",
    }

    def typical_values(self, flick_end_s: float) -> dict[str, float]:
        """The tail leaves the ground 40 ms before the flick ends."""
        return {
            "tail_contact.impulse_Nms": -0.1,
            "tail_contact.release_s": float(flick_end_s) - 0.04,
            "tail_contact.duration_s": 0.008,
        }

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        th = ctx.theta
        impulse, release, dur = (
            th["tail_contact.impulse_Nms"],
            th["tail_contact.release_s"],
            th["tail_contact.duration_s"],
        )
        # (1 - cos 2 pi s) / d = 2 sin^2(pi s) / d: unit area
        pulse = 2 * smooth_pulse(ctx.t_s, release - dur, dur) / dur
        return ca.vertcat(0, -impulse * pulse, 0)


class FootDrag(Effect):
    """The front foot's drag while the feet are on: a levelling torque until feet-off.

    After the pop the front foot slides up the deck and levels the board: it resists the deck's
    motion under it.  The tool's form is a viscous foot at a point on the deck, its push normal to
    the deck one-sided (a foot pushes, never pulls) and its shear two-sided, while the feet are on
    (a smooth envelope ``e(t)`` from ``press_s`` to ``release_s``, both edges of width
    ``switch_s``)::

        s = rho w_x - w_y                        the deck's closing speed under the foot, per lever
        push = c (s + sqrt(s^2 + eps^2)) / 2    (eps = `PUSH_SMOOTHING_RPS`)
        g = g_s (mu w_x - w_z)                  the shear across the deck, per lever
        tau = e(t) (-rho push - mu g, push, g)
        e(t) = (1 + tanh((t - press_s) / switch_s)) (1 - tanh((t - release_s) / switch_s)) / 4

    ``c`` is the normal damping times the foot's lever along the board squared, ``rho`` the foot's
    offset across the deck over that lever (its roll arm), ``g_s`` the shear damping times the lever
    squared and ``mu`` the deck's height above the centre of mass over the lever.  With
    ``rho = g_s = 0`` and the deck closing on the foot (``w_y < 0``, nose-up) the pitch rate decays
    at ``c / I_y`` while the feet are on and is untouched after.

    Bounds: ``c`` 0-5 N m s (at 5 a street board's pitch rate decays in 18 ms), ``|rho|`` up to
    0.3, ``g_s`` 0-1 N m s, ``mu`` 0-0.5, the switch 1-20 ms.  Typical: 0.3 N m s (a decay time of
    0.3 s on a street board).

    Separating measurement: the pitch rate before and after feet-off (the free fall the
    accelerometer reads dates it): the foot's drag stops there, while air drag goes on through the
    free flight and grows with the rate squared; a sensor scale error scales the pitch rate at
    every instant and does not make it decay.
    """

    name = "foot_drag"
    channel = "torque"
    summary = "the front foot's drag while the feet are on: a levelling torque opposing pitch"
    description = (
        "the front foot's drag while the feet are on: a viscous foot on the deck, its push one-sided, "
        "tau = e(t) (-rho push - mu g, push, g), push = c smax(rho w_x - w_y), g = g_s (mu w_x - w_z)"
    )
    #: smoothing of the one-sided push (rad/s of closing speed per lever)
    PUSH_SMOOTHING_RPS = 0.1
    params = (
        Param("foot_drag.c_Nms", "N m s", 0.0, 0.0, 5.0, 0.1, "pitch damping by the front foot", typical=0.3),
        Param(
            "foot_drag.release_s",
            "s",
            -1.0,
            -1.0,
            STREET_TIME_MAX_S,
            0.1,
            "time the feet leave the board",
            within_fit_window=True,
            start_scan_s=(0.0, 0.12),
        ),
        Param("foot_drag.rho", "1", 0.0, -0.3, 0.3, 0.05, "the foot's offset across over its lever"),
        Param("foot_drag.shear_Nms", "N m s", 0.0, 0.0, 1.0, 0.02, "shear damping by the front foot"),
        Param("foot_drag.mu", "1", 0.1, 0.0, 0.5, 0.05, "the deck's height over the foot's lever"),
        Param(
            "foot_drag.press_s",
            "s",
            -1.0,
            -1.0,
            STREET_TIME_MAX_S,
            0.01,
            "time the feet press on the board (the takeoff)",
            within_fit_window=True,
        ),
        Param(
            "foot_drag.switch_s",
            "s",
            FEET_OFF_SWITCH_WIDTH_S,
            1e-3,
            0.02,
            2e-3,
            "how long the feet take to press on and leave",
        ),
    )
    models = ("rigid",)
    applies_to = ("street",)
    separated_from = {
        "air_drag": (
            "the pitch rate's decay after the feet are off, dated by the free fall the accelerometer "
            "reads (the foot's drag stops at feet-off, air drag goes on through the flight)"
        ),
        "gyro_scale": "a rate-table rotation of the IMU at a known rate (a scale error does not decay)",
    }

    def typical_values(self, flick_end_s: float) -> dict[str, float]:
        """The feet press at the takeoff, about 70 ms before the flick ends, and leave 60 ms after it."""
        return {
            "foot_drag.c_Nms": 0.3,
            "foot_drag.release_s": float(flick_end_s) + 0.06,
            "foot_drag.press_s": float(flick_end_s) - 0.07,
        }

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        th = ctx.theta
        w = th["foot_drag.switch_s"]
        on = (1 + ca.tanh((ctx.t_s - th["foot_drag.press_s"]) / w)) * (
            1 - ca.tanh((ctx.t_s - th["foot_drag.release_s"]) / w)
        )
        om = ctx.omega_rps
        rho, mu = th["foot_drag.rho"], th["foot_drag.mu"]
        s = rho * om[0] - om[1]
        push = th["foot_drag.c_Nms"] * 0.5 * (s + ca.sqrt(s**2 + self.PUSH_SMOOTHING_RPS**2))
        g = th["foot_drag.shear_Nms"] * (mu * om[0] - om[2])
        return 0.25 * on * ca.vertcat(-rho * push - mu * g, push, g)


#: effective half track of a street board's trucks and wheels' mass across the board, m
HALF_TRACK_M = 0.04


class TruckInertia(Effect):
    """The trucks and wheels of a street board: an added inertia, their mass at a height below.

    Trucks and wheels hang below the deck: roll inertia well above a plate's.  The tool's form adds
    their mass ``m`` as point masses at the two axles, ``x = +-a`` (half the wheelbase,
    `HALF_WHEELBASE_M`), spread across by ``b`` (the wheels' effective half track,
    ``truck_inertia.track_m``, typically `HALF_TRACK_M`), at ``h`` below the centre of mass::

        dI_x = m (h^2 + b^2),  dI_y = m (h^2 + a^2),  dI_z = m (a^2 + b^2)

    A negative ``m`` removes part of what the board's inertia already holds (a preset that counts
    heavier trucks than the rider's).  In torque-free flight only the ratios of the inertias
    matter: the height moves roll and pitch together and breaks the flat body's ``I_z = I_x + I_y``,
    which sets the frequency of the pitch-yaw wobble of a flipping board.

    Bounds: ``m`` from -1 to 3 kg, ``h`` 0-0.15 m.  Typical: 1.0 kg at 0.06 m (four wheels,
    two trucks and their hardware, about 0.06 m below the centre of mass).

    Separating measurement: a swing (pendulum) test of the board about its long axis, or the same
    flick with the trucks off (the roll rate rises by the inertia ratio); a sensor scale error
    scales the rates, but leaves the wobble's frequency relative to the roll rate alone.
    """

    name = "truck_inertia"
    channel = "torque"
    summary = "trucks and wheels: added inertia of their mass at a height below the deck"
    description = (
        "trucks and wheels as point masses m at the axles (x = +-a), spread across by b, at h below "
        "the centre of mass: dIx = m (h^2 + b^2), dIy = m (h^2 + a^2), dIz = m (a^2 + b^2)"
    )
    #: half the wheelbase of a street board, m (axles 0.36 m apart)
    HALF_WHEELBASE_M = 0.18
    #: effective half track of the wheels' mass across the board, m
    HALF_TRACK_M = HALF_TRACK_M
    params = (
        Param("truck_inertia.mass_kg", "kg", 0.0, -1.0, 3.0, 0.3, "trucks and wheels' mass", typical=1.0),
        Param("truck_inertia.height_m", "m", 0.06, 0.0, 0.15, 0.03, "their depth below the centre of mass"),
        Param(
            "truck_inertia.track_m", "m", HALF_TRACK_M, 0.0, 0.15, 0.02, "their effective half track across"
        ),
    )
    models = ("rigid",)
    applies_to = ("street",)
    isolated_by = "a swing (pendulum) test of the board about each axis, which measures its inertias"
    isolation_rank = 2
    separated_from = {
        "gyro_scale": (
            "a rate-table rotation of the IMU at a known rate (a scale error changes the rates, not the "
            "wobble frequency relative to the roll rate)"
        ),
    }

    def inertia_kgm2(self, ctx: DynamicsContext, inertia_kgm2: ca.SX) -> ca.SX:
        m, h = ctx.theta["truck_inertia.mass_kg"], ctx.theta["truck_inertia.height_m"]
        a2, b2 = self.HALF_WHEELBASE_M**2, ctx.theta["truck_inertia.track_m"] ** 2
        return inertia_kgm2 + m * ca.vertcat(h**2 + b2, h**2 + a2, a2 + b2)


class LeverArm(Effect):
    """The accelerometer's lever arm: the sensor off the centre of mass.

    The accelerometer reads the specific force at its own position ``r`` (body frame, from the
    centre of mass), not at the centre of mass::

        f_sensor = f_cm + dw/dt x r + w x (w x r)

    with ``f_cm = R^T (a_cm - g)``.  A term of the accelerometer's prediction only
    (`Model.specific_force`): the gyro reads the same rate everywhere on a rigid board, so the fits
    and the diagnosis, which use the gyro rates, neither see nor name it; it is fitted from the
    accelerometer in free flight, where ``f_cm = 0``.

    Bounds: 0.5 m along the board, 0.2 m across, 0.15 m through it.  Typical: 0.1 m towards the
    nose, 0.03 m below the centre of mass (an IMU under the deck near the front truck would sit
    at about (0.18, 0, -0.03) m).

    Separating measurement: a spin of the board about its long axis in the hand (the centripetal
    term ``w x (w x r)`` reads ``r`` across the axis) or the free flight of any flip (``f_cm = 0``).
    """

    name = "lever_arm"
    channel = "accelerometer"
    summary = "the accelerometer's lever arm: the sensor off the centre of mass"
    description = (
        "the accelerometer off the centre of mass at r (body frame): "
        "f_sensor = f_cm + dw/dt x r + w x (w x r)"
    )
    params = (
        Param("lever_arm.x_m", "m", 0.0, -0.5, 0.5, 0.05, "sensor position, body x", typical=0.1),
        Param("lever_arm.y_m", "m", 0.0, -0.2, 0.2, 0.02, "sensor position, body y", typical=0.0),
        Param("lever_arm.z_m", "m", 0.0, -0.15, 0.15, 0.01, "sensor position, body z", typical=-0.03),
    )
    models = ("rigid", "paper")
    applies_to = ("street",)

    def accel_reading(self, ctx: AccelContext, specific_force_mps2: ca.SX) -> ca.SX:
        r = ctx.theta.vector("lever_arm.x_m", "lever_arm.y_m", "lever_arm.z_m")
        w, dw = ctx.omega_rps, ctx.omega_dot_rps2
        return specific_force_mps2 + ca.cross(dw, r) + ca.cross(w, ca.cross(w, r))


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
    TailContact(),
    FootDrag(),
    TruckInertia(),
    LeverArm(),
)
