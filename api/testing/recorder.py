"""A synthetic MPU6050 recorder: a true trajectory in, a `Recording` out.

`TruthTrajectory` is what the board really did (any times, any source: the
dynamics model through `truth_from_model`, or another simulator).  `record`
applies the sensor model of `RecorderConfig` to it:

- resampling at ``fs_hz`` with Gaussian interval jitter, timestamps rounded to
  ``timestamp_resolution_s`` (Arduino ``millis()``: 1 ms, floored);
- the gyro reads ``M_g omega + bias + noise`` with ``M_g = I + diag(scale) +
  cross-axis``; the accelerometer reads the specific force at the sensor
  position ``r`` (paper eq 19 turned around):
  ``f = R^T (a_com - g_world) + omega_dot x r + omega x (omega x r)``, through
  its own scale, cross-axis, bias and noise;
- quantisation to int16 counts (16.4 LSB per deg/s at +-2000 deg/s, 2048 LSB
  per g at +-16 g, scaled for other ranges) and clipping at full scale, with
  saturation flags;
- optionally a rest period prepended and a landing impact appended.

Frames: body = sensor axes (a mounting rotation is the ``gyro_misalignment``
effect of the model, already in ``TruthTrajectory.gyro_rps``).  Units: SI in
the truth (s, rad/s, rad/s^2, m/s^2), the recording in g and deg/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from kickflip.dynamics.effects import LAYOUT
from kickflip.dynamics.experiment import Experiment, Sensor
from kickflip.dynamics.integrators import ForceFn, make_grid, step_forces
from kickflip.dynamics.model import GRAVITY_MPS2, get_model
from kickflip.dynamics.rotations import quat_from_rotvec, quat_multiply, quat_normalize
from kickflip.dynamics.simulate import (
    PAPER_FLIGHT_AFTER_START_S,
    flick_force,
    initial_state,
    output_times,
    theta_for,
)
from kickflip.sensing.recording import INT16_MAX, INT16_MIN, Recording

G_UP = np.array([0.0, 0.0, GRAVITY_MPS2])


@dataclass(frozen=True)
class TruthTrajectory:
    """What the board did, sampled at ``time_s`` (N,), s, increasing.

    ``quat`` (N, 4) body-to-world (w, x, y, z); ``omega_rps`` (N, 3) body angular
    velocity, rad/s; ``omega_dot_rps2`` (N, 3) its derivative, rad/s^2 (None:
    taken by finite differences); ``acc_world_mps2`` (N, 3) the kinematic
    acceleration of the centre of mass in the world frame, m/s^2, gravity
    included (0 when the board rests on the table, (0, 0, -9.81) in free fall);
    ``force_N`` (N,) flick force or None; ``gyro_rps`` (N, 3) what an ideal gyro
    reads (sensor effects of the model applied), None = ``omega_rps``.
    """

    time_s: np.ndarray
    quat: np.ndarray
    omega_rps: np.ndarray
    omega_dot_rps2: np.ndarray | None
    acc_world_mps2: np.ndarray
    force_N: np.ndarray | None = None
    gyro_rps: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, float)
        if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("TruthTrajectory.time_s must be strictly increasing, at least 2 samples")
        n = len(t)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "quat", quat_normalize(np.asarray(self.quat, float).reshape(n, 4)))
        omega = np.asarray(self.omega_rps, float).reshape(n, 3)
        object.__setattr__(self, "omega_rps", omega)
        wd = np.gradient(omega, t, axis=0) if self.omega_dot_rps2 is None else self.omega_dot_rps2
        object.__setattr__(self, "omega_dot_rps2", np.asarray(wd, float).reshape(n, 3))
        object.__setattr__(self, "acc_world_mps2", np.asarray(self.acc_world_mps2, float).reshape(n, 3))
        if self.force_N is not None:
            object.__setattr__(self, "force_N", np.asarray(self.force_N, float).reshape(n))
        if self.gyro_rps is not None:
            object.__setattr__(self, "gyro_rps", np.asarray(self.gyro_rps, float).reshape(n, 3))

    @property
    def n(self) -> int:
        return len(self.time_s)

    def at(self, times_s: np.ndarray) -> TruthTrajectory:
        """The trajectory at other times inside its span: linear in rates and accelerations,
        normalised linear interpolation of the quaternion (accurate on a dense truth)."""
        ts = np.asarray(times_s, float)
        if ts[0] < self.time_s[0] - 1e-12 or ts[-1] > self.time_s[-1] + 1e-12:
            raise ValueError("times outside the truth trajectory")
        k = np.clip(np.searchsorted(self.time_s, ts, side="right") - 1, 0, self.n - 2)
        a = ((ts - self.time_s[k]) / (self.time_s[k + 1] - self.time_s[k]))[:, None]

        def lin(x: np.ndarray | None) -> np.ndarray | None:
            if x is None:
                return None
            x2 = x.reshape(self.n, -1)
            out = (1 - a) * x2[k] + a * x2[k + 1]
            return out.reshape((len(ts),) + x.shape[1:])

        q0, q1 = self.quat[k], self.quat[k + 1]
        q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
        return TruthTrajectory(
            time_s=ts,
            quat=quat_normalize((1 - a) * q0 + a * q1),
            omega_rps=lin(self.omega_rps),
            omega_dot_rps2=lin(self.omega_dot_rps2),
            acc_world_mps2=lin(self.acc_world_mps2),
            force_N=lin(self.force_N),
            gyro_rps=lin(self.gyro_rps),
        )

    def shifted(self, dt_s: float) -> TruthTrajectory:
        """The same trajectory with all times moved by ``dt_s``."""
        return TruthTrajectory(
            self.time_s + dt_s,
            self.quat,
            self.omega_rps,
            self.omega_dot_rps2,
            self.acc_world_mps2,
            self.force_N,
            self.gyro_rps,
        )


def concat_truth(parts: Sequence[TruthTrajectory]) -> TruthTrajectory:
    """Join trajectories in time order (a time not after the previous part's end is dropped).

    A part without ``force_N`` contributes zero force, one without ``gyro_rps`` its
    ``omega_rps``, if any other part has them."""
    kept: list[tuple[TruthTrajectory, np.ndarray]] = []
    t_last = -np.inf
    for p in parts:
        keep = p.time_s > t_last + 1e-12
        if keep.any():
            kept.append((p, keep))
            t_last = p.time_s[keep][-1]
    has_force = any(p.force_N is not None for p, _ in kept)
    has_gyro = any(p.gyro_rps is not None for p, _ in kept)

    def cat(get) -> np.ndarray:
        return np.concatenate([get(p)[k] for p, k in kept])

    return TruthTrajectory(
        cat(lambda p: p.time_s),
        cat(lambda p: p.quat),
        cat(lambda p: p.omega_rps),
        cat(lambda p: p.omega_dot_rps2),
        cat(lambda p: p.acc_world_mps2),
        cat(lambda p: p.force_N if p.force_N is not None else np.zeros(p.n)) if has_force else None,
        cat(lambda p: p.gyro_rps if p.gyro_rps is not None else p.omega_rps) if has_gyro else None,
    )


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class LandingImpact:
    """A landing appended after the end of the truth: the board hits the ground.

    The body rates collapse exponentially with time constant ``rate_decay_s``
    (the attitude follows them exactly), and the centre of mass feels a
    half-sine upward deceleration of ``peak_g`` (g) lasting ``pulse_s``, then
    rests (kinematic acceleration 0).  ``after_s`` is how long is recorded after
    the impact.
    """

    peak_g: float = 8.0
    pulse_s: float = 0.008
    rate_decay_s: float = 0.012
    after_s: float = 0.15


@dataclass(frozen=True)
class RecorderConfig:
    """The MPU6050 and its Arduino logger.

    Timing: ``fs_hz`` nominal sample rate, Hz; ``jitter_ms`` standard deviation of
    the sample interval, ms (Gaussian; intervals kept above 0.3 / fs_hz);
    ``timestamp_resolution_s`` logged stamps are floored to this (1 ms =
    ``millis()``; 0 = exact; None = ``millis()`` up to 500 Hz, ``micros()`` above,
    as a logger faster than 1 kHz must; stamps are kept strictly increasing).
    Gyro: ``gyro_noise_dps`` white noise std per sample, deg/s (datasheet about
    0.05); ``gyro_bias_dps`` constant bias, deg/s; ``gyro_scale`` scale-factor
    errors (fractions, x/y/z); ``cross_axis`` cross-axis sensitivities
    (fractions: xy, xz, yx, yz, zx, zy, where ``ij`` is the share of rate j in
    the reading of axis i).  Accelerometer: ``acc_noise_g`` white noise std, g;
    ``acc_bias_g``, g; ``acc_scale``, ``acc_cross_axis`` as for the gyro.
    ``sensor_position_m`` IMU position in the body frame (from the centre of
    mass), m.  ``gyro_range_dps``, ``accel_range_g`` full scales; ``quantise``
    rounds to int16 counts; ``clip`` clips at full scale.  ``force_noise_N``,
    ``force_resolution_N`` the FSR channel (only if the truth has a force).
    ``delay_ms`` the sensor's output delay, ms (the MPU6050's low-pass filter, see
    `dynamics.experiment.Sensor`): each sample reads the motion ``delay_ms`` before
    its sampling instant (a pure delay; the first samples hold the start); the
    force channel is not delayed.
    ``rest_s`` rest prepended before the truth (s; 0 = the truth already
    starts with its rest); ``landing`` an impact appended after the truth (None:
    the recording ends in flight or the truth holds its own landing).
    """

    fs_hz: float = 200.0
    jitter_ms: float = 1.0
    timestamp_resolution_s: float | None = None
    gyro_noise_dps: float = 0.05
    acc_noise_g: float = 0.004
    gyro_bias_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cross_axis: tuple[float, float, float, float, float, float] = (0.0,) * 6
    acc_bias_g: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc_cross_axis: tuple[float, float, float, float, float, float] = (0.0,) * 6
    sensor_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_range_dps: float = 2000.0
    accel_range_g: float = 16.0
    quantise: bool = True
    clip: bool = True
    force_noise_N: float = 0.0
    force_resolution_N: float = 0.01
    delay_ms: float = 0.0
    rest_s: float = 0.3
    landing: LandingImpact | None = field(default_factory=LandingImpact)

    @property
    def stamp_resolution_s(self) -> float:
        """The timestamp resolution in use, s."""
        if self.timestamp_resolution_s is not None:
            return self.timestamp_resolution_s
        return 1e-3 if self.fs_hz <= 500.0 else 1e-6

    @property
    def sensor(self) -> Sensor:
        return Sensor(self.sensor_position_m, self.gyro_range_dps, self.accel_range_g)


def error_matrix(scale: Sequence[float], cross: Sequence[float]) -> np.ndarray:
    """``I + diag(scale) + off-diagonal cross-axis`` (order xy, xz, yx, yz, zx, zy)."""
    m = np.eye(3) + np.diag(np.asarray(scale, float))
    for (i, j), c in zip(((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)), cross, strict=True):
        m[i, j] += c
    return m


def datasheet_config(rng: np.random.Generator, **changes: object) -> RecorderConfig:
    """A config with sensor errors drawn from the MPU6050 datasheet spreads: bias up to
    +-20 deg/s, scale +-3 %, cross-axis +-2 % (uniform); ``changes`` override fields."""
    from dataclasses import replace

    cfg = RecorderConfig(
        gyro_bias_dps=tuple(rng.uniform(-20, 20, 3)),
        gyro_scale=tuple(rng.uniform(-0.03, 0.03, 3)),
        cross_axis=tuple(rng.uniform(-0.02, 0.02, 6)),
    )
    return replace(cfg, **changes)


# --------------------------------------------------------------------------- truth from the model


def truth_from_model(
    exp: Experiment,
    model: str = "rigid",
    theta: np.ndarray | None = None,
    force: tuple[ForceFn, Sequence[float]] | None = None,
    t_end_s: float | None = None,
    times_s: np.ndarray | None = None,
    fs_hz: float = 2000.0,
    effects: Sequence[str] = (),
    values: dict[str, float] | None = None,
    max_step_s: float = 5e-4,
) -> TruthTrajectory:
    """The experiment's flip through the dynamics model, as a dense truth.

    Times: ``times_s`` if given, else from 0 to ``t_end_s`` (default: flick start
    + 0.424 s, the seed paper's recording) at ``fs_hz``.  The force is the
    experiment's pulse or ``force = (force_fn, breakpoints)``; ``theta`` (or
    ``effects``/``values``) the model parameters.  ``omega_dot`` and ``a_com``
    come from the model's ``accel`` Function; before the force first acts the
    board rests on the table (``a_com = 0``).  The model's ``gyro`` Function
    gives ``gyro_rps`` (sensor effects of theta applied).
    """
    m = get_model(model)
    if theta is None:
        theta = theta_for(exp, effects, values, model)
    theta = np.asarray(theta, float)
    force_fn, edges = force if force is not None else flick_force(exp, theta)
    if times_s is None:
        if t_end_s is None:
            t_end_s = exp.flick.start_s + PAPER_FLIGHT_AFTER_START_S
        times_s = output_times(t_end_s, fs_hz)
    times = np.asarray(times_s, float)
    prepend = times[0] > 0
    t_out = np.concatenate([[0.0], times]) if prepend else times
    grid = make_grid(t_out, edges, max_step_s)
    from kickflip.dynamics.integrators import integrate

    x = integrate(m, initial_state(exp, model), grid, step_forces(force_fn, grid), theta)
    xs = x[grid.out_index][1:] if prepend else x[grid.out_index]
    n = len(times)
    f_out = np.asarray(force_fn(times), float).reshape(n)
    wdot, a_com = m.accel.map(n)(xs.T, f_out[None, :], times[None, :], theta)
    wdot, a_com = np.asarray(wdot).T, np.asarray(a_com).T
    # the table supports the board until the force first acts
    fk = np.asarray(force_fn(grid.t_s), float)
    on = np.nonzero(fk > 0)[0]
    t_contact_end = grid.t_s[on[0]] if len(on) else np.inf
    a_com = np.where((times < t_contact_end)[:, None], 0.0, a_com)
    quat = np.asarray(m.quat.map(n)(xs.T)).T
    omega = m.layout.rates_of(xs)
    gyro = np.asarray(m.gyro.map(n)(xs.T, theta)).T
    return TruthTrajectory(times, quat, omega, wdot, a_com, f_out, gyro)


def flick_end_of(theta: np.ndarray) -> float:
    """The flick end time stored in a parameter vector, s."""
    return float(theta[LAYOUT.index["flick_end_s"]])


# --------------------------------------------------------------------------- recording


def rest_truth(q0: np.ndarray, t0_s: float, t1_s: float, dt_s: float = 1e-3) -> TruthTrajectory:
    """The board lying still at attitude ``q0`` from ``t0_s`` to ``t1_s``."""
    t = np.linspace(t0_s, t1_s, max(2, int(np.ceil((t1_s - t0_s) / dt_s)) + 1))
    n = len(t)
    z = np.zeros((n, 3))
    return TruthTrajectory(t, np.tile(q0, (n, 1)), z, z, z, None, None)


def landing_truth(end: TruthTrajectory, impact: LandingImpact, dt_s: float = 2.5e-4) -> TruthTrajectory:
    """The impact segment after the last sample of ``end`` (see `LandingImpact`)."""
    t_land = end.time_s[-1]
    q_l, w_l = end.quat[-1], end.omega_rps[-1]
    g_l = end.gyro_rps[-1] if end.gyro_rps is not None else w_l
    tau = impact.rate_decay_s
    d = np.arange(0.0, impact.after_s + 0.5 * dt_s, dt_s)
    decay = np.exp(-d / tau)[:, None]
    omega = w_l * decay
    quat = quat_multiply(q_l, quat_from_rotvec(w_l * tau * (1 - decay)))
    pulse = np.where(d < impact.pulse_s, np.sin(np.pi * d / impact.pulse_s), 0.0)
    acc = np.zeros((len(d), 3))
    acc[:, 2] = impact.peak_g * GRAVITY_MPS2 * pulse
    return TruthTrajectory(t_land + d, quat, omega, -omega / tau, acc, None, g_l * decay)


def _sample_times(t0: float, t1: float, cfg: RecorderConfig, rng: np.random.Generator) -> np.ndarray:
    period = 1.0 / cfg.fs_hz
    n_max = int(np.ceil((t1 - t0) / (0.3 * period))) + 2
    dt = (
        period + rng.normal(0.0, cfg.jitter_ms * 1e-3, n_max) if cfg.jitter_ms > 0 else np.full(n_max, period)
    )
    dt = np.maximum(dt, 0.3 * period)
    t = t0 + np.concatenate([[0.0], np.cumsum(dt)])
    return t[t <= t1 + 1e-12]


def _stamps(true_t: np.ndarray, res: float) -> np.ndarray:
    if res <= 0:
        return true_t.copy()
    s = np.floor(true_t / res + 1e-9) * res
    k = np.arange(len(s)) * res
    return np.maximum.accumulate(s - k) + k  # strictly increasing by at least one step


def _quantise(v: np.ndarray, lsb: float, cfg: RecorderConfig) -> tuple[np.ndarray, np.ndarray]:
    counts = v * lsb
    sat = (counts >= INT16_MAX - 0.5) | (counts <= INT16_MIN + 0.5)
    if cfg.quantise:
        counts = np.round(counts)
    if cfg.clip:
        counts = np.clip(counts, INT16_MIN, INT16_MAX)
    else:
        sat = np.zeros_like(sat)
    return counts / lsb, sat


def record(
    truth: TruthTrajectory,
    config: RecorderConfig | None = None,
    rng: np.random.Generator | None = None,
    source: str = "<synthetic>",
) -> Recording:
    """Turn a true trajectory into what the MPU6050 logger writes (see the module doc).

    The truth is resampled from its first to its last time (after a prepended
    rest of ``config.rest_s`` and before an appended ``config.landing``); the
    first logged stamp is 0.  ``Recording.true_time_s`` holds the true sampling
    instants on the same clock, so ``full_truth(truth, config).at(rec.true_time_s)``
    is the true state at each sampling instant (the readings show it ``delay_ms`` earlier).
    """
    cfg = config or RecorderConfig()
    rng = rng or np.random.default_rng()
    full = full_truth(truth, cfg)
    true_t = _sample_times(full.time_s[0], full.time_s[-1], cfg, rng)
    # the IMU's readings lag by its filter's delay; the FSR is read directly (not delayed)
    s = full.at(np.maximum(true_t - cfg.delay_ms * 1e-3, full.time_s[0]))
    force_true = full.at(true_t).force_N if cfg.delay_ms > 0 else s.force_N
    n = len(true_t)
    sensor = cfg.sensor
    r = np.asarray(cfg.sensor_position_m, float)

    w_read = s.gyro_rps if s.gyro_rps is not None else s.omega_rps
    gyro = np.degrees(w_read @ error_matrix(cfg.gyro_scale, cfg.cross_axis).T)
    gyro += np.asarray(cfg.gyro_bias_dps) + rng.normal(0.0, cfg.gyro_noise_dps, (n, 3))

    rot = _rotmats(s.quat)
    f_body = np.einsum("nji,nj->ni", rot, s.acc_world_mps2 + G_UP)
    w, wd = s.omega_rps, s.omega_dot_rps2
    f_body += np.cross(wd, r) + np.cross(w, np.cross(w, r))
    acc = (f_body / GRAVITY_MPS2) @ error_matrix(cfg.acc_scale, cfg.acc_cross_axis).T
    acc += np.asarray(cfg.acc_bias_g) + rng.normal(0.0, cfg.acc_noise_g, (n, 3))

    gyro, gyro_sat = _quantise(gyro, sensor.gyro_lsb_per_dps, cfg)
    acc, acc_sat = _quantise(acc, sensor.accel_lsb_per_g, cfg)

    force = None
    if force_true is not None:
        force = force_true + (rng.normal(0.0, cfg.force_noise_N, n) if cfg.force_noise_N > 0 else 0.0)
        force = np.maximum(force, 0.0)
        if cfg.force_resolution_N > 0:
            force = np.round(force / cfg.force_resolution_N) * cfg.force_resolution_N

    t0 = full.time_s[0]
    return Recording(
        time_s=_stamps(true_t - t0, cfg.stamp_resolution_s),
        acc_g=acc,
        gyro_dps=gyro,
        force_N=force,
        source=source,
        gyro_saturated=gyro_sat,
        acc_saturated=acc_sat,
        true_time_s=true_t - t0,
    )


def full_truth(truth: TruthTrajectory, config: RecorderConfig) -> TruthTrajectory:
    """The truth with the config's rest prepended and landing appended, starting at time 0."""
    parts = []
    t_start = truth.time_s[0]
    if config.rest_s > 0:
        if np.linalg.norm(truth.omega_rps[0]) > 1e-6:
            raise ValueError("rest_s > 0 but the truth does not start at rest (omega != 0)")
        parts.append(rest_truth(truth.quat[0], t_start - config.rest_s, t_start))
    parts.append(truth)
    if config.landing is not None:
        parts.append(landing_truth(truth, config.landing))
    full = concat_truth(parts) if len(parts) > 1 else truth
    return full.shifted(-full.time_s[0])


def _rotmats(q: np.ndarray) -> np.ndarray:
    from kickflip.dynamics.rotations import quat_to_matrix

    return quat_to_matrix(q)
