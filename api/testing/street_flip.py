"""Single street flips with hidden street effects, seeded, for the street diagnosis and flick tests.

``generate_street_flip(seed, **options)`` makes a short riding recording around one kickflip or
heelflip on a street board, through the street-session generator's riding (`street_ride`), pop
(`street_trick`'s ground phase), landing and IMU (`street_imu`: off the centre of mass, in a
signed axis permutation with an unstated tilt, 100-400 Hz, no force sensor), and returns it with
a truth dict: the flick (impulse, point, direction, timing) and the hidden effects with their sizes.

The flight from takeoff to landing is integrated here (SciPy DOP853: quaternion, body rates, the
height of the centre of mass), with truth forms of the street effects that the tool does not share:

``tail_contact``   the ground under the tail as a unilateral spring-damper (Hunt-Crossley): after the pop's
                   kinematic phase the tail end is still going down, the ground pushes it up until it
                   rises clear (a pitch impulse, and a vertical push on the centre of mass).  The
                   truth gives its size against the pop: the pitch-rate jump, the pop's own change
                   over the contact's milliseconds (its kinematic ramp) and its ring's amplitude
                   there, and their ratio ``jump_over_pop`` (a contact below 1 cannot be told from the
                   pop in any reading).  Whatever its size, the contact ends where the tail leaves the
                   ground: a model that starts from the measured state after that has all of it in
                   its initial state (`FlipFlight.tail_pitch_impulse_after` gives the part after a
                   given start);
``foot_drag``      the front foot as a viscous patch on the deck: it resists the deck rising into it
                   (one-sided, normal and tangential damping; roll and yaw torques as well as pitch),
                   ramped off over the feet's last milliseconds;
``truck_inertia``  the board is always a deck with point masses for its two trucks and four wheels;
                   the effect is hidden when the experiment file gives the deck's plate inertia
                   (trucks and wheels not counted), absent when it gives the board's true inertia;
``lever_arm``      the IMU is always off the centre of mass; the effect is hidden when the experiment
                   file does not give ``[sensor] position_m``, absent when it gives the true one.

The flick is a half-sine push of the toe normal to the deck (fixed in the board, not in the world)
at the nose's edge; its impulse and the pitch rate at takeoff are shot so the board lands its turn
with a small pitch (the flick's nose-down torque levels the pop's nose-up rate).  Everything is
drawn from the seed, in the same order whatever the effects: ``generate_street_flip(s,
effects=())`` is the null of the same flip.  The IMU's own errors that are lab effects (gyro
scale and cross-axis errors, the tilt about the deck normal that gravity cannot show) are off
unless ``sensor_errors=True``.

Options: ``effects`` (a sequence of `STREET_EFFECTS`; default drawn: a null in a quarter of the
seeds, else one effect), ``kind`` (``kickflip`` or ``heelflip``), ``stance``, ``rate_hz``
(100-400), ``duration_s``, ``sensor_errors``, ``axes``, ``gyro_range_dps``, ``accel_range_g``,
``tilt_deg`` (the sensor's unstated tilt, roll, pitch, yaw; default drawn within 4 deg, no yaw),
``lpf_hz`` (the sensor's low-pass filter, as `street_imu`; it delays the readings by about
``0.225 / lpf_hz`` s, which the experiment file states as ``[sensor] delay_ms``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root
from scipy.spatial.transform import Rotation

from kickflip.testing.street import StreetSession, _assemble, _session_truth, _travel_accel, _trick_times
from kickflip.testing.street_imu import draw_imu, record
from kickflip.testing.street_ride import draw_ride, ride_signals, riding_intervals
from kickflip.testing.street_rotations import heading_rad
from kickflip.testing.street_trick import (
    FEET_RAMP_S,
    GRAVITY_MPS2,
    RideBase,
    StreetBoardTruth,
    TrickPiece,
    deck_flips,
    draw_plan,
    ground_phase,
    rigid_body_derivative,
    trick_piece,
)

__all__ = [
    "RATES_HZ",
    "SINGLE_FLIPS",
    "STREET_EFFECTS",
    "StreetFlip",
    "drawn_effects",
    "generate_street_flip",
]

STREET_EFFECTS = ("tail_contact", "foot_drag", "truck_inertia", "lever_arm")
SINGLE_FLIPS = ("kickflip", "heelflip")
RATES_HZ = (100.0, 200.0, 250.0, 400.0)
#: width of the smooth one-sidedness of the contacts (spring-damper ground, foot patch), m/s or m
SOFT_MPS = 0.02
MAX_ATTEMPTS = 12
#: the largest nose-up pitch rate at takeoff, deg/s (riders' boards pitch at 300-1500 deg/s after the pop)
MAX_TAKEOFF_PITCH_DPS = 1500.0
#: the board stands still for this long at the start, s
STILL_FIRST_S = (2.5, 4.0)
#: how long after the pop's kinematic phase the ground can still hold the tail, s (later in the
#: flight the board is high above it; at the landing the wheels meet the ground, not the tail)
TAIL_WINDOW_S = 0.03
_OPTIONS = {
    "effects",
    "kind",
    "stance",
    "rate_hz",
    "duration_s",
    "sensor_errors",
    "axes",
    "gyro_range_dps",
    "accel_range_g",
    "lpf_hz",
    "tilt_deg",
}


def _soft_plus(x: float, width: float) -> float:
    """A smooth ``max(0, x)`` (width ``width``)."""
    z = x / width
    return width * (z + math.log1p(math.exp(-z))) if z > 0 else width * math.log1p(math.exp(z))


# ----------------------------------------------------------------------------- the board


@dataclass(frozen=True)
class PointMassBoard:
    """A street board as a uniform deck (a plate, thickness ``deck_thickness_m``) with two trucks and
    four wheels as point masses; positions from the deck's centre (x to the nose, z up), SI."""

    length_m: float
    width_m: float
    deck_mass_kg: float
    deck_thickness_m: float
    truck_mass_kg: float  # each
    truck_x_m: float  # the axles at +-truck_x_m
    truck_z_m: float  # the trucks' centroid, below the deck (< 0)
    wheel_mass_kg: float  # each, with its bearings
    wheel_y_m: float  # the wheels at +-wheel_y_m
    wheel_z_m: float  # the axle line (< 0)
    wheel_radius_m: float

    def masses(self) -> np.ndarray:
        """(7, 4): mass and position (x, y, z) of the trucks and wheels; the deck is row 0 (its centre)."""
        a, tz, wy, wz = self.truck_x_m, self.truck_z_m, self.wheel_y_m, self.wheel_z_m
        rows = [[self.deck_mass_kg, 0.0, 0.0, 0.0]]
        rows += [[self.truck_mass_kg, s * a, 0.0, tz] for s in (1.0, -1.0)]
        rows += [[self.wheel_mass_kg, s * a, u * wy, wz] for s in (1.0, -1.0) for u in (1.0, -1.0)]
        return np.array(rows)

    @property
    def mass_kg(self) -> float:
        return float(self.masses()[:, 0].sum())

    @property
    def com_z_m(self) -> float:
        """Height of the centre of mass above the deck's centre (negative: below)."""
        m = self.masses()
        return float(m[:, 0] @ m[:, 3] / m[:, 0].sum())

    def deck_plate_inertia_kgm2(self) -> tuple[float, float, float]:
        """The deck alone as a thin plate about its own centre (what a rider who counts the deck only
        would state)."""
        m, length, width = self.deck_mass_kg, self.length_m, self.width_m
        return (m * width**2 / 12.0, m * length**2 / 12.0, m * (length**2 + width**2) / 12.0)

    def inertia_kgm2(self) -> tuple[float, float, float]:
        """Principal inertia about the centre of mass (diagonal by the board's two mirror planes)."""
        m = self.masses()
        pos = m[:, 1:] - np.array([0.0, 0.0, self.com_z_m])
        inertia = np.zeros((3, 3))
        for mk, r in zip(m[1:, 0], pos[1:], strict=True):
            inertia += mk * (float(r @ r) * np.eye(3) - np.outer(r, r))
        t = self.deck_thickness_m
        plate = np.diag(
            [
                self.deck_mass_kg * (self.width_m**2 + t**2) / 12.0,
                self.deck_mass_kg * (self.length_m**2 + t**2) / 12.0,
                self.deck_mass_kg * (self.length_m**2 + self.width_m**2) / 12.0,
            ]
        )
        dz = pos[0, 2]
        plate += self.deck_mass_kg * np.diag([dz**2, dz**2, 0.0])
        total = inertia + plate
        assert np.allclose(total, np.diag(np.diag(total)), atol=1e-12)
        return tuple(float(v) for v in np.diag(total))  # type: ignore[return-value]

    def truth(self) -> StreetBoardTruth:
        """The street generator's board record (positions from the centre of mass)."""
        zc = self.com_z_m
        return StreetBoardTruth(
            length_m=self.length_m,
            width_m=self.width_m,
            mass_kg=self.mass_kg,
            inertia_kgm2=self.inertia_kgm2(),
            wheelbase_m=2.0 * self.truck_x_m,
            deck_top_m=self.deck_thickness_m / 2.0 - zc,
            wheel_z_m=self.wheel_z_m - self.wheel_radius_m - zc,
        )


def draw_point_mass_board(rng: np.random.Generator) -> PointMassBoard:
    """A street board: deck 0.78-0.83 m x 0.20-0.22 m, 1.3-1.7 kg; trucks 0.30-0.40 kg each, wheels
    with bearings 0.045-0.065 kg each, axles 0.35-0.39 m apart."""
    return PointMassBoard(
        length_m=rng.uniform(0.78, 0.83),
        width_m=rng.uniform(0.20, 0.22),
        deck_mass_kg=rng.uniform(1.3, 1.7),
        deck_thickness_m=rng.uniform(0.011, 0.013),
        truck_mass_kg=rng.uniform(0.30, 0.40),
        truck_x_m=rng.uniform(0.175, 0.195),
        truck_z_m=-rng.uniform(0.025, 0.040),
        wheel_mass_kg=rng.uniform(0.045, 0.065),
        wheel_y_m=rng.uniform(0.080, 0.100),
        wheel_z_m=-rng.uniform(0.050, 0.065),
        wheel_radius_m=rng.uniform(0.025, 0.028),
    )


# ----------------------------------------------------------------------------- hidden effects


@dataclass(frozen=True)
class HiddenEffects:
    """The truth forms' sizes (drawn for every flip, used when the effect is on)."""

    on: frozenset[str]
    ground_stiffness_N_per_m: float
    ground_damping_s_per_m: float  # Hunt-Crossley: damping over stiffness per unit depth
    tail_depth_m: float  # the tail's end pressed into the ground as the pop's kinematic phase ends
    foot_x_m: float
    foot_y_m: float
    foot_pitch_damping_Nms: float  # the patch's normal damping times foot_x^2
    foot_shear_share: float  # tangential damping over normal damping


def _draw_hidden(rng: np.random.Generator, on: frozenset[str]) -> HiddenEffects:
    return HiddenEffects(
        on=on,
        ground_stiffness_N_per_m=rng.uniform(2.0e4, 1.0e5),
        ground_damping_s_per_m=rng.uniform(0.1, 0.6),
        tail_depth_m=rng.uniform(0.0005, 0.004),
        foot_x_m=rng.uniform(0.10, 0.22),
        foot_y_m=rng.uniform(-0.01, 0.01),
        foot_pitch_damping_Nms=rng.uniform(0.3, 2.0),
        foot_shear_share=rng.uniform(0.02, 0.1),
    )


# ----------------------------------------------------------------------------- the flight


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@dataclass(frozen=True)
class _Wrench:
    """What acts on the board at one instant (body frame but ``ground_N``, world vertical)."""

    torque: tuple[float, float, float]
    force: tuple[float, float, float]  # the feet's force
    ground_N: float
    tail_torque: tuple[float, float, float]
    foot_torque: tuple[float, float, float]


_ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class _FlipDynamics:
    """The board from takeoff to landing: the toe's flick and the hidden effects' forms.  State
    ``y = (qx, qy, qz, qw, p, q, r, z, vz)``: attitude (scalar last), body rate, height of the centre
    of mass above the ground and its vertical speed.  Plain floats: this is the integrator's inner
    loop."""

    plan: object  # street_trick.TrickPlan
    board: PointMassBoard
    hidden: HiddenEffects
    flick_impulse_Ns: float
    #: the board's constants, kept as plain floats for the inner loop (set from ``board``)
    inertia: tuple[float, float, float] = dataclasses.field(init=False)
    mass_kg: float = dataclasses.field(init=False)
    tail_m: tuple[float, float, float] = dataclasses.field(init=False)  # the tail's end, under the deck
    top_m: float = dataclasses.field(init=False)  # the deck's top above the centre of mass

    def __post_init__(self) -> None:
        b = self.board
        zc = b.com_z_m
        object.__setattr__(self, "inertia", b.inertia_kgm2())
        object.__setattr__(self, "mass_kg", b.mass_kg)
        object.__setattr__(self, "tail_m", (-b.length_m / 2.0, 0.0, -b.deck_thickness_m / 2.0 - zc))
        object.__setattr__(self, "top_m", b.deck_thickness_m / 2.0 - zc)

    def flick_N(self, t: float) -> float:
        p = self.plan
        s = (t - p.flick_start_s) / p.flick_duration_s
        peak = self.flick_impulse_Ns * math.pi / (2.0 * p.flick_duration_s)
        return peak * math.sin(math.pi * s) if 0.0 < s < 1.0 else 0.0

    def feet_envelope(self, t: float) -> float:
        p = self.plan
        if t < p.takeoff_s or t >= p.feet_off_s:
            return 0.0
        su = min(1.0, (t - p.takeoff_s) / FEET_RAMP_S)
        sd = min(1.0, max(0.0, (p.feet_off_s - t) / FEET_RAMP_S))
        return su * su * (3.0 - 2.0 * su) * sd * sd * (3.0 - 2.0 * sd)

    def wrench(self, t: float, up: tuple, omega: tuple, z: float, vz: float) -> _Wrench:
        """The wrench at ``t``; ``up`` is the world vertical in the body frame (third row of R)."""
        p, h = self.plan, self.hidden
        top = self.top_m
        xf, yf = p.flick_point_m
        f_flick = self.flick_N(t)
        force = (0.0, 0.0, -f_flick)  # the toe pushes normal to the deck
        torque = _cross((xf, yf, top), force)
        tail, ground_N = _ZERO, 0.0
        if "tail_contact" in h.on and t < p.takeoff_s + TAIL_WINDOW_S:
            r_t = self.tail_m
            depth = -(z + _dot(up, r_t))
            if depth > 0.0:
                v_t = vz + _dot(up, _cross(omega, r_t))
                # Hunt-Crossley: damping grows with the depth, so the force starts and ends at zero
                k = h.ground_stiffness_N_per_m
                ground_N = max(0.0, depth * k * (1.0 - h.ground_damping_s_per_m * v_t))
                tail = _cross(r_t, (up[0] * ground_N, up[1] * ground_N, up[2] * ground_N))
        foot = _ZERO
        env = self.feet_envelope(t)
        if "foot_drag" in h.on and env > 0.0:
            r_f = (h.foot_x_m, h.foot_y_m, top)
            v = _cross(omega, r_f)  # the deck under the foot, relative to the foot
            c_n = h.foot_pitch_damping_Nms / h.foot_x_m**2
            c_t = h.foot_shear_share * c_n
            f_foot = (-env * c_t * v[0], -env * c_t * v[1], -env * c_n * _soft_plus(v[2], SOFT_MPS))
            foot = _cross(r_f, f_foot)  # a foot pushes, never pulls
            force = (force[0] + f_foot[0], force[1] + f_foot[1], force[2] + f_foot[2])
        total = tuple(torque[i] + tail[i] + foot[i] for i in range(3))
        return _Wrench(total, force, ground_N, tail, foot)  # type: ignore[arg-type]

    def rhs(self, t: float, y: np.ndarray) -> list[float]:
        x, yq, zq, w, p, q, r, z, vz = y.tolist()
        up = (2.0 * (x * zq - w * yq), 2.0 * (yq * zq + w * x), 1.0 - 2.0 * (x * x + yq * yq))
        wr = self.wrench(t, up, (p, q, r), z, vz)
        az = (wr.ground_N + _dot(up, wr.force)) / self.mass_kg - GRAVITY_MPS2
        return [*rigid_body_derivative((x, yq, zq, w), (p, q, r), wr.torque, self.inertia), vz, az]

    def breakpoints(self) -> list[float]:
        p = self.plan
        cuts = {
            p.takeoff_s + FEET_RAMP_S,
            p.flick_start_s,
            p.flick_start_s + p.flick_duration_s,
            p.feet_off_s - FEET_RAMP_S,
            p.feet_off_s,
            p.takeoff_s + TAIL_WINDOW_S,
        }
        return sorted(c for c in cuts if p.takeoff_s < c < p.landing_s)


@dataclass(frozen=True)
class FlipFlight:
    """The integrated flight (DOP853 dense output by segment) and its dynamics."""

    dyn: _FlipDynamics
    segments: tuple  # ((t0, t1, OdeSolution), ...)

    def y(self, t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((t.size, 9))
        for k, (t0, t1, sol) in enumerate(self.segments):
            m = (t >= t0) & (t <= t1) if k == 0 else (t > t0) & (t <= t1)
            if k == len(self.segments) - 1:
                m |= t > t1
            if k == 0:
                m |= t < t0
            if m.any():
                out[m] = sol(t[m]).T
        return out

    def wrenches(self, t: np.ndarray) -> tuple[np.ndarray, list[_Wrench]]:
        """The states (N, 9) at ``t`` and the wrench at each."""
        y = self.y(t)
        y[:, :4] /= np.linalg.norm(y[:, :4], axis=1, keepdims=True)
        out = []
        for tk, yk in zip(np.atleast_1d(t), y, strict=True):
            x, yq, zq, w = yk[:4].tolist()
            up = (2.0 * (x * zq - w * yq), 2.0 * (yq * zq + w * x), 1.0 - 2.0 * (x * x + yq * yq))
            out.append(self.dyn.wrench(float(tk), up, tuple(yk[4:7].tolist()), float(yk[7]), float(yk[8])))
        return y, out

    def state(self, t: np.ndarray):
        """Attitude, body rate, body angular acceleration and the specific force at the centre of mass
        (body frame, m/s^2) at ``t`` (the landing phase of `street_trick` reads this)."""
        y, wrenches = self.wrenches(t)
        rot = Rotation.from_quat(y[:, :4])
        up = rot.inv().apply([0.0, 0.0, 1.0])
        inertia = np.array(self.dyn.inertia)
        omega = y[:, 4:7]
        torque = np.array([wr.torque for wr in wrenches])
        force = np.array([wr.force for wr in wrenches])
        ground = np.array([wr.ground_N for wr in wrenches])
        domega = (torque - np.cross(omega, inertia * omega)) / inertia
        f_body = (force + up * ground[:, None]) / self.dyn.mass_kg
        return rot, omega, domega, f_body

    def tail_pitch_impulse_after(self, t_s: float, step_s: float = 2e-5) -> float:
        """The tail contact's pitch impulse (N m s, nose-up positive) from ``t_s`` on: the part of the
        contact a model that starts from the measured state at ``t_s`` has in its window (the part
        before is in that state)."""
        p = self.dyn.plan
        t = np.arange(max(t_s, p.takeoff_s), p.takeoff_s + TAIL_WINDOW_S, step_s)
        if t.size < 2:
            return 0.0
        tail = np.array([wr.tail_torque[1] for wr in self.wrenches(t)[1]])
        return float(-np.trapezoid(tail, t))

    def effect_impulses(self, step_s: float = 2e-5) -> dict[str, np.ndarray]:
        """The angular impulses (body frame, N m s) of the tail contact (over its window) and of the
        foot (while the feet are on), and the times the tail was on the ground."""
        p = self.dyn.plan
        t_tail = np.arange(p.takeoff_s, p.takeoff_s + TAIL_WINDOW_S, step_s)
        t_foot = np.arange(p.takeoff_s, p.feet_off_s, 5 * step_s)
        tail_w = self.wrenches(t_tail)[1]
        foot_w = self.wrenches(t_foot)[1]
        tail = np.array([wr.tail_torque for wr in tail_w])
        foot = np.array([wr.foot_torque for wr in foot_w])
        on = np.array([wr.ground_N > 0.0 for wr in tail_w])
        return {
            "tail": np.trapezoid(tail, t_tail, axis=0),
            "foot": np.trapezoid(foot, t_foot, axis=0),
            "tail_on_s": t_tail[on],
        }


def _fly(dyn: _FlipDynamics, rot0: Rotation, omega0: np.ndarray, vz0: float, rtol: float, dense: bool):
    """Integrate from takeoff to just past the landing, split at the wrench's kinks."""
    p = dyn.plan
    # the tail's end pressed into the ground when the pop's kinematic phase ends
    z0 = -float(rot0.as_matrix()[2] @ np.array(dyn.tail_m)) - dyn.hidden.tail_depth_m
    y = np.concatenate([rot0.as_quat(), omega0, [z0, vz0]])
    t0 = p.takeoff_s
    segments = []
    for t1 in [*dyn.breakpoints(), p.landing_s + 2e-3]:
        sol = solve_ivp(
            dyn.rhs, (t0, t1), y, method="DOP853", rtol=rtol, atol=rtol * 1e-3, dense_output=dense
        )
        y = sol.y[:, -1].copy()
        y[:4] /= np.linalg.norm(y[:4])
        segments.append((t0, t1, sol.sol))
        t0 = t1
    return FlipFlight(dyn, tuple(segments)), y


# ----------------------------------------------------------------------------- the flip


class _Rejected(RuntimeError):
    pass


def _shoot(plan, board: PointMassBoard, hidden: HiddenEffects, base: RideBase):
    """The flick impulse and the takeoff pitch rate that land the plan's roll with its pitch."""
    truth_board = board.truth()
    ix, iy, _ = truth_board.inertia_kgm2
    xf, yf = plan.flick_point_m
    flick_mid = plan.flick_start_s + plan.flick_duration_s / 2.0
    j0 = -ix * plan.roll_target_rad / (plan.landing_s - flick_mid) / yf
    u0 = np.array([j0, xf * j0 / iy])

    def run(u: np.ndarray, rtol: float, dense: bool):
        p2 = dataclasses.replace(plan, pitch_rate_takeoff_rps=float(u[1]))
        tg, rot_g, omega_g, f_g = ground_phase(p2, truth_board, base)
        dyn = _FlipDynamics(p2, board, hidden, float(u[0]))
        flight, y_end = _fly(dyn, rot_g[-1], omega_g[-1], p2.takeoff_speed_mps, rtol, dense)
        return p2, (tg, rot_g, omega_g, f_g), flight, y_end

    def residual(u: np.ndarray) -> np.ndarray:
        p2, _, flight, _ = run(u, 1e-6, True)
        y = flight.y(np.array([p2.landing_s]))[0]
        yaw, pitch, roll = Rotation.from_quat(y[:4]).as_euler("ZYX")
        return np.array(
            [math.remainder(roll - plan.roll_target_rad, 2 * math.pi), pitch - plan.pitch_landing_rad]
        )

    fit = root(residual, u0, method="hybr", options={"xtol": 1e-7, "maxfev": 40})
    if not (np.linalg.norm(fit.fun) < 0.05 and fit.x[0] > 0.0 and fit.x[1] > 0.0):
        raise _Rejected(f"shooting failed ({np.linalg.norm(fit.fun):.2e} rad)")
    if fit.x[1] > math.radians(MAX_TAKEOFF_PITCH_DPS):
        raise _Rejected(f"a takeoff pitch rate of {math.degrees(fit.x[1]):.0f} deg/s")
    p2, ground, flight, _ = run(fit.x, 1e-9, True)
    _check(p2, flight)
    return p2, ground, flight


def _check(plan, flight: FlipFlight) -> None:
    t = np.linspace(plan.takeoff_s, plan.landing_s, 400)
    rot, omega, _, _ = flight.state(t)
    if deck_flips(rot) != 1:
        raise _Rejected("the deck did not turn over once")
    roll = float(np.trapezoid(omega[:, 0], t))
    if abs(roll - plan.roll_target_rad) > math.radians(60.0):
        raise _Rejected("the roll is off its turn")
    if abs(heading_rad(rot)[-1] - heading_rad(rot)[0]) > math.radians(60.0):
        raise _Rejected("the heading turned")
    if np.max(np.abs(omega[:, 1])) > math.radians(2000.0):
        raise _Rejected("implausible pitch rate")


def _simulate_flip(plan, board: PointMassBoard, hidden: HiddenEffects, base: RideBase):
    """Ground phase, flight and landing of one flip, as the street generator's `TrickPiece`."""
    plan, ground, flight = _shoot(plan, board, hidden, base)
    return trick_piece(plan, base, ground, flight), flight, board.truth()


# ----------------------------------------------------------------------------- the recording


@dataclass(frozen=True)
class StreetFlip(StreetSession):
    """A generated single street flip: the session's samples and truth (`StreetSession`), the
    experiment file a rider would write for it (``toml``) and the flip's truth (``flip``: the
    flick, the hidden effects and their sizes, the board and the sensor)."""

    toml: str
    flip: dict

    def experiment_toml(self) -> str:
        return self.toml


def _experiment_toml(board: PointMassBoard, imu, stance: str, hidden: frozenset[str]) -> str:
    inertia = board.deck_plate_inertia_kgm2() if "truck_inertia" in hidden else board.inertia_kgm2()
    lines = [
        "[board]",
        f"length_m = {board.length_m:.4f}",
        f"width_m = {board.width_m:.4f}",
        f"mass_kg = {board.mass_kg:.4f}",
        "inertia_kgm2 = [" + ", ".join(f"{v!r}" for v in inertia) + "]",
        "",
        "[rider]",
        f'stance = "{stance}"',
        "",
        "[sensor]",
    ]
    if "lever_arm" not in hidden:
        lines.append("position_m = [" + ", ".join(f"{v:.4f}" for v in imu.position_m) + "]")
    # the low-pass filter's group delay at low frequency (second-order Butterworth: sqrt(2)/(2 pi f_c)),
    # what a rider reads off the logger's filter setting
    lines.append(f"delay_ms = {1e3 * math.sqrt(2.0) / (2.0 * math.pi * imu.lpf_hz):.2f}")
    lines += [
        "axes = [" + ", ".join(f'"{a}"' for a in imu.axes) + "]",
        f"gyro_range_dps = {imu.gyro_range_dps:g}",
        f"accel_range_g = {imu.accel_range_g:g}",
    ]
    return "\n".join(lines) + "\n"


def _draw_effects(rng: np.random.Generator) -> frozenset[str]:
    if rng.random() < 0.25:
        return frozenset()
    return frozenset({STREET_EFFECTS[int(rng.integers(len(STREET_EFFECTS)))]})


def drawn_effects(seed: int) -> frozenset[str]:
    """The hidden effects `generate_street_flip` draws for ``seed`` when not given (a null: empty)."""
    return _draw_effects(np.random.default_rng([seed, 0]))


def generate_street_flip(seed: int, **options) -> StreetFlip:
    """A seeded single street flip with hidden street effects (module docstring for ``options``)."""
    unknown = set(options) - _OPTIONS
    if unknown:
        raise TypeError(f"unknown options {sorted(unknown)}; expected {sorted(_OPTIONS)}")
    # independent streams: the flip's draws do not depend on which effects are on
    r_setup, r_plan, r_ride, r_noise = (np.random.default_rng([seed, k]) for k in range(4))
    drawn = _draw_effects(r_setup)
    on = frozenset(drawn if options.get("effects") is None else options["effects"])
    if not on <= set(STREET_EFFECTS):
        raise ValueError(
            f"unknown street effects {sorted(on - set(STREET_EFFECTS))}; choose from {STREET_EFFECTS}"
        )
    kind = options.get("kind") or SINGLE_FLIPS[int(r_setup.integers(2))]
    if kind not in SINGLE_FLIPS:
        raise ValueError(f"kind must be one of {SINGLE_FLIPS}, got {kind!r}")
    stance = options.get("stance") or ("regular" if r_setup.random() < 0.6 else "goofy")
    rate = float(options.get("rate_hz") or RATES_HZ[int(r_setup.integers(len(RATES_HZ)))])
    if not 100.0 <= rate <= 400.0:
        raise ValueError(f"rate_hz must be within 100-400 Hz, got {rate}")
    duration = float(options.get("duration_s") or r_setup.uniform(11.0, 14.0))
    board = draw_point_mass_board(r_setup)
    hidden = _draw_hidden(r_setup, on)
    imu = draw_imu(
        r_setup,
        rate_hz=rate,
        axes=options.get("axes"),
        gyro_range_dps=options.get("gyro_range_dps"),
        accel_range_g=options.get("accel_range_g"),
        lpf_hz=options.get("lpf_hz"),
        tilt_deg=options.get("tilt_deg"),
        held_prob=0.0,
        dropout_prob=0.0,
        n_gaps=0,
    )
    if not options.get("sensor_errors", False):
        # gravity shows roll and pitch tilt only (a tilt given in the options is kept as it is)
        given = options.get("tilt_deg") is not None
        tilt = imu.tilt_deg if given else (imu.tilt_deg[0], imu.tilt_deg[1], 0.0)
        imu = dataclasses.replace(imu, tilt_deg=tilt, gyro_scale=(0.0, 0.0, 0.0), cross_axis=0.0)
    ride = draw_ride(r_ride, duration, 2.0 * board.truck_x_m, still_first=True, stop_mid=False)
    # standing still long enough first for the gyro bias and the mounting tilt
    ride = dataclasses.replace(ride, still=((-10.0, r_ride.uniform(*STILL_FIRST_S)),))
    intervals = riding_intervals(ride)
    pops = _trick_times(r_ride, intervals, 1)
    if not pops:
        raise ValueError(f"no room for a flip in {duration:.1f} s of riding; give a longer duration_s")
    fs_grid = 2000.0
    grid = np.arange(0.0, duration, 1.0 / fs_grid)
    sig = ride_signals(ride, grid, r_ride)
    yaw_offset = np.zeros_like(grid)
    truth_board = board.truth()
    for _ in range(MAX_ATTEMPTS):
        plan = draw_plan(kind, stance, pops[0], r_plan)
        m = (grid >= plan.snap_s - 0.1) & (grid <= plan.settle_s + 0.1)
        idx = np.flatnonzero(m)
        base = RideBase(
            time_s=grid[idx],
            angles=(sig.roll[idx], sig.pitch[idx], sig.yaw[idx]),
            rates=(sig.droll[idx], sig.dpitch[idx], sig.dyaw[idx]),
            accel_world=_travel_accel(sig, yaw_offset, idx),
        )
        try:
            piece, flight, truth_board = _simulate_flip(plan, board, hidden, base)
            break
        except _Rejected:
            continue
    else:
        raise RuntimeError(f"no {kind} landed in {MAX_ATTEMPTS} draws (seed {seed})")
    yaw_offset[grid >= piece.plan.landing_s] += piece.yaw_offset_rad
    quat, omega, domega, f_com = _assemble(sig, yaw_offset, [piece], truth_board)
    out = record(imu, grid, omega, domega, f_com, r_noise, [(piece.plan.snap_s, piece.plan.settle_s)])
    truth = _session_truth(imu, out, [piece], ride, stance, intervals)
    flip = _flip_truth(piece, flight, board, imu, on)
    truth["flip"] = flip
    return StreetFlip(
        seed=seed,
        time_s=out.time_s,
        acc_g=out.acc_g,
        gyro_dps=out.gyro_dps,
        truth=truth,
        imu=imu,
        board=truth_board,
        ride=ride,
        pieces=(piece,),
        grid_time_s=grid,
        grid_quat=quat,
        grid_omega=omega,
        grid_domega=domega,
        grid_f_com=f_com,
        output=out,
        toml=_experiment_toml(board, imu, stance, on),
        flip=flip,
    )


def _flip_truth(
    piece: TrickPiece, flight: FlipFlight, board: PointMassBoard, imu, on: frozenset[str]
) -> dict:
    p = piece.plan
    dyn = flight.dyn
    xf, yf = p.flick_point_m
    mid = p.flick_start_s + p.flick_duration_s / 2.0
    rot_mid = flight.state(np.array([mid]))[0]
    imp = flight.effect_impulses()
    t_on = imp["tail_on_s"]
    true_inertia = board.inertia_kgm2()
    plate = board.deck_plate_inertia_kgm2()
    hidden: dict[str, dict] = {}
    if "tail_contact" in on:
        iy = true_inertia[1]
        duration = float(t_on[-1] - t_on[0]) if t_on.size else 0.0
        # the pop's own pitch-rate motion over the contact's milliseconds: its kinematic ramp's change
        # and its ring's amplitude where the contact starts (what the contact must exceed to be told
        # from the pop in the readings)
        slope = (p.pitch_rate_takeoff_rps - p.pitch_rate_pop_rps) / (p.takeoff_s - p.pop_s)
        ring = p.ring_amp_rps * math.exp(-(p.takeoff_s - p.pop_s) / p.ring_decay_s)
        jump = math.degrees(abs(imp["tail"][1]) / iy)
        pop_scale = math.degrees(max(abs(slope) * duration, ring))
        hidden["tail_contact"] = {
            # nose-up positive, as the tool's tail_contact.impulse_Nms
            "pitch_impulse_Nms": float(-imp["tail"][1]),
            "angular_impulse_Nms": [float(v) for v in imp["tail"]],
            "contact_start_s": float(t_on[0]) if t_on.size else None,
            "release_s": float(t_on[-1]) if t_on.size else None,
            "stiffness_N_per_m": dyn.hidden.ground_stiffness_N_per_m,
            "damping_s_per_m": dyn.hidden.ground_damping_s_per_m,
            "tail_depth_m": dyn.hidden.tail_depth_m,
            "duration_s": duration,
            "pitch_rate_jump_dps": jump,
            "pop_ramp_dps": math.degrees(abs(slope) * duration),
            "pop_ring_dps": math.degrees(ring),
            "jump_over_pop": jump / pop_scale if pop_scale > 0 else math.inf,
        }
    if "foot_drag" in on:
        hidden["foot_drag"] = {
            "pitch_impulse_Nms": float(-imp["foot"][1]),
            "angular_impulse_Nms": [float(v) for v in imp["foot"]],
            "pitch_damping_Nms": dyn.hidden.foot_pitch_damping_Nms,
            "patch_m": [dyn.hidden.foot_x_m, dyn.hidden.foot_y_m],
            "shear_share": dyn.hidden.foot_shear_share,
            "release_s": p.feet_off_s,
        }
    if "truck_inertia" in on:
        hidden["truck_inertia"] = {
            "true_inertia_kgm2": list(true_inertia),
            "stated_inertia_kgm2": list(plate),
            "roll_ratio": true_inertia[0] / plate[0],
            "trucks_and_wheels_kg": 2 * board.truck_mass_kg + 4 * board.wheel_mass_kg,
        }
    if "lever_arm" in on:
        hidden["lever_arm"] = {
            "position_m": list(imu.position_m),
            "distance_m": float(np.linalg.norm(imu.position_m)),
        }
    return {
        "kind": p.kind,
        "effects": sorted(on),
        "hidden": hidden,
        "flick": {
            "impulse_Ns": dyn.flick_impulse_Ns,
            "peak_N": dyn.flick_impulse_Ns * math.pi / (2.0 * p.flick_duration_s),
            "point_m": [xf, yf, dyn.top_m],
            "direction_body": [0.0, 0.0, -1.0],
            "direction_world_mid": [float(v) for v in rot_mid.apply([0.0, 0.0, -1.0])[0]],
            "start_s": p.flick_start_s,
            "duration_s": p.flick_duration_s,
            "shape": "half-sine",
            "edge": "heel" if (yf > 0) == (p.stance == "regular") else "toe",
        },
        "takeoff_pitch_rate_dps": -math.degrees(p.pitch_rate_takeoff_rps),
        "feet_off_s": p.feet_off_s,
        "board": {
            "mass_kg": board.mass_kg,
            "inertia_kgm2": list(true_inertia),
            "deck_plate_inertia_kgm2": list(plate),
        },
        "sensor_position_m": list(imu.position_m),
        "stated": {
            "inertia": "deck plate" if "truck_inertia" in on else "true",
            "position_m": "lever_arm" not in on,
        },
    }
