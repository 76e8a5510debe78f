"""One street trick, simulated with its own physics: the truth model of the street-session generator.

Shares no code with ``kickflip.dynamics``: the flight is integrated here with SciPy's DOP853 on a
quaternion and Euler's equations, and the pop, flick, scoop, levelling and landing take forms of
their own.  Phases, with the times the truth reports (spec section 7):

1. snap ``[snap_s, pop_s]``: the back foot drives the tail down; the board pitches nose-up about the
   rear wheels (kinematic, an accelerating pitch rate), the scoop of a shove-it starts the yaw;
2. pop ``[pop_s, takeoff_s]``: the tail strikes the ground (a sharp vertical impact and the deck
   ringing in pitch), the board pivots on the tail and the centre of mass is thrown up;
3. feet on ``[takeoff_s, feet_off_s]`` (dynamic): the front foot levels the board (a pitch torque
   towards a reference nose elevation, with damping), the toe flicks the nose's edge (a half-sine
   push normal to the deck on the heel-side edge for a kickflip, the toe-side edge for a heelflip),
   the back foot's scoop goes on (a friction force across the tail); the specific force at the centre
   of mass is the feet's force over the mass;
4. free flight ``[feet_off_s, landing_s]``: torque-free rigid body, the specific force at the centre
   of mass is zero;
5. landing ``[landing_s, settle_s]``: one truck hits (``landing_s``), the board pivots onto the other
   (``second_truck_s``), the rest of the rotation is taken out by the feet and the wheels, the
   bushings ring; riding goes on.

The three amplitudes of phase 3 (levelling reference, flick, scoop) are solved by shooting so the
board lands at the drawn attitude: the turns of the kind, a small residual roll and heading, and a
pitch that puts one truck down first.  The turn counts of the result are checked (deck-normal flips
and heading turns); a plan that lands on another branch is rejected and redrawn by the caller.

Frames: body x to the nose, y across (regular rider's heels on +y), z up; world z up.  SI inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root
from scipy.spatial.transform import Rotation

from kickflip.testing.street_rotations import (
    body_rates_from_attitude,
    euler_rates_to_body,
    euler_to_rot,
    half_sine,
    heading_rad,
    smoothstep,
)

GRAVITY_MPS2 = 9.80665
G_UP = np.array([0.0, 0.0, GRAVITY_MPS2])

#: every trick kind the generator makes: (deck-normal flips, signed for a regular rider's
#: kickflip direction -1; heading half-turns, signed for a regular rider's backside -1)
KIND_TURNS: dict[str, tuple[int, int]] = {
    "ollie": (0, 0),
    "kickflip": (-1, 0),
    "heelflip": (1, 0),
    "double_kickflip": (-2, 0),
    "double_heelflip": (2, 0),
    "shove_it": (0, -1),  # backside; a frontside shove-it is drawn with the opposite sign
    "varial_kickflip": (-1, -1),  # kickflip + backside shove
    "varial_heelflip": (1, 1),  # heelflip + frontside shove
    "tre_flip": (-1, -2),  # kickflip + 360 backside shove
}
KINDS = tuple(KIND_TURNS)


class TrickRejected(RuntimeError):
    """The shooting did not land the drawn trick on its branch (the caller redraws)."""


@dataclass(frozen=True)
class StreetBoardTruth:
    """The true board: deck ``length_m`` x ``width_m``, ``mass_kg`` with trucks and wheels,
    principal inertia ``inertia_kgm2`` = (roll, pitch, yaw) about the centre of mass, trucks at
    ``x = +-wheelbase_m / 2``, deck top at ``deck_top_m`` and wheel contact at ``wheel_z_m``
    (body z, from the centre of mass)."""

    length_m: float
    width_m: float
    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    wheelbase_m: float
    deck_top_m: float
    wheel_z_m: float

    @property
    def inertia(self) -> np.ndarray:
        return np.array(self.inertia_kgm2, float)


def draw_board(rng: np.random.Generator) -> StreetBoardTruth:
    """A street board within realistic ranges: 0.78-0.83 m x 0.20-0.22 m, 2.1-2.8 kg; pitch inertia
    around 0.092 kg m^2 scaled with mass and length (pendulum measurements: 0.084-0.100); roll about
    twice the deck-only plate value (trucks and wheels hang below the deck); yaw about roll + pitch
    plus the trucks' spread."""
    length = rng.uniform(0.78, 0.83)
    width = rng.uniform(0.20, 0.22)
    mass = rng.uniform(2.1, 2.8)
    iy = 0.092 * (mass / 2.4) * (length / 0.80) ** 2 * rng.uniform(0.93, 1.07)
    deck_mass = mass * rng.uniform(0.5, 0.65)
    ix = rng.uniform(1.8, 2.2) * deck_mass * width**2 / 12.0
    iz = ix + iy + rng.uniform(0.0, 0.006)
    return StreetBoardTruth(
        length_m=length,
        width_m=width,
        mass_kg=mass,
        inertia_kgm2=(ix, iy, iz),
        wheelbase_m=rng.uniform(0.35, 0.39),
        deck_top_m=rng.uniform(0.02, 0.035),
        wheel_z_m=-rng.uniform(0.07, 0.09),
    )


@dataclass(frozen=True)
class TrickPlan:
    """Everything drawn for one trick (times in the session clock, s; angles rad; SI)."""

    kind: str
    stance: str
    snap_s: float
    pop_s: float
    takeoff_s: float
    feet_off_s: float
    landing_s: float
    second_truck_s: float
    settle_s: float
    rear_first: bool
    # ground phase
    snap_exponent: float
    pitch_rate_pop_rps: float  # nose-up pitch rate reached at the tail strike (> 0)
    pitch_rate_takeoff_rps: float
    ring_amp_rps: float
    ring_hz: float
    ring_decay_s: float
    yaw_rate_takeoff_rps: float  # kinematic scoop (and drift) at takeoff
    roll_rate_takeoff_rps: float
    pop_impact_s: float
    pop_impact_share: float
    takeoff_speed_mps: float
    # feet on
    level_wn_rps: float
    level_zeta: float
    level_x_m: float
    foot_max_N: float
    back_x_m: float
    flick_start_s: float
    flick_duration_s: float
    flick_point_m: tuple[float, float]
    scoop_duration_s: float
    # targets at landing
    roll_target_rad: float
    yaw_target_rad: float
    pitch_landing_rad: float
    # landing
    impact1_s: float
    impact2_s: float
    impact1_share: float
    settle_roll_yaw_s: float
    bounce_g: float
    bounce_hz: float
    bounce_decay_s: float

    @property
    def flips(self) -> int:
        return abs(KIND_TURNS[self.kind][0])


def _stance_sign(stance: str) -> float:
    return 1.0 if stance == "regular" else -1.0


def draw_plan(kind: str, stance: str, pop_s: float, rng: np.random.Generator) -> TrickPlan:
    """Draw the timing, pop, feet and landing of one trick of ``kind`` popped at ``pop_s``."""
    flips, half_turns = KIND_TURNS[kind]
    sgn = _stance_sign(stance)
    if kind == "shove_it" and rng.random() < 0.3:
        half_turns = -half_turns  # frontside
    t_snap = rng.uniform(0.04, 0.09)
    t_pop = rng.uniform(0.02, 0.04)
    airtime = rng.uniform(0.30, 0.55) if flips < 2 else rng.uniform(0.40, 0.58)
    feet = rng.uniform(0.08, 0.14)
    takeoff = pop_s + t_pop
    landing = takeoff + airtime
    dt2 = rng.uniform(0.008, 0.045)
    second = landing + dt2
    q1 = rng.uniform(5.0, 10.0)
    yaw_total = sgn * half_turns * math.pi
    yaw_rate = yaw_total / airtime * rng.uniform(0.6, 0.95) if half_turns else rng.normal(0.0, 0.3)
    flick_start = takeoff + rng.uniform(0.01, 0.04)
    flick_dur = min(rng.uniform(0.02, 0.05), takeoff + feet - 0.01 - flick_start)
    side = -sgn * math.copysign(1.0, flips) if flips else sgn * (1.0 if rng.random() < 0.5 else -1.0)
    # regular kickflip (flips < 0): push on the heel-side edge, +y; heelflip: the toe-side edge
    flick_y = side * rng.uniform(0.07, 0.095)
    pitch_land = math.radians(rng.uniform(1.5, 6.0))
    rear_first = rng.random() < 0.6
    return TrickPlan(
        kind=kind,
        stance=stance,
        snap_s=pop_s - t_snap,
        pop_s=pop_s,
        takeoff_s=takeoff,
        feet_off_s=takeoff + feet,
        landing_s=landing,
        second_truck_s=second,
        settle_s=second + rng.uniform(0.06, 0.15),
        rear_first=rear_first,
        snap_exponent=rng.uniform(1.5, 3.0),
        pitch_rate_pop_rps=q1,
        pitch_rate_takeoff_rps=q1 * rng.uniform(0.8, 1.3),
        ring_amp_rps=math.radians(rng.uniform(30.0, 150.0)),
        ring_hz=rng.uniform(80.0, 200.0),
        ring_decay_s=rng.uniform(0.004, 0.012),
        yaw_rate_takeoff_rps=yaw_rate,
        roll_rate_takeoff_rps=rng.normal(0.0, 0.4),
        pop_impact_s=rng.uniform(0.006, 0.012),
        pop_impact_share=rng.uniform(0.15, 0.35),
        takeoff_speed_mps=GRAVITY_MPS2 * airtime / 2.0,
        level_wn_rps=rng.uniform(35.0, 50.0),
        level_zeta=rng.uniform(0.9, 1.2),
        foot_max_N=rng.uniform(200.0, 400.0),
        level_x_m=rng.uniform(0.12, 0.25),
        back_x_m=-rng.uniform(0.28, 0.34),
        flick_start_s=flick_start,
        flick_duration_s=flick_dur,
        flick_point_m=(rng.uniform(0.22, 0.34), flick_y),
        scoop_duration_s=rng.uniform(0.03, 0.07),
        roll_target_rad=sgn * flips * 2.0 * math.pi + math.radians(rng.uniform(-12.0, 12.0)),
        yaw_target_rad=yaw_total + math.radians(rng.uniform(-8.0, 8.0)),
        pitch_landing_rad=-pitch_land if rear_first else pitch_land,
        impact1_s=rng.uniform(0.010, 0.025),
        impact2_s=rng.uniform(0.010, 0.025),
        impact1_share=rng.uniform(0.35, 0.65),
        settle_roll_yaw_s=rng.uniform(0.02, 0.06),
        bounce_g=rng.uniform(0.3, 1.2),
        bounce_hz=rng.uniform(12.0, 30.0),
        bounce_decay_s=rng.uniform(0.03, 0.08),
    )


# ----------------------------------------------------------------------------- ground phase


def ground_rate_offsets(plan: TrickPlan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler-rate offsets (roll, pitch, yaw rates, rad/s) of the snap and pop over riding, at
    ``t`` in ``[snap_s, takeoff_s]``: the nose-up pitch (negative pitch rate) accelerating to the
    tail strike, then pivoting on the tail with the deck ringing; the scoop's yaw rate ramp."""
    t = np.asarray(t, float)
    s_snap = np.clip((t - plan.snap_s) / (plan.pop_s - plan.snap_s), 0.0, 1.0)
    s_pop = np.clip((t - plan.pop_s) / (plan.takeoff_s - plan.pop_s), 0.0, 1.0)
    after = t >= plan.pop_s
    q_snap = plan.pitch_rate_pop_rps * s_snap**plan.snap_exponent
    tau = np.maximum(t - plan.pop_s, 0.0)
    ring = plan.ring_amp_rps * np.exp(-tau / plan.ring_decay_s) * np.sin(2 * np.pi * plan.ring_hz * tau)
    q_pop = plan.pitch_rate_pop_rps + (plan.pitch_rate_takeoff_rps - plan.pitch_rate_pop_rps) * s_pop
    dtheta = -np.where(after, q_pop + ring, q_snap)
    s_all = np.clip((t - plan.snap_s) / (plan.takeoff_s - plan.snap_s), 0.0, 1.0)
    ramp = s_all**2
    return plan.roll_rate_takeoff_rps * ramp, dtheta, plan.yaw_rate_takeoff_rps * ramp


def snap_lift(plan: TrickPlan, board: StreetBoardTruth, nose_up_rad: np.ndarray) -> np.ndarray:
    """Height (m) the centre of mass rises when the board pivots nose-up about the rear wheels."""
    a = board.wheelbase_m / 2.0
    h = -board.wheel_z_m
    return a * np.sin(nose_up_rad) + h * np.cos(nose_up_rad) - h


def pop_vertical_accel(plan: TrickPlan, t: np.ndarray, v_at_pop: float) -> np.ndarray:
    """Vertical acceleration (m/s^2) of the centre of mass from the tail strike to takeoff: a sharp
    impact pulse and the push of the tail pivot and the rider's jump, bringing the vertical speed from
    ``v_at_pop`` to the takeoff speed."""
    dv = max(plan.takeoff_speed_mps - v_at_pop, 0.2) + GRAVITY_MPS2 * (plan.takeoff_s - plan.pop_s)
    t_pop = plan.takeoff_s - plan.pop_s
    impact = half_sine(t, plan.pop_s, plan.pop_impact_s)
    push = half_sine(t, plan.pop_s, t_pop)
    a_imp = plan.pop_impact_share * dv / (2.0 * plan.pop_impact_s / np.pi)
    a_push = (1.0 - plan.pop_impact_share) * dv / (2.0 * t_pop / np.pi)
    return a_imp * impact + a_push * push - GRAVITY_MPS2


# ----------------------------------------------------------------------------- flight


@dataclass(frozen=True)
class _Feet:
    """The feet's wrench while on the board; amplitudes are the shooting unknowns."""

    plan: TrickPlan
    board: StreetBoardTruth
    elev_ref_rad: float
    flick_N: float
    scoop_Nm: float
    roll_ref_rad: float = 0.0

    def wrench(self, t: float, quat, omega) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Body torque (N m) and body force (N) of the feet at time ``t`` (plain floats: this is the
        integrator's inner loop)."""
        p, b = self.plan, self.board
        if t >= p.feet_off_s or t < p.takeoff_s:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        x, y, z, w = quat
        nose_up = math.asin(max(-1.0, min(1.0, 2.0 * (x * z - w * y))))
        ramp = FEET_RAMP_S
        su = min(1.0, (t - p.takeoff_s) / ramp)
        sd = min(1.0, max(0.0, (p.feet_off_s - t) / ramp))
        env = su * su * (3.0 - 2.0 * su) * sd * sd * (3.0 - 2.0 * sd)
        iy = b.inertia_kgm2[1]
        kp = iy * p.level_wn_rps**2
        kd = 2.0 * p.level_zeta * p.level_wn_rps * iy
        tau_y = kp * (nose_up - self.elev_ref_rad) - kd * omega[1]
        tau_max = p.foot_max_N * p.level_x_m
        tau_y = env * tau_max * math.tanh(tau_y / tau_max)  # a foot pushes with a bounded force
        f_level = -abs(tau_y) / (p.level_x_m if tau_y > 0 else -p.back_x_m)
        s = (t - p.flick_start_s) / p.flick_duration_s
        f_flick = self.flick_N * math.sin(math.pi * s) if 0.0 < s < 1.0 else 0.0
        xf, yf = p.flick_point_m
        u = (t - p.takeoff_s) / p.scoop_duration_s
        tau_z = self.scoop_Nm * math.sin(math.pi * u) if 0.0 < u < 1.0 else 0.0
        f_scoop_y = tau_z / p.back_x_m
        # flick: force (0, 0, -F) at (xf, yf, top): torque (-yf F, xf F, 0); scoop: (0, Fy, 0) at
        # (xb, 0, top): torque (-top Fy, 0, xb Fy)
        tau_x = -yf * f_flick - b.deck_top_m * f_scoop_y
        if p.flips == 0:  # the feet hold the deck level in roll while they are on
            ix = b.inertia_kgm2[0]
            deck_roll = math.asin(max(-1.0, min(1.0, 2.0 * (y * z + w * x))))
            tau_x -= (
                env
                * ix
                * p.level_wn_rps
                * (1.5 * p.level_wn_rps * (deck_roll - self.roll_ref_rad) + 2.0 * omega[0])
            )
        torque = (tau_x, tau_y + xf * f_flick, tau_z)
        return torque, (0.0, f_scoop_y, f_level - f_flick)

    def breakpoints(self) -> list[float]:
        """Times where the wrench's derivatives jump: the integration is split there."""
        p = self.plan
        cuts = {
            p.takeoff_s + FEET_RAMP_S,
            p.flick_start_s,
            p.flick_start_s + p.flick_duration_s,
            p.takeoff_s + p.scoop_duration_s,
            p.feet_off_s - FEET_RAMP_S,
        }
        return sorted(c for c in cuts if p.takeoff_s < c < p.feet_off_s) + [p.feet_off_s]


FEET_RAMP_S = 0.008
LANDING_TOLERANCE_RAD = 0.2


def rigid_body_derivative(quat, omega, torque, inertia) -> list[float]:
    """Time derivative of (quaternion (x, y, z, w), body rate) of a rigid body under a body torque:
    quaternion kinematics and Euler's equations (plain floats: an integrator's inner loop)."""
    x, yq, z, w = quat
    p, q, r = omega
    tx, ty, tz = torque
    ix, iy, iz = inertia
    return [
        0.5 * (w * p + yq * r - z * q),
        0.5 * (w * q + z * p - x * r),
        0.5 * (w * r + x * q - yq * p),
        -0.5 * (x * p + yq * q + z * r),
        (tx - (iz - iy) * q * r) / ix,
        (ty - (ix - iz) * r * p) / iy,
        (tz - (iy - ix) * p * q) / iz,
    ]


def _rhs(feet: _Feet):
    ix, iy, iz = feet.board.inertia_kgm2

    def f(t: float, y: np.ndarray) -> list[float]:
        x, yq, z, w, p, q, r = y.tolist()
        torque, _ = feet.wrench(t, (x, yq, z, w), (p, q, r))
        return rigid_body_derivative((x, yq, z, w), (p, q, r), torque, (ix, iy, iz))

    return f


@dataclass(frozen=True)
class Flight:
    """The solved flight: DOP853 dense outputs, segment by segment, from takeoff to landing."""

    plan: TrickPlan
    board: StreetBoardTruth
    feet: _Feet
    segments: tuple  # ((t0, t1, OdeSolution, y_end), ...)

    def _y(self, t: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, 7))
        for k, (t0, t1, sol, _) in enumerate(self.segments):
            last = k == len(self.segments) - 1
            m = (t >= t0) & ((t < t1) | last)
            if k == 0:
                m |= t < t0
            if m.any():
                out[m] = sol(t[m]).T
        return out

    def state(self, t: np.ndarray) -> tuple[Rotation, np.ndarray, np.ndarray, np.ndarray]:
        """Attitude, body rate (rad/s), body angular acceleration (rad/s^2) and the specific force
        at the centre of mass (body, m/s^2) at times ``t`` within the flight."""
        t = np.atleast_1d(np.asarray(t, float))
        y = self._y(t)
        quat = y[:, :4] / np.linalg.norm(y[:, :4], axis=1, keepdims=True)
        omega = y[:, 4:]
        inertia = self.board.inertia
        torque = np.zeros_like(omega)
        force = np.zeros_like(omega)
        for k in np.flatnonzero(t < self.plan.feet_off_s):
            tq, fc = self.feet.wrench(float(t[k]), quat[k], omega[k])
            torque[k] = tq
            force[k] = fc
        domega = (torque - np.cross(omega, inertia * omega)) / inertia
        return Rotation.from_quat(quat), omega, domega, force / self.board.mass_kg


def _integrate(
    feet: _Feet, quat0: np.ndarray, omega0: np.ndarray, t1: float, rtol: float, dense: bool = True
) -> list:
    """Integrate segment by segment (split where the feet's wrench has kinks) up to ``t1``; returns
    ``[(t0, t1, OdeSolution or None, y_end), ...]``."""
    fun = _rhs(feet)
    y = np.concatenate([quat0, omega0])
    t0 = feet.plan.takeoff_s
    segments = []
    for t_end in [*feet.breakpoints(), t1]:
        if t_end <= t0:
            continue
        sol = solve_ivp(fun, (t0, t_end), y, method="DOP853", rtol=rtol, atol=rtol * 1e-2, dense_output=dense)
        y = sol.y[:, -1].copy()
        y[:4] /= np.linalg.norm(y[:4])
        segments.append((t0, t_end, sol.sol, y))
        t0 = t_end
    return segments


def solve_flight(
    plan: TrickPlan, board: StreetBoardTruth, rot0: Rotation, omega0: np.ndarray, heading_pop_rad: float
) -> Flight:
    """Shoot the feet's three amplitudes so the board lands at the plan's attitude; integrate the
    flight with tight tolerances.  Raises `TrickRejected` when the shooting fails."""
    quat0 = rot0.as_quat()
    target = euler_to_rot(
        np.array(plan.roll_target_rad),
        np.array(plan.pitch_landing_rad),
        np.array(heading_pop_rad + plan.yaw_target_rad),
    )
    ix, _, iz = board.inertia_kgm2
    flick_mid = plan.flick_start_s + plan.flick_duration_s / 2.0
    wx = plan.roll_target_rad / (plan.landing_s - flick_mid)
    flick0 = -ix * wx / (plan.flick_point_m[1] * (2.0 / np.pi) * plan.flick_duration_s)
    wz = plan.yaw_target_rad / (plan.landing_s - plan.takeoff_s)
    scoop0 = iz * (wz - omega0[2]) / ((2.0 / np.pi) * plan.scoop_duration_s)

    def feet_of(u: np.ndarray) -> _Feet:
        if plan.flips == 0:  # no flick: the feet's roll reference lands the residual roll
            return _Feet(plan, board, float(u[0]), 0.0, float(u[2]), roll_ref_rad=float(u[1]))
        return _Feet(plan, board, float(u[0]), float(u[1]) * 10.0, float(u[2]))

    def residual(u: np.ndarray) -> np.ndarray:
        segs = _integrate(feet_of(u), quat0, omega0, plan.landing_s, 1e-7, dense=False)
        return (target.inv() * Rotation.from_quat(segs[-1][3][:4])).as_rotvec()

    u0 = np.array([0.3, flick0 / 10.0 if plan.flips else 0.0, scoop0])
    fit = root(residual, u0, method="hybr", options={"xtol": 1e-6, "maxfev": 60})
    # the truth is measured on the simulated motion, not taken from the targets: a landing within
    # LANDING_TOLERANCE_RAD of the drawn attitude is a rider's imperfect landing
    if not np.linalg.norm(fit.fun) < LANDING_TOLERANCE_RAD:
        raise TrickRejected(f"shooting failed ({np.linalg.norm(fit.fun):.2e} rad)")
    feet = feet_of(fit.x)
    flight = Flight(plan, board, feet, tuple(_integrate(feet, quat0, omega0, plan.landing_s + 1e-3, 1e-10)))
    _check_branch(flight, heading_pop_rad)
    return flight


def deck_flips(rot: Rotation) -> int:
    """How many times the deck normal turned over (separate upside-down stretches, n_z < -0.5)."""
    nz = rot.apply(np.array([0.0, 0.0, 1.0]))[..., 2]
    down = nz < -0.5
    return int(np.count_nonzero(down[1:] & ~down[:-1]) + (1 if down.size and down[0] else 0))


def _check_branch(flight: Flight, heading_pop_rad: float) -> None:
    p = flight.plan
    t = np.linspace(p.takeoff_s, p.landing_s, 400)
    rot, omega, _, _ = flight.state(t)
    flips_want, _ = KIND_TURNS[p.kind]
    if deck_flips(rot) != abs(flips_want):
        raise TrickRejected(f"{p.kind}: the deck turned {deck_flips(rot)} times")
    turned = heading_rad(rot)[-1] - heading_rad(rot)[0]
    if abs(turned - p.yaw_target_rad) > math.radians(60.0):
        raise TrickRejected(f"{p.kind}: heading turned {math.degrees(turned):.0f} deg")
    roll = float(np.trapezoid(omega[:, 0], t))
    if p.kind != "tre_flip" and abs(roll - p.roll_target_rad) > math.radians(60.0):
        raise TrickRejected(f"{p.kind}: body-x rate integral {math.degrees(roll):.0f} deg")
    # a tre flip's precession moves its integral off 360, but the flip is still about the long
    # axis: a deck that turned over by tumbling end over end is another trick
    if p.kind == "tre_flip" and not (
        roll * p.roll_target_rad > 0 and math.radians(320.0) < abs(roll) < math.radians(560.0)
    ):
        raise TrickRejected(f"{p.kind}: body-x rate integral {math.degrees(roll):.0f} deg")
    peak = np.max(np.abs(omega), axis=0)
    if np.any(peak > np.radians([4500.0, 2500.0, 3000.0])):
        raise TrickRejected(f"{p.kind}: implausible rates {np.degrees(peak).round()} deg/s")


# ----------------------------------------------------------------------------- the whole trick


@dataclass(frozen=True)
class RideBase:
    """Riding without vibration over a trick's window, on the session grid ``time_s``: ZYX Euler
    angles (rad) and their rates (rad/s), and the riding acceleration of the centre of mass in the
    world frame (m/s^2, horizontal: pushing, braking, carving)."""

    time_s: np.ndarray
    angles: tuple[np.ndarray, np.ndarray, np.ndarray]
    rates: tuple[np.ndarray, np.ndarray, np.ndarray]
    accel_world: np.ndarray

    def at(self, t: np.ndarray) -> RideBase:
        def lin(v: np.ndarray) -> np.ndarray:
            return np.interp(t, self.time_s, v)

        acc = np.stack([lin(self.accel_world[:, k]) for k in range(3)], axis=1)
        return RideBase(t, tuple(lin(a) for a in self.angles), tuple(lin(r) for r in self.rates), acc)  # type: ignore[arg-type]


@dataclass(frozen=True)
class TrickPiece:
    """A simulated trick on a fine local grid ``time_s``: attitude, body rate (rad/s), body angular
    acceleration (rad/s^2), specific force at the centre of mass (body, m/s^2); ``yaw_offset_rad``
    is what riding's heading gains from the trick, ``truth`` the trick's entry of the truth."""

    plan: TrickPlan
    time_s: np.ndarray
    rot: Rotation
    omega: np.ndarray
    domega: np.ndarray
    f_body: np.ndarray
    yaw_offset_rad: float
    truth: dict
    flight: Flight


LOCAL_DT_S = 1.0e-4
WINDOW_LEAD_S = 0.03


def _ground_phase(plan: TrickPlan, board: StreetBoardTruth, base: RideBase, t: np.ndarray):
    b = base.at(t)
    d_roll, d_pitch, r_body = ground_rate_offsets(plan, t)
    dt = np.diff(t, prepend=t[0])

    def integral(rate: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt[1:])])

    # the scoop turns the board about its own normal, not the world vertical: a body-z rate r on a
    # board pitched by theta is the Euler rates (r tan(theta), 0, r / cos(theta)) (roll ~ 0)
    theta = b.angles[1] + integral(d_pitch)
    d_roll = d_roll + r_body * np.tan(theta)
    d_yaw = r_body / np.cos(theta)

    angles = tuple(a + integral(r) for a, r in zip(b.angles, (d_roll, d_pitch, d_yaw), strict=True))
    rates = tuple(r0 + r for r0, r in zip(b.rates, (d_roll, d_pitch, d_yaw), strict=True))
    rot = euler_to_rot(*angles)
    omega = euler_rates_to_body(angles, rates)
    nose_up = -integral(d_pitch)
    lift = snap_lift(plan, board, nose_up)
    vz = np.gradient(lift, t)
    az = np.gradient(vz, t)
    k_pop = int(np.searchsorted(t, plan.pop_s))
    pop = t >= plan.pop_s
    az = np.where(pop, pop_vertical_accel(plan, t, float(vz[min(k_pop, len(t) - 1)])), az)
    f_world = b.accel_world + G_UP + np.outer(az, [0.0, 0.0, 1.0])
    return rot, omega, rot.inv().apply(f_world), angles[2][0]


def _landing_phase(plan: TrickPlan, flight: Flight, base: RideBase, t: np.ndarray, yaw_offset: float):
    b = base.at(t)
    rot_land, omega_land, _, _ = flight.state(np.array([plan.landing_s]))
    ride = euler_to_rot(b.angles[0], b.angles[1], b.angles[2] + yaw_offset)
    # the board's attitude relative to riding: the flight's at the impact, still turning at the
    # flight's rate, which the impact and the feet take out within a few milliseconds
    e0 = (ride[0].inv() * rot_land[0]).as_rotvec()
    w_rel = _inverse_right_jacobian(e0) @ omega_land[0]
    decay = plan.settle_roll_yaw_s
    tau = t - plan.landing_s
    err = e0 + np.outer(decay * (1.0 - np.exp(-tau / decay)), w_rel)
    s2 = (t - plan.landing_s) / (plan.second_truck_s - plan.landing_s)
    w_pitch = np.clip(1.0 - s2**2, 0.0, 1.0)
    n_k = max(3, int(round(min(plan.impact2_s, plan.second_truck_s - plan.landing_s) / 3.0 / LOCAL_DT_S)))
    kernel = np.hanning(n_k + 2)[1:-1]
    kernel /= kernel.sum()
    padded = np.concatenate([np.full(n_k, 1.0), w_pitch, np.full(n_k, 0.0)])
    w_pitch = np.convolve(padded, kernel, mode="same")[n_k:-n_k]
    w_ry = 1.0 - smoothstep((t - plan.landing_s) / plan.settle_roll_yaw_s)
    rot = ride * Rotation.from_rotvec(err * np.stack([w_ry, w_pitch, w_ry], axis=1))
    omega = body_rates_from_attitude(rot, LOCAL_DT_S)
    v_land = plan.takeoff_speed_mps - GRAVITY_MPS2 * (plan.landing_s - plan.takeoff_s)
    dv = -v_land
    a1 = plan.impact1_share * dv / (2.0 * plan.impact1_s / np.pi)
    a2 = (1.0 - plan.impact1_share) * dv / (2.0 * plan.impact2_s / np.pi)
    tau = np.maximum(t - plan.second_truck_s, 0.0)
    bounce = (
        plan.bounce_g
        * GRAVITY_MPS2
        * np.exp(-tau / plan.bounce_decay_s)
        * np.sin(2 * np.pi * plan.bounce_hz * tau)
    )
    az = (
        a1 * half_sine(t, plan.landing_s, plan.impact1_s)
        + a2 * half_sine(t, plan.second_truck_s, plan.impact2_s)
        + bounce
    )
    ramp = smoothstep((t - plan.landing_s) / (plan.settle_s - plan.landing_s))
    f_world = b.accel_world * ramp[:, None] + G_UP + np.outer(az, [0.0, 0.0, 1.0])
    return rot, omega, rot.inv().apply(f_world), ("front" if e0[1] > 0 else "rear")


def _inverse_right_jacobian(e: np.ndarray) -> np.ndarray:
    """``J_r(e)^-1``: the rate of the rotation vector ``e`` of ``R = R0 Exp(e)`` is
    ``J_r(e)^-1 omega_body`` (for a fixed ``R0``)."""
    th = float(np.linalg.norm(e))
    k = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
    if th < 1e-6:
        return np.eye(3) + 0.5 * k
    c = 1.0 / th**2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
    return np.eye(3) + 0.5 * k + c * (k @ k)


def ground_phase(plan: TrickPlan, board: StreetBoardTruth, base: RideBase):
    """The snap and pop of ``plan`` over riding ``base`` on the local grid up to takeoff: times,
    attitude, body rate and the specific force at the centre of mass (body frame)."""
    start = plan.snap_s - WINDOW_LEAD_S
    t_ground = np.arange(start, plan.takeoff_s, LOCAL_DT_S)
    t_ground = np.append(t_ground[t_ground < plan.takeoff_s - 1e-9], plan.takeoff_s)
    rot_g, omega_g, f_g, _ = _ground_phase(plan, board, base, t_ground)
    return t_ground, rot_g, omega_g, f_g


def simulate_trick(plan: TrickPlan, board: StreetBoardTruth, base: RideBase) -> TrickPiece:
    """Simulate ``plan`` over riding ``base``: ground phase, shot flight, landing.  Raises
    `TrickRejected` when the flight cannot land the plan's trick on its branch."""
    ground = ground_phase(plan, board, base)
    t_ground, rot_g, omega_g, _ = ground
    heading_pop = float(np.interp(plan.pop_s, t_ground, heading_rad(rot_g)))
    flight = solve_flight(plan, board, rot_g[-1], omega_g[-1], heading_pop)
    return trick_piece(plan, base, ground, flight)


def trick_piece(plan: TrickPlan, base: RideBase, ground, flight) -> TrickPiece:
    """The whole trick from its ground phase (`ground_phase`), a solved ``flight`` (anything with
    `Flight.state`) and the landing over riding ``base``."""
    t_ground, rot_g, omega_g, f_g = ground
    t_air = np.arange(plan.takeoff_s, plan.landing_s, LOCAL_DT_S)[1:]
    rot_a, omega_a, domega_a, f_a = flight.state(t_air)
    t_land = np.arange(plan.landing_s, plan.settle_s + LOCAL_DT_S / 2, LOCAL_DT_S)
    rot_land = flight.state(np.array([plan.landing_s]))[0]
    base_land = base.at(np.array([plan.landing_s]))
    yaw_offset = float(heading_rad(rot_land)[0] - base_land.angles[2][0])
    yaw_offset = math.remainder(yaw_offset, 2.0 * math.pi)
    rot_l, omega_l, f_l, first_truck = _landing_phase(plan, flight, base, t_land, yaw_offset)
    t = np.concatenate([t_ground, t_air, t_land])
    rot = Rotation.concatenate([rot_g, rot_a, rot_l])
    omega = np.concatenate([omega_g, omega_a, omega_l])
    f_body = np.concatenate([f_g, f_a, f_l])
    domega = np.gradient(omega, t, axis=0)
    air = (t > plan.takeoff_s) & (t < plan.landing_s)
    domega[air] = domega_a
    truth = _truth_entry(plan, t, rot, omega, first_truck)
    return TrickPiece(plan, t, rot, omega, domega, f_body, yaw_offset, truth, flight)


def _truth_entry(plan: TrickPlan, t: np.ndarray, rot: Rotation, omega: np.ndarray, first_truck: str) -> dict:
    def roll_integral(t1: float) -> float:
        m = (t >= plan.pop_s) & (t <= t1)
        return math.degrees(float(np.trapezoid(omega[m, 0], t[m])))

    heading = heading_rad(rot)

    def heading_at(tk: float) -> float:
        return float(np.interp(tk, t, heading))

    span = (t >= plan.pop_s) & (t <= plan.settle_s)
    return {
        "kind": plan.kind,
        "pop_s": round(plan.pop_s, 6),
        "takeoff_s": round(plan.takeoff_s, 6),
        "feet_off_s": round(plan.feet_off_s, 6),
        "landing_s": round(plan.landing_s, 6),
        "airtime_s": round(plan.landing_s - plan.takeoff_s, 6),
        "roll_deg": round(roll_integral(plan.landing_s), 4),
        "yaw_deg": round(math.degrees(heading_at(plan.landing_s) - heading_at(plan.pop_s)), 4),
        "roll_settled_deg": round(roll_integral(plan.settle_s), 4),
        "yaw_settled_deg": round(math.degrees(heading_at(plan.settle_s) - heading_at(plan.pop_s)), 4),
        "second_truck_s": round(plan.second_truck_s, 6),
        "first_truck": first_truck,
        "settle_s": round(plan.settle_s, 6),
        "deck_flips": deck_flips(rot[np.flatnonzero(span)]),
        "landed": True,
    }
