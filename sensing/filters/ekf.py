"""The attitude filter that survives a kickflip: an error-state quaternion EKF (the default
estimator, ``ekf-rts``, is this filter with its Rauch-Tung-Striebel backward pass).

- State: attitude quaternion and gyro bias; covariance of the 6 error states.
- Propagation: the gyro (rest bias removed, saturated runs repaired) through
  the exact per-interval rotation with coning correction (`sensing.filters.gyro`).
- Accelerometer: corrected for the lever arm (paper eq 19,
  ``a = a_measured - omega x (omega x r) - omega_dot x r``, with ``omega_dot``
  from differences of the smoothed gyro and ``r`` the experiment's sensor
  position), then used as a gravity direction only where the board is
  quasi-static: ``| |a| - 1 g |`` below ``gate_g`` over a few neighbouring
  samples, no axis at full scale, and (for flips) outside the flick-to-landing
  window.  In free flight the accelerometer reads about 0 g and is ignored;
  the measurement noise grows with the deviation from 1 g.
- Gyro saturation: in free flight a sample with one axis at full scale is
  solved from the conserved energy and angular momentum of torque-free
  rotation (the board's inertia, constants from the unsaturated flight
  samples); other short runs are refilled by a cubic spline; the process noise
  of refilled samples grows with the size of the refill.
- In motion that is not free flight (a board carried or turned by hand), the
  accelerometer is low-passed (zero-phase, time constant ``inertial_lowpass_s``)
  in the frame of the gyro-integrated attitude, where linear accelerations
  average out, and rotated back: a weak gravity reference (the idea of VQF,
  Laidig and Seel 2023, done offline).
- Timestamps: ``millis()`` jitter enters as process noise proportional to the
  rate (``timing_sigma_s``).
- Optionally (``smoother``) a Rauch-Tung-Striebel backward pass over the forward
  pass's stored gains (offline smoothing).

The per-sample recursion is a compiled CasADi step under ``mapaccum``
(`sensing.filters.ekf_kernel`); everything else is vectorised numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.experiment import Sensor
from kickflip.dynamics.model import GRAVITY_MPS2
from kickflip.sensing.cubic_spline import not_a_knot_spline
from kickflip.sensing.events import Events
from kickflip.sensing.filters import ekf_kernel
from kickflip.sensing.filters.butterworth import butterworth2, filtfilt
from kickflip.sensing.filters.common import Attitude, initial_quat
from kickflip.sensing.recording import Recording, gyro_full_scale_dps
from kickflip.sensing.rest import RestCalibration, calibrate_rest


@dataclass(frozen=True)
class EkfConfig:
    """Settings of the default filter (units in the names).

    ``gate_g``: accelerometer used only where ``| |a| - 1 g |`` stays below this
    (and the rate below ``gate_rate_dps``) for ``gate_window_s`` either side;
    ``innovation_chi2``: updates further from the prediction than this many
    variances are skipped, but after ``reset_s`` of such disagreement the tilt
    is re-levelled from gravity; ``inertial_lowpass_s``: in motion (outside the
    quasi-static samples and the flip window) the gravity direction comes from
    the accelerometer low-passed with this time constant in the gyro-integrated
    frame, with noise ``lowpass_sigma_g`` (None: no updates in motion; never
    used on a flip, i.e. when events are given); ``acc_sigma_g``: noise of the
    gravity direction (g, ~rad) at exactly 1 g, growing by ``deviation_gain``
    times the deviation; ``gyro_noise_dps``: per-sample gyro noise (None: the
    rest noise, at least ``min_gyro_noise_dps``); ``bias_walk_dps_per_sqrt_s``:
    gyro bias random walk; ``timing_sigma_s``: timestamp uncertainty (rate times
    it is process noise); ``initial_tilt_sigma_deg``, ``initial_bias_sigma_dps``:
    the prior (None: from the rest window length); ``settle_s``: after the
    landing impact the accelerometer stays off this long; ``smooth_samples``:
    moving-average width for omega_dot; ``sensor_position_m``: lever arm, body
    frame, m; ``gyro_range_dps``: full scale; ``inertia_kgm2``: principal inertia
    of the board (repairs saturated samples in free flight; None: spline only);
    ``smoother``: after the forward pass, a backward Rauch-Tung-Striebel pass so that
    every sample uses the whole recording (offline; its cost against the forward pass alone is
    measured in benchmarks/RESULTS.md, "Attitude estimation", throughput; the default
    estimator ``ekf-rts`` sets it: it matters when an error accumulated without
    accelerometer help, e.g. a saturated gyro or a scale error through a flight, is
    revealed by the tilt after the landing).
    """

    gate_g: float = 0.1
    gate_window_s: float = 0.05
    gate_rate_dps: float = 50.0
    innovation_chi2: float = 16.0
    reset_s: float = 0.2
    inertial_lowpass_s: float | None = 3.0
    lowpass_sigma_g: float = 0.05
    acc_sigma_g: float = 0.03
    deviation_gain: float = 3.0
    gyro_noise_dps: float | None = None
    min_gyro_noise_dps: float = 0.05
    bias_walk_dps_per_sqrt_s: float = 0.0005
    timing_sigma_s: float = 2e-4
    initial_tilt_sigma_deg: float = 1.0
    initial_bias_sigma_dps: float | None = None
    settle_s: float = 0.1
    smooth_samples: int = 3
    sensor_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_range_dps: float = 2000.0
    inertia_kgm2: tuple[float, float, float] | None = None
    smoother: bool = False
    compiled: bool = True


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` index ranges of the True runs of a boolean vector."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0], strict=True))


def repair_saturation(
    time_s: np.ndarray,
    omega_dps: np.ndarray,
    saturated: np.ndarray,
    full_scale_dps: float,
    flight: np.ndarray | None = None,
    inertia_kgm2: tuple[float, float, float] | None = None,
    max_spline_s: float = 0.03,
) -> tuple[np.ndarray, np.ndarray]:
    """Refill saturated gyro samples (bias-corrected rates, deg/s); returns the repaired
    rates and the size of each refill (N, 3), deg/s.

    In free flight (``flight`` mask, with the board's principal inertia) a sample with one
    axis at full scale is solved from the two conserved quantities of torque-free
    rotation, the energy ``sum I_i w_i^2`` and the squared angular momentum
    ``sum I_i^2 w_i^2``, whose values come from the unsaturated flight samples (or, when
    the whole flight is saturated, from Euler's torque-free equations of the two measured
    axes, which are linear in the clipped rate: `_constants_from_euler`).  Other
    runs up to ``max_spline_s`` long are refilled by a cubic spline through the
    unsaturated samples; longer ones stay at full scale (a lower bound of the rate).
    Refills never fall below full scale.
    """
    out = np.array(omega_dps, float)
    refill = np.zeros_like(out)
    if not saturated.any():
        return out, refill
    clipped = out.copy()
    done = np.zeros_like(saturated)
    one_axis = saturated.sum(axis=1) == 1
    if flight is not None and inertia_kgm2 is not None:
        inertia = np.asarray(inertia_kgm2, float)
        free = flight & ~saturated.any(axis=1)
        target = flight & one_axis
        w = np.radians(out)
        constants = None
        if free.sum() >= 3 and target.any():
            constants = (
                np.median((inertia * w[free] ** 2).sum(axis=1)),
                np.median(((inertia * w[free]) ** 2).sum(axis=1)),
            )
        elif target.sum() >= 5:
            constants = _constants_from_euler(time_s, w, inertia, saturated, target)
        if constants is not None:
            energy, momentum = constants
            for k in np.nonzero(target)[0]:
                i = int(np.argmax(saturated[k]))
                others = [j for j in range(3) if j != i]
                e_rest = float(np.sum(inertia[others] * w[k, others] ** 2))
                l_rest = float(np.sum((inertia[others] * w[k, others]) ** 2))
                cands = [(energy - e_rest) / inertia[i], (momentum - l_rest) / inertia[i] ** 2]
                w2 = np.mean([c for c in cands if c > 0]) if any(c > 0 for c in cands) else 0.0
                value = np.degrees(np.sqrt(w2)) * np.sign(out[k, i])
                out[k, i] = value if abs(value) > full_scale_dps else out[k, i]
                done[k, i] = True
    for axis in range(3):
        todo = saturated[:, axis] & ~done[:, axis]
        ok = ~saturated[:, axis]
        if not todo.any() or ok.sum() < 4:
            continue
        for a, b in _runs(todo):
            if time_s[min(b, len(time_s) - 1)] - time_s[max(a - 1, 0)] > max_spline_s:
                continue
            guess = not_a_knot_spline(time_s[ok], out[ok, axis], time_s[a:b])
            sign = np.sign(out[a:b, axis])
            out[a:b, axis] = sign * np.maximum(np.abs(guess) * (np.sign(guess) == sign), full_scale_dps)
    refill = np.abs(out - clipped)
    return out, refill


def _constants_from_euler(
    time_s: np.ndarray, w: np.ndarray, inertia: np.ndarray, saturated: np.ndarray, target: np.ndarray
) -> tuple[float, float] | None:
    """Energy and squared momentum of a flight whose every sample has one axis clipped.

    Torque-free, ``I_j w_dot_j = (I_{j+1} - I_{j+2}) w_{j+1} w_{j+2}``: the two equations of the
    measured axes are linear in the clipped rate; their least-squares solution per sample gives
    the totals, whose medians are returned (rad/s units, kg m^2)."""
    # derivative over +-3 ms: millis() stamps make sample-to-sample differences too noisy
    n = len(time_s)
    h = max(1, int(round(0.003 / float(np.median(np.diff(time_s))))))
    lo, hi = np.maximum(np.arange(n) - h, 0), np.minimum(np.arange(n) + h, n - 1)
    wd = (w[hi] - w[lo]) / (time_s[hi] - time_s[lo])[:, None]
    energies, momenta = [], []
    for k in np.nonzero(target)[0]:
        i = int(np.argmax(saturated[k]))
        num = den = 0.0
        for j in range(3):
            if j == i:
                continue
            a, b = (j + 1) % 3, (j + 2) % 3
            m = b if a == i else a  # the measured rate in the product w_a w_b
            coef = (inertia[a] - inertia[b]) * w[k, m]
            num += inertia[j] * wd[k, j] * coef
            den += coef * coef
        if den <= 0:
            continue
        wk = w[k].copy()
        wk[i] = num / den
        energies.append(float(np.sum(inertia * wk**2)))
        momenta.append(float(np.sum((inertia * wk) ** 2)))
    if len(energies) < 5:
        return None
    return float(np.median(energies)), float(np.median(momenta))


def _moving_average(x: np.ndarray, width: int) -> np.ndarray:
    if width <= 1 or len(x) < width:
        return x
    kernel = np.ones(width) / width
    pad = width // 2
    xp = np.pad(x, ((pad, width - 1 - pad), (0, 0)), mode="edge")
    return np.stack([np.convolve(xp[:, i], kernel, mode="valid") for i in range(x.shape[1])], axis=1)


def lever_arm_corrected(
    time_s: np.ndarray, omega_rps: np.ndarray, acc_g: np.ndarray, r_m: np.ndarray, smooth: int = 3
) -> np.ndarray:
    """Paper eq 19: the specific force at the centre of mass, g, from the sensor's."""
    r = np.asarray(r_m, float)
    if not np.any(r):
        return np.array(acc_g, float)
    wd = np.gradient(_moving_average(omega_rps, smooth), time_s, axis=0)
    lever = np.cross(wd, r) + np.cross(omega_rps, np.cross(omega_rps, r))
    return acc_g - lever / GRAVITY_MPS2


def as_flights(events: Events | Sequence[Events] | None) -> tuple[Events, ...]:
    """The flights of a recording: none, the one flip of a lab recording, or every trick of a session."""
    if events is None:
        return ()
    return (events,) if isinstance(events, Events) else tuple(events)


def flight_mask(time_s: np.ndarray, events: Events | Sequence[Events] | None) -> np.ndarray | None:
    """True from each flight's start to its landing impact (None without flights)."""
    flights = as_flights(events)
    if not flights:
        return None
    mask = np.zeros(len(time_s), bool)
    for ev in flights:
        landing = ev.landing_s if ev.landing_s is not None else np.inf
        mask |= (time_s >= ev.flight_start_s) & (time_s < landing)
    return mask


def accel_off_mask(
    time_s: np.ndarray, events: Events | Sequence[Events] | None, settle_s: float
) -> np.ndarray:
    """True from each flick (or pop) start to ``settle_s`` after its landing: no gravity reference there."""
    off = np.zeros(len(time_s), bool)
    for ev in as_flights(events):
        end = ev.landing_s + settle_s if ev.landing_s is not None else np.inf
        off |= (time_s >= ev.flick_start_s) & (time_s < end)
    return off


def accel_gate(
    acc_c: np.ndarray,
    speed_dps: np.ndarray,
    cfg: EkfConfig,
    saturated: np.ndarray,
    time_s: np.ndarray,
    events: Events | Sequence[Events] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(use, r_var)``: where the gravity direction is trusted, and its variance (rad^2)."""
    norm = np.linalg.norm(acc_c, axis=1)
    dev = np.abs(norm - 1.0)
    ok = (dev < cfg.gate_g) & ~saturated.any(axis=1)
    ok &= speed_dps < cfg.gate_rate_dps
    # quasi-static: the condition holds over +-gate_window_s (a run of samples, via cumulative sums)
    # (window in samples from the median interval: cheaper than a search on long recordings)
    k = int(round(cfg.gate_window_s / float(np.median(np.diff(time_s[:100_000]))))) if len(time_s) > 1 else 0
    bad = np.concatenate([[0], np.cumsum(~ok)])
    idx = np.arange(len(ok))
    lo = np.maximum(idx - k, 0)
    hi = np.minimum(idx + k + 1, len(ok))
    ok = (bad[hi] - bad[lo]) == 0
    ok &= ~accel_off_mask(time_s, events, cfg.settle_s)
    r_var = (cfg.acc_sigma_g + cfg.deviation_gain * dev) ** 2
    return ok, r_var


def _rotate_back(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q)^T v`` for unit quaternions (N, 4) and vectors (N, 3), without building matrices."""
    w, ux, uy, uz = q[:, 0], -q[:, 1], -q[:, 2], -q[:, 3]
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    # t = 2 u x v; v' = v + w t + u x t (explicit components: np.cross is slow on long arrays)
    tx, ty, tz = 2 * (uy * vz - uz * vy), 2 * (uz * vx - ux * vz), 2 * (ux * vy - uy * vx)
    return np.stack(
        [vx + w * tx + uy * tz - uz * ty, vy + w * ty + uz * tx - ux * tz, vz + w * tz + ux * ty - uy * tx],
        axis=1,
    )


def inertial_lowpass(q: np.ndarray, a_frame: np.ndarray, tau_s: float, fs_hz: float) -> np.ndarray:
    """Low-pass the accelerometer given in the frame of ``q`` (zero-phase 2nd-order Butterworth with
    time constant ``tau_s``) and rotate it back to the sensor frame, g."""
    fc = 1.0 / (2 * np.pi * tau_s)
    if len(a_frame) < 16 or fc >= 0.45 * fs_hz:
        return _rotate_back(q, a_frame)
    b, a = butterworth2(fc, fs_hz)
    return _rotate_back(q, filtfilt(b, a, a_frame))


def ekf_attitude(
    rec: Recording,
    rest: RestCalibration | None = None,
    events: Events | Sequence[Events] | None = None,
    config: EkfConfig | None = None,
    yaw_rad: float = 0.0,
    q0: np.ndarray | None = None,
) -> Attitude:
    """The default filter over a recording (rest window at its start, or ``q0`` given).

    ``events`` (from `sensing.events.detect_events`) switches the accelerometer
    off from the flick start to ``settle_s`` after the landing; without them the
    gate on ``|a|`` alone decides.  A sequence of events (the tricks of a session,
    `sensing.sessions.trick_events`) switches it off around each flight; between
    them the low-passed gravity reference of motion is used, with the flights'
    samples bridged so that their 0 g does not leak into it.
    """
    cfg = config or EkfConfig()
    if rest is None:
        rest = calibrate_rest(rec)
    t = rec.time_s
    full_scale = gyro_full_scale_dps(Sensor(gyro_range_dps=cfg.gyro_range_dps))
    flight = flight_mask(t, events)
    gyro, refill = repair_saturation(
        t,
        rec.gyro_dps - rest.gyro_bias_dps,
        rec.gyro_saturated,
        full_scale - np.abs(rest.gyro_bias_dps).max(),
        flight,
        cfg.inertia_kgm2,
    )
    omega = np.radians(gyro)
    acc_c = lever_arm_corrected(t, omega, rec.acc_g, np.asarray(cfg.sensor_position_m), cfg.smooth_samples)
    speed = np.linalg.norm(omega, axis=1)
    use, r_var = accel_gate(acc_c, np.degrees(speed), cfg, rec.acc_saturated, t, events)
    z = acc_c / np.maximum(np.linalg.norm(acc_c, axis=1, keepdims=True), 1e-9)

    n = rec.n
    dt = np.diff(t, prepend=t[0])
    sig_g = np.radians(
        cfg.gyro_noise_dps
        if cfg.gyro_noise_dps is not None
        else max(float(np.max(rest.gyro_noise_dps)), cfg.min_gyro_noise_dps)
    )
    extra = (speed * cfg.timing_sigma_s) ** 2 + (np.radians(refill.max(axis=1)) * dt) ** 2
    base = (sig_g * np.maximum(dt, 1e-12)) ** 2
    q_scale = 1.0 + extra / base

    col = ekf_kernel.INPUT  # the kernel's input columns by name
    u = np.zeros((n, col.size))
    u[1:, col["w0"]] = omega[:-1]
    u[0, col["w0"]] = omega[0]
    u[:, col["w1"]] = omega
    u[:, col["dt_s"]] = dt
    u[:, col["gravity"]] = z
    u[:, col["r_var"]] = r_var
    u[:, col["use"]] = use
    u[:, col["q_scale"]] = q_scale

    tilt_var = np.radians(cfg.initial_tilt_sigma_deg) ** 2
    bias_sigma = (
        cfg.initial_bias_sigma_dps
        if cfg.initial_bias_sigma_dps is not None
        else max(float(np.max(rest.gyro_noise_dps)) / np.sqrt(max(rest.n, 1)), 0.01)
    )
    diag = [tilt_var, tilt_var, 1e-8, *([np.radians(bias_sigma) ** 2] * 3)]
    x0 = ekf_kernel.initial_state(initial_quat(rest, yaw_rad) if q0 is None else q0, diag)
    noise = ekf_kernel.NOISE.pack(
        gyro_sigma=float(sig_g),
        bias_walk=float(np.radians(cfg.bias_walk_dps_per_sqrt_s)),
        gate_chi2=cfg.innovation_chi2,
        reset_s=cfg.reset_s,
    )
    # the low-passed reference is for motion without free fall; in a flip recording (events
    # given) the flight's 0 g and the flick would leak into it, and rest/landing suffice
    session = events is not None and not isinstance(events, Events)
    if cfg.inertial_lowpass_s is not None and (events is None or session):
        # gyro only: the frame the accelerometer is low-passed in
        s_in, s_out = ekf_kernel.STRAPDOWN_INPUT, ekf_kernel.STRAPDOWN_OUTPUT
        strap = np.zeros((n, s_in.size))
        for field in ("w0", "w1", "dt_s"):  # the gyro inputs as the filter's
            strap[:, s_in[field]] = u[:, col[field]]
        strap[:, s_in["acc"]] = acc_c
        sd = ekf_kernel.run_strapdown(x0[ekf_kernel.STATE["q"]], strap, compiled=cfg.compiled)
        a_frame = sd[:, s_out["acc_frame"]]
        off = accel_off_mask(t, events, cfg.settle_s)
        if off.any() and (~off).sum() >= 2:
            # the tricks' pop, flight and landing bridged by the gravity either side
            a_frame = a_frame.copy()
            for i in range(3):
                a_frame[off, i] = np.interp(t[off], t[~off], a_frame[~off, i])
        a_low = inertial_lowpass(sd[:, s_out["q"]], a_frame, cfg.inertial_lowpass_s, rec.fs_hz)
        low_dev = np.abs(np.linalg.norm(a_low, axis=1) - 1.0)
        loose = ~use & (low_dev < cfg.gate_g) & ~rec.acc_saturated.any(axis=1) & ~off
        u[loose, col["gravity"]] = a_low[loose] / np.linalg.norm(a_low[loose], axis=1, keepdims=True)
        u[loose, col["r_var"]] = cfg.lowpass_sigma_g**2
        u[loose, col["use"]] = 1.0
        use = use | loose
    run = ekf_kernel.run_smoothed if cfg.smoother else ekf_kernel.run
    y = run(x0, u, tuple(noise), compiled=cfg.compiled)
    out = ekf_kernel.OUTPUT
    bias = np.degrees(y[:, out["bias"]]) + rest.gyro_bias_dps
    name = "ekf-rts" if cfg.smoother else "ekf"
    return Attitude(t, y[:, out["q"]], name, gyro_bias_dps=bias, accel_used=use.astype(bool))
