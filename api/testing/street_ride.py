"""Riding between tricks, for the street-session generator: the board's own kinematics on a uniform grid.

Standing still (the rider's sway only), pushing off, cruising with carving (heading from a sum of slow
sinusoids, the deck leaning into the turn), road vibration (band-limited noise in the three body
rates and the vertical acceleration, scaled with speed and roughness), bumps (a crack under the front
truck, then under the rear: each truck's height a short raised cosine, the centre of mass at their mean,
the pitch from their difference) and curb drops (the nose dips over the edge, a short near-free fall of
board and rider, the wheels hit).  None of these is a trick.  World z up, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kickflip.testing.street_trick import GRAVITY_MPS2


@dataclass(frozen=True)
class Bump:
    """A crack or stone: the front truck rises ``height_m`` at ``time_s`` for ``duration_s``."""

    time_s: float
    height_m: float
    duration_s: float


@dataclass(frozen=True)
class CurbDrop:
    """Rolling off a curb of ``height_m`` at ``time_s`` (the front wheels leave the edge)."""

    time_s: float
    height_m: float
    feet_share: float  # fraction of gravity the rider's feet still press with during the fall
    impact_s: float


@dataclass(frozen=True)
class RidePlan:
    """Riding over ``[0, duration_s]``: still stretches, speeds, carving, roughness, bumps, curbs."""

    duration_s: float
    still: tuple[tuple[float, float], ...]  # (start_s, end_s) when the board stands still
    cruise_mps: float
    carve_amp_rps: tuple[float, ...]
    carve_hz: tuple[float, ...]
    carve_phase: tuple[float, ...]
    lean_gain: float
    slope_amp_rad: float
    slope_hz: float
    rough_rate_dps: float  # rms of the vibration's body rates at the cruise speed
    rough_acc_g: float  # rms of the vibration's vertical acceleration at the cruise speed
    push_period_s: float
    push_mps2: float
    heading0_rad: float
    wheelbase_m: float
    bumps: tuple[Bump, ...] = field(default_factory=tuple)
    curbs: tuple[CurbDrop, ...] = field(default_factory=tuple)

    def moving(self, t: np.ndarray) -> np.ndarray:
        """0 while still, 1 while riding, with 0.8 s smooth transitions."""
        m = np.ones_like(t)
        for a, b in self.still:
            s_out = np.clip((t - b) / 0.8, 0.0, 1.0)
            s_in = np.clip((a - t) / 0.8, 0.0, 1.0)
            inside = 1.0 - np.maximum(s_out * s_out * (3 - 2 * s_out), s_in * s_in * (3 - 2 * s_in))
            m = np.minimum(m, 1.0 - inside)
        return m


@dataclass(frozen=True)
class RideSignals:
    """Riding on the grid: Euler angles and rates of the smooth motion (no vibration), the vibration
    angles and rates (to add, scaled by an envelope), the horizontal speed, and the vertical
    acceleration of the centre of mass from bumps, curbs and vibration."""

    time_s: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    droll: np.ndarray
    dpitch: np.ndarray
    dyaw: np.ndarray
    vib_angles: np.ndarray  # (N, 3) roll, pitch, yaw
    vib_rates: np.ndarray  # (N, 3)
    vib_env: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray  # along the direction of travel
    vertical_mps2: np.ndarray  # bumps and curbs
    vib_vertical_mps2: np.ndarray
    moving: np.ndarray


def _band_noise(
    rng: np.random.Generator, n: int, dt: float, lo_hz: float, hi_hz: float, peak_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit-rms band-limited noise x on the grid with its exact integral and derivative (spectral)."""
    freq = np.fft.rfftfreq(n, dt)
    shape = np.exp(-0.5 * (np.log(np.maximum(freq, 1e-9) / peak_hz) / 0.5) ** 2)
    shape[(freq < lo_hz) | (freq > hi_hz)] = 0.0
    spec = (rng.normal(size=freq.size) + 1j * rng.normal(size=freq.size)) * shape
    x = np.fft.irfft(spec, n)
    scale = 1.0 / max(float(np.std(x)), 1e-12)
    iw = 2j * np.pi * freq
    integ = np.fft.irfft(np.where(freq > 0, spec / np.where(iw == 0, 1.0, iw), 0.0), n)
    deriv = np.fft.irfft(spec * iw, n)
    return x * scale, integ * scale, deriv * scale


def ride_signals(plan: RidePlan, t: np.ndarray, rng: np.random.Generator) -> RideSignals:
    """The riding of ``plan`` on the uniform grid ``t``."""
    dt = float(t[1] - t[0])
    n = t.size
    moving = plan.moving(t)
    # speed: pushes while riding, a slow drift, zero while still
    push = np.maximum(np.sin(2 * np.pi * t / plan.push_period_s), 0.0) ** 4
    cruise = plan.cruise_mps * (1.0 + 0.15 * np.sin(2 * np.pi * t / 23.0 + 1.0))
    speed = moving * cruise * (1.0 + 0.04 * push * plan.push_mps2)
    accel = np.gradient(speed, dt)
    # carving: heading rate from sinusoids while moving
    rate = moving * sum(
        a * np.sin(2 * np.pi * f * t + p)
        for a, f, p in zip(plan.carve_amp_rps, plan.carve_hz, plan.carve_phase, strict=True)
    )
    yaw = plan.heading0_rad + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    roll = np.clip(plan.lean_gain * speed * rate / GRAVITY_MPS2, -0.2, 0.2)
    pitch = plan.slope_amp_rad * np.sin(2 * np.pi * plan.slope_hz * t)
    vertical = np.zeros(n)
    for bump in plan.bumps:
        v = max(float(np.interp(bump.time_s, t, speed)), 0.5)
        lag = plan.wheelbase_m / v
        front = _raised_cosine(t, bump.time_s, bump.duration_s) * bump.height_m
        rear = _raised_cosine(t, bump.time_s + lag, bump.duration_s) * bump.height_m
        pitch = pitch - (front - rear) / plan.wheelbase_m
        vertical = vertical + np.gradient(np.gradient(0.5 * (front + rear), dt), dt)
    for curb in plan.curbs:
        v = max(float(np.interp(curb.time_s, t, speed)), 0.8)
        lag = plan.wheelbase_m / v
        g_eff = GRAVITY_MPS2 * (1.0 - curb.feet_share)
        fall = math.sqrt(2.0 * curb.height_m / g_eff)
        t_rear = curb.time_s + lag
        dip = math.atan(min(0.5 * g_eff * lag**2, curb.height_m) / plan.wheelbase_m)
        nose = np.interp(
            t,
            [curb.time_s, t_rear, t_rear + fall, t_rear + fall + 0.05],
            [0.0, dip, 0.3 * dip, 0.0],
        )
        pitch = pitch + _smooth(nose, 0.01, dt)
        box = _smooth(((t >= t_rear) & (t < t_rear + fall)).astype(float), 0.004, dt)
        land = _half_sine(t, t_rear + fall, curb.impact_s)
        vertical = vertical - g_eff * box + land * g_eff * fall / (2.0 * curb.impact_s / np.pi)
    d_roll = np.gradient(roll, dt)
    d_pitch = np.gradient(pitch, dt)
    d_yaw = rate
    # vibration: body rates (rad/s) with their integrals; vertical acceleration
    env = moving * np.clip(speed / max(plan.cruise_mps, 0.1), 0.0, 1.5)
    env = np.maximum(env, 0.03)  # the rider's sway while still
    vib_angles = np.empty((n, 3))
    vib_rates = np.empty((n, 3))
    for k, (lo, hi, peak, gain) in enumerate(
        ((6.0, 150.0, 35.0, 1.0), (6.0, 150.0, 25.0, 1.3), (3.0, 60.0, 12.0, 0.5))
    ):
        x, integ, _ = _band_noise(rng, n, dt, lo, hi, peak * rng.uniform(0.7, 1.4))
        r_rms = math.radians(plan.rough_rate_dps) * gain
        vib_rates[:, k] = x * r_rms
        vib_angles[:, k] = integ * r_rms
    az, _, _ = _band_noise(rng, n, dt, 8.0, 200.0, rng.uniform(30.0, 70.0))
    vib_vertical = az * plan.rough_acc_g * GRAVITY_MPS2
    return RideSignals(
        time_s=t,
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        droll=d_roll,
        dpitch=d_pitch,
        dyaw=d_yaw,
        vib_angles=vib_angles,
        vib_rates=vib_rates,
        vib_env=env,
        speed_mps=speed,
        accel_mps2=accel,
        vertical_mps2=vertical,
        vib_vertical_mps2=vib_vertical,
        moving=moving,
    )


def _raised_cosine(t: np.ndarray, start: float, duration: float) -> np.ndarray:
    s = (t - start) / duration
    return np.where((s > 0) & (s < 1), 0.5 * (1.0 - np.cos(2 * np.pi * np.clip(s, 0, 1))), 0.0)


def _half_sine(t: np.ndarray, start: float, duration: float) -> np.ndarray:
    s = (t - start) / duration
    return np.where((s > 0) & (s < 1), np.sin(np.pi * np.clip(s, 0, 1)), 0.0)


def _smooth(x: np.ndarray, width_s: float, dt: float) -> np.ndarray:
    k = max(3, int(round(width_s / dt)))
    w = np.hanning(k + 2)[1:-1]
    return np.convolve(x, w / w.sum(), mode="same")


def draw_ride(
    rng: np.random.Generator,
    duration_s: float,
    wheelbase_m: float,
    still_first: bool,
    stop_mid: bool,
    avoid: list[tuple[float, float]] | None = None,
) -> RidePlan:
    """Draw riding over ``duration_s``: a still start when ``still_first``, a stop mid-session when
    ``stop_mid``; bumps and curb drops are placed outside ``avoid`` (the tricks' windows), so may be
    added later with `place_obstacles`."""
    still = []
    if still_first:
        still.append((-10.0, rng.uniform(1.5, 5.0)))
    if stop_mid and duration_s > 25:
        a = rng.uniform(0.4, 0.7) * duration_s
        still.append((a, a + rng.uniform(2.0, 6.0)))
    n_carve = 3
    return RidePlan(
        duration_s=duration_s,
        still=tuple(still),
        cruise_mps=rng.uniform(2.0, 5.0),
        carve_amp_rps=tuple(rng.uniform(0.05, 0.35, n_carve)),
        carve_hz=tuple(rng.uniform(0.12, 0.6, n_carve)),
        carve_phase=tuple(rng.uniform(0, 2 * np.pi, n_carve)),
        lean_gain=rng.uniform(0.2, 0.6),
        slope_amp_rad=math.radians(rng.uniform(0.0, 2.5)),
        slope_hz=rng.uniform(0.01, 0.05),
        rough_rate_dps=rng.uniform(1.5, 8.0),
        rough_acc_g=rng.uniform(0.08, 0.5),
        push_period_s=rng.uniform(1.5, 3.0),
        push_mps2=rng.uniform(0.5, 2.0),
        heading0_rad=rng.uniform(-np.pi, np.pi),
        wheelbase_m=wheelbase_m,
    )


def riding_intervals(plan: RidePlan) -> list[tuple[float, float]]:
    """The stretches of ``[0, duration_s]`` where the board is rolling at speed."""
    edges = [(max(a, 0.0) - 0.8, b + 0.8) for a, b in plan.still]
    out = []
    t0 = 0.0
    for a, b in sorted(edges):
        if a > t0:
            out.append((t0, a))
        t0 = max(t0, b)
    if t0 < plan.duration_s:
        out.append((t0, plan.duration_s))
    return [(a, b) for a, b in out if b - a > 0.1]
