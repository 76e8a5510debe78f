"""An independent rigid-body simulator of the TRUE flip, for hidden-effect tests.

Plain NumPy + SciPy (``solve_ivp``, DOP853, tight tolerances): it shares no
code with the CasADi model the tool fits (`dynamics.model`), so a test that
hides an effect in data made here measures the tool's robustness, not its
self-consistency.  The physics is spec section 2 (thin plate, a world-fixed
flick direction applied at a body-fixed point, Euler's equations with the full
inertia tensor, quaternion attitude), and the effects take their own, more
physical shapes (see `TruthEffects`), deliberately NOT the fitting model's:

* rebound: a damped *oscillation* of the deck released at the flick end,
  ``A exp(-(s/decay)^p) cos(2 pi f s + phase)``: a stretched-exponential damping
  law (``p`` != 1: the damping grows or falls as the ring dies out) and the
  phase the flick left the deck in (the fitted candidate decays exponentially:
  a plain decaying torque, or its ringing form with an exponential envelope);
* table contact: pitch acceleration held at zero by the table edge, released
  with a linear ramp (the candidate uses a tanh switch);
* air drag: ``-c_i sign(w_i) |w_i|^1.85`` (the candidate is quadratic);
* toe friction: a real tangential force at the toe, whose coefficient falls
  from static to kinetic during the flick (the candidate: a constant ``mu``);
* inertia: two point masses (trucks / electronics) added to the plate, at
  ``(+-x, 0, -z)`` (the candidate: scale factors on the plate's inertias);
* flick: smooth pulse shapes (half-sine, raised cosine, trapezoid, skewed, and
  the gamma-shaped pulse of `SMOOTH_PULSE_SHAPES` with a smooth onset),
  not the rectangular pulse or linear interpolation of the force record.

Frames and units as spec section 1: body x to the nose, z up; SI inside.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

GRAVITY_MPS2 = 9.80665
PULSE_SHAPES = ("half_sine", "raised_cosine", "trapezoid", "skewed")
#: pulses whose force rises from zero with zero slope (no corner at the toe's touch-down or lift-off):
#: the raised cosine and a gamma-shaped pulse ``s^k exp(-k s/p)``, peak at ``p``, tapered to zero by a
#: cosine window over its last fifth (drawn on request: `PULSE_SHAPES` keeps the default draws)
SMOOTH_PULSE_SHAPES = ("raised_cosine", "gamma")
#: the gamma pulse: onset exponent and peak position (fraction of the duration)
GAMMA_ORDER, GAMMA_PEAK = 3.0, 0.35


@dataclass(frozen=True)
class TruthFlick:
    """The true flick: peak force ``force_N`` along the world unit vector
    ``direction``, at body point ``point_m``, from ``start_s`` for ``duration_s``,
    with a smooth pulse ``shape`` (one of `PULSE_SHAPES` or `SMOOTH_PULSE_SHAPES`)."""

    force_N: float
    point_m: tuple[float, float, float]
    start_s: float
    duration_s: float
    shape: str = "half_sine"
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def force(self, t: np.ndarray | float) -> np.ndarray:
        """Force magnitude, N, at times ``t`` (s)."""
        t = np.asarray(t, float)
        s = (t - self.start_s) / self.duration_s
        inside = (s >= 0) & (s <= 1)
        sc = np.clip(s, 0, 1)
        if self.shape == "half_sine":
            g = np.sin(np.pi * sc)
        elif self.shape == "raised_cosine":
            g = 0.5 * (1 - np.cos(2 * np.pi * sc))
        elif self.shape == "trapezoid":
            g = np.clip(np.minimum(sc, 1 - sc) / 0.2, 0, 1)
        elif self.shape == "skewed":  # fast rise, slow release (a toe rolling off)
            g = (sc / 0.3) ** 1.5 * np.exp(1.5 * (1 - sc / 0.3))  # peak 1 at 30 %
            g = np.where(sc > 0.92, g * (1 - sc) / 0.08, g)  # toe off: taper to zero
        elif self.shape == "gamma":  # smooth onset (s^3), long release, tapered over the last fifth
            x = sc / GAMMA_PEAK
            g = x**GAMMA_ORDER * np.exp(GAMMA_ORDER * (1 - x))
            g = g * np.where(sc > 0.8, 0.5 * (1 + np.cos(np.pi * (sc - 0.8) / 0.2)), 1.0)
        else:
            raise ValueError(f"unknown pulse shape {self.shape!r}")
        return np.where(inside, self.force_N * g, 0.0)


@dataclass(frozen=True)
class TruthEffects:
    """Parameters of the true hidden effects (zero/None = absent).  Own shapes, see module doc."""

    #: rebound: roll torque A exp(-(s/decay)^p) cos(2 pi f s + phase), s = t - flick end
    rebound_torque_Nm: float = 0.0
    rebound_decay_s: float = 0.05
    rebound_freq_hz: float = 4.0
    rebound_phase_rad: float = 0.0
    rebound_damping_power: float = 1.0
    #: table contact: pitch acceleration held at zero until release_s (ramp over ramp_s); None = no table
    table_release_s: float | None = None
    table_ramp_s: float = 2.0e-3
    #: air drag: tau_i = -c_i sign(w_i) |w_i|^exponent
    drag_c: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_exponent: float = 1.85
    #: toe friction: tangential force mu(t) F(t), mu falling from 1.3 mu to 0.7 mu over the flick
    friction_mu: float = 0.0
    #: inertia: two point masses of mass_kg each at (+-x_m, 0, -z_m)
    extra_mass_kg: float = 0.0
    extra_mass_x_m: float = 0.0
    extra_mass_z_m: float = 0.0


@dataclass(frozen=True)
class TruthBoard:
    """Plate of length/width/mass; inertia tensor (body frame, kg m^2) with the effects' point masses."""

    length_m: float
    width_m: float
    mass_kg: float
    effects: TruthEffects = field(default_factory=TruthEffects)

    @property
    def inertia_tensor(self) -> np.ndarray:
        L, W, m = self.length_m, self.width_m, self.mass_kg
        inertia = np.diag([m * W**2 / 12, m * L**2 / 12, m * (L**2 + W**2) / 12])
        e = self.effects
        if e.extra_mass_kg > 0:
            for sx in (1.0, -1.0):
                d = np.array([sx * e.extra_mass_x_m, 0.0, -e.extra_mass_z_m])
                inertia = inertia + e.extra_mass_kg * (d @ d * np.eye(3) - np.outer(d, d))
        return inertia

    @property
    def total_mass_kg(self) -> float:
        return self.mass_kg + 2 * self.effects.extra_mass_kg


@dataclass(frozen=True)
class TruthSolution:
    """Dense truth samples: times (N,), quaternion body->world (N,4), body rates rad/s (N,3),
    body angular acceleration rad/s^2 (N,3), world CoM acceleration incl. gravity m/s^2 (N,3),
    true force magnitude N (N,)."""

    time_s: np.ndarray
    quat: np.ndarray
    omega_rps: np.ndarray
    omega_dot_rps2: np.ndarray
    acc_world_mps2: np.ndarray
    force_N: np.ndarray


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors (``np.cross`` costs more than the whole right-hand side here)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rotmat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class _Dynamics:
    def __init__(self, board: TruthBoard, flick: TruthFlick) -> None:
        self.board, self.flick, self.e = board, flick, board.effects
        self.inertia = board.inertia_tensor
        self.inv_inertia = np.linalg.inv(self.inertia)
        self.r = np.asarray(flick.point_m, float)
        u = np.asarray(flick.direction, float)
        self.u = u / np.linalg.norm(u)
        rxy = np.array([self.r[0], self.r[1], 0.0])
        n = np.linalg.norm(rxy)
        # tangential direction in the deck plane, perpendicular to the lever arm
        self.t_hat = np.cross([0.0, 0.0, 1.0], rxy / n) if n > 1e-9 else np.zeros(3)

    def mu(self, t: float) -> float:
        f = self.flick
        s = np.clip((t - f.start_s) / f.duration_s, 0.0, 1.0)
        return self.e.friction_mu * (1.3 - 0.6 * s)

    def contact(self, t: float) -> float:
        """1 while the table holds pitch, 0 once released (linear ramp)."""
        rel = self.e.table_release_s
        if rel is None:
            return 0.0
        return float(np.clip((rel - t) / self.e.table_ramp_s + 0.5, 0.0, 1.0))

    def accel(self, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        q, w = y[0:4], y[4:7]
        R = _rotmat(q)
        F = float(self.flick.force(t))
        f_body = R.T @ (F * self.u)
        f_fric = self.mu(t) * F * self.t_hat if F > 0 else np.zeros(3)
        tau = _cross(self.r, f_body + f_fric)
        e = self.e
        if e.rebound_torque_Nm != 0.0 and t >= self.flick.end_s:
            s = t - self.flick.end_s
            tau[0] += (
                e.rebound_torque_Nm
                * np.exp(-((s / e.rebound_decay_s) ** e.rebound_damping_power))
                * np.cos(2 * np.pi * e.rebound_freq_hz * s + e.rebound_phase_rad)
            )
        c = np.asarray(e.drag_c, float)
        if np.any(c):
            tau = tau - c * np.sign(w) * np.abs(w) ** e.drag_exponent
        wdot = self.inv_inertia @ (tau - _cross(w, self.inertia @ w))
        hold = self.contact(t)
        if hold > 0:
            wdot[1] *= 1.0 - hold
        acc = (R @ f_fric + F * self.u) / self.board.total_mass_kg + np.array([0.0, 0.0, -GRAVITY_MPS2])
        return wdot, acc, F

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        q, w = y[0:4], y[4:7]
        wdot, acc, _ = self.accel(t, y)
        qw, qx, qy, qz = q
        p, qq, rr = w
        qdot = 0.5 * np.array(
            [
                -qx * p - qy * qq - qz * rr,
                qw * p + qy * rr - qz * qq,
                qw * qq - qx * rr + qz * p,
                qw * rr + qx * qq - qy * p,
            ]
        )
        # keep |q| = 1 without a renormalising step: a stabilising term (zero on the manifold)
        qdot = qdot + 10.0 * (1.0 - q @ q) * q
        return np.concatenate([qdot, wdot, y[10:13], acc])


def simulate_truth(
    board: TruthBoard,
    flick: TruthFlick,
    times_s: np.ndarray,
    quat0: np.ndarray = (1.0, 0.0, 0.0, 0.0),
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> TruthSolution:
    """Integrate the true flip from rest at ``quat0`` and sample it at ``times_s`` (increasing).

    The integration is split at every discontinuity (flick start and end, table
    release ramp) so DOP853's error control never steps across one.
    """
    times = np.asarray(times_s, float)
    dyn = _Dynamics(board, flick)
    cuts = {flick.start_s, flick.end_s}
    if board.effects.table_release_s is not None:
        rel, ramp = board.effects.table_release_s, board.effects.table_ramp_s
        cuts |= {rel - ramp / 2, rel + ramp / 2}
    edges = sorted(c for c in cuts if times[0] < c < times[-1])
    edges = [times[0], *edges, times[-1]]
    y = np.concatenate([np.asarray(quat0, float), np.zeros(9)])
    states = np.empty((len(times), 13))
    done = np.zeros(len(times), bool)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (times >= a) & (times <= b) & ~done
        max_step = flick.duration_s / 20 if a < flick.end_s and b > flick.start_s else np.inf
        # evaluate at the segment's samples AND its end (the next segment starts there)
        t_eval = np.append(times[sel], b) if sel.any() and times[sel][-1] < b else times[sel]
        if not len(t_eval):
            t_eval = np.array([b])
        sol = solve_ivp(
            dyn.rhs, (a, b), y, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step
        )
        if not sol.success:
            raise RuntimeError(f"truth integration failed: {sol.message}")
        if sel.any():
            states[sel] = sol.y.T[: sel.sum()]
            done |= sel
        y = sol.y[:, -1]
    quat = states[:, 0:4] / np.linalg.norm(states[:, 0:4], axis=1, keepdims=True)
    wdot = np.empty((len(times), 3))
    acc = np.empty((len(times), 3))
    force = np.empty(len(times))
    for k, t in enumerate(times):
        wdot[k], acc[k], force[k] = dyn.accel(t, states[k])
    return TruthSolution(times, quat, states[:, 4:7], wdot, acc, force)
