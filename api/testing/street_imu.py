"""The IMU of the street-session generator: mounting, sensor errors, sampling, logger artefacts.

A 6-axis IMU somewhere under the deck (off the centre of mass), mounted in a signed axis permutation
(what ``[sensor] axes`` states: board x, y, z as signed sensor axes) plus an unstated tilt of a few
degrees.  Board vectors map to sensor readings as ``v_sensor = P^T R_tilt^T v_board`` where ``P`` is
the permutation (``v_board = P v_mount``) and ``R_tilt`` the tilt (ZYX Euler angles ``tilt_deg`` =
roll, pitch, yaw).  The accelerometer reads the specific force at the sensor,
``f = R^T (a - g) + dw/dt x r + w x (w x r)``, in g; the gyro the body rate in deg/s.  Then: scale
and cross-axis errors, bias (the gyro's drifting slowly), saturation of the analogue front end at
full scale, the sensor's digital low-pass filter, white noise, quantisation to 16-bit counts,
sampling at jittered instants, and the logger's artefacts: held repeats (a row repeating the last
values, as BLE loggers write), all-zero dropout rows and gaps.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfilt
from scipy.spatial.transform import Rotation

from kickflip.testing.street_trick import GRAVITY_MPS2

AXIS_NAMES = ("x", "y", "z")


def proper_axes() -> list[tuple[str, str, str]]:
    """The 24 signed axis permutations that are proper rotations (a right-handed sensor)."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            for i in range(3):
                m[i, perm[i]] = signs[i]
            if np.linalg.det(m) > 0:
                out.append(
                    tuple(("-" if s < 0 else "") + AXIS_NAMES[p] for p, s in zip(perm, signs, strict=True))
                )
    return out


def axes_matrix(axes: tuple[str, str, str]) -> np.ndarray:
    """``P`` with ``v_board = P v_mount`` for ``axes`` (board x, y, z as signed sensor axes)."""
    m = np.zeros((3, 3))
    for i, a in enumerate(axes):
        m[i, AXIS_NAMES.index(a[-1])] = -1.0 if a.startswith("-") else 1.0
    return m


@dataclass(frozen=True)
class ImuConfig:
    """The IMU and its logger (units in the names)."""

    rate_hz: float
    axes: tuple[str, str, str]
    tilt_deg: tuple[float, float, float]
    position_m: tuple[float, float, float]
    position_given: bool
    gyro_range_dps: float
    accel_range_g: float
    lpf_hz: float
    gyro_bias_dps: tuple[float, float, float]
    gyro_drift_dps_per_sqrt_s: float
    gyro_noise_dps: float  # rms per sample
    accel_bias_g: tuple[float, float, float]
    accel_noise_g: float
    gyro_scale: tuple[float, float, float]
    accel_scale: tuple[float, float, float]
    cross_axis: float
    jitter_frac: float  # std of the sample instants, as a fraction of the period
    stamp_resolution_s: float
    held_prob: float
    dropout_prob: float
    n_gaps: int

    def mount(self) -> np.ndarray:
        """``M`` with ``v_sensor = M v_board``."""
        tilt = Rotation.from_euler("ZYX", np.radians(self.tilt_deg[::-1])).as_matrix()
        return axes_matrix(self.axes).T @ tilt.T


def draw_imu(rng: np.random.Generator, **options) -> ImuConfig:
    """An IMU within realistic ranges; any field may be given in ``options``."""
    rate = float(
        options.get("rate_hz") or rng.choice([100.0, 100.0, 104.0, 200.0, 250.0, 400.0, 500.0, 1000.0])
    )
    slow = rate <= 120
    all_axes = proper_axes()
    axes = tuple(options.get("axes") or all_axes[int(rng.integers(len(all_axes)))])
    gyro_range = float(
        options.get("gyro_range_dps") or rng.choice([2000.0, 4000.0, 1000.0], p=[0.75, 0.1, 0.15])
    )
    accel_range = float(
        options.get("accel_range_g") or rng.choice([16.0, 8.0, 4.0, 32.0], p=[0.55, 0.15, 0.2, 0.1])
    )
    values = {
        "rate_hz": rate,
        "axes": axes,
        "tilt_deg": tuple(float(v) for v in rng.uniform(-4.0, 4.0, 3)),
        "position_m": (
            float(rng.uniform(-0.32, 0.32)),
            float(rng.uniform(-0.08, 0.08)),
            float(rng.uniform(-0.045, -0.005)),
        ),
        "position_given": bool(rng.random() < 0.3),
        "gyro_range_dps": gyro_range,
        "accel_range_g": accel_range,
        "lpf_hz": float(min(rng.uniform(0.25, 0.45) * rate, rng.uniform(150.0, 260.0))),
        "gyro_bias_dps": tuple(float(v) for v in rng.uniform(-3.0, 3.0, 3)),
        "gyro_drift_dps_per_sqrt_s": float(rng.uniform(0.0, 0.03)),
        "gyro_noise_dps": float(rng.uniform(0.004, 0.015) * math.sqrt(rate / 2.0)),
        "accel_bias_g": tuple(float(v) for v in rng.uniform(-0.04, 0.04, 3)),
        "accel_noise_g": float(rng.uniform(100e-6, 300e-6) * math.sqrt(rate / 2.0)),
        "gyro_scale": tuple(float(v) for v in rng.uniform(-0.02, 0.02, 3)),
        "accel_scale": tuple(float(v) for v in rng.uniform(-0.02, 0.02, 3)),
        "cross_axis": float(rng.uniform(0.0, 0.01)),
        "jitter_frac": float(rng.uniform(0.0, 0.15)),
        "stamp_resolution_s": 1e-3 if (rate <= 250 and rng.random() < 0.4) else 1e-6,
        "held_prob": float(
            rng.uniform(0.0, 0.35) if slow else (rng.uniform(0.0, 0.05) if rng.random() < 0.2 else 0.0)
        ),
        "dropout_prob": float(rng.uniform(0.0, 0.002) if rng.random() < 0.4 else 0.0),
        "n_gaps": int(rng.integers(1, 4) if rng.random() < 0.3 else 0),
    }
    for key in ("tilt_deg", "position_m", "position_given", "held_prob", "dropout_prob", "n_gaps", "lpf_hz"):
        if key in options and options[key] is not None:
            values[key] = options[key]
    return ImuConfig(**values)


def sample_times(
    cfg: ImuConfig, t0: float, t1: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """True sample instants (jittered) and their logged time stamps (strictly increasing)."""
    period = 1.0 / cfg.rate_hz
    n = int((t1 - t0) / period)
    true = t0 + period * (np.arange(n) + 0.5) + rng.normal(0.0, cfg.jitter_frac * period, n)
    true = np.sort(np.clip(true, t0, t1))
    res = cfg.stamp_resolution_s
    stamps = np.floor(true / res) * res
    keep = np.concatenate([[True], np.diff(stamps) > res / 2])
    return true[keep], stamps[keep]


def _error_matrix(scale: tuple[float, float, float], cross: float, rng: np.random.Generator) -> np.ndarray:
    m = np.eye(3) + np.diag(scale)
    off = rng.uniform(-cross, cross, (3, 3))
    np.fill_diagonal(off, 0.0)
    return m + off


@dataclass(frozen=True)
class ImuOutput:
    """What the logger wrote, and the noise-free readings at the same instants."""

    time_s: np.ndarray
    acc_g: np.ndarray
    gyro_dps: np.ndarray
    true_time_s: np.ndarray
    clean_acc_g: np.ndarray  # sensor frame, noise-free, unfiltered, unclipped
    clean_gyro_dps: np.ndarray
    held_rows: int
    dropout_rows: int
    gaps: tuple[tuple[float, float], ...]


def record(
    cfg: ImuConfig,
    grid_t: np.ndarray,
    omega: np.ndarray,
    domega: np.ndarray,
    f_com_body: np.ndarray,
    rng: np.random.Generator,
    keep_out: list[tuple[float, float]],
) -> ImuOutput:
    """Sense the board's motion on the uniform grid (body rate, angular acceleration, specific force
    at the centre of mass, SI) and log it; gaps are placed outside ``keep_out``."""
    r = np.asarray(cfg.position_m)
    f_sensor = f_com_body + np.cross(domega, r) + np.cross(omega, np.cross(omega, r))
    mount = cfg.mount()
    gyro_true = np.degrees(omega) @ mount.T
    acc_true = (f_sensor / GRAVITY_MPS2) @ mount.T
    dt = float(grid_t[1] - grid_t[0])
    n = grid_t.size
    drift = np.cumsum(rng.normal(0.0, cfg.gyro_drift_dps_per_sqrt_s * math.sqrt(dt), (n, 3)), axis=0)
    gyro = (
        gyro_true @ _error_matrix(cfg.gyro_scale, cfg.cross_axis, rng).T
        + np.asarray(cfg.gyro_bias_dps)
        + drift
    )
    acc = acc_true @ _error_matrix(cfg.accel_scale, cfg.cross_axis, rng).T + np.asarray(cfg.accel_bias_g)
    gyro = np.clip(gyro, -cfg.gyro_range_dps * 1.05, cfg.gyro_range_dps * 1.05)  # analogue front end
    acc = np.clip(acc, -cfg.accel_range_g * 1.05, cfg.accel_range_g * 1.05)
    sos = butter(2, cfg.lpf_hz, fs=1.0 / dt, output="sos")
    gyro = sosfilt(sos, gyro, axis=0)
    acc = sosfilt(sos, acc, axis=0)
    true_t, stamps = sample_times(cfg, float(grid_t[0]), float(grid_t[-1]), rng)

    def at(x: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(true_t, grid_t, x[:, k]) for k in range(3)], axis=1)

    gyro_s = at(gyro) + rng.normal(0.0, cfg.gyro_noise_dps, (true_t.size, 3))
    acc_s = at(acc) + rng.normal(0.0, cfg.accel_noise_g, (true_t.size, 3))
    g_lsb = cfg.gyro_range_dps / 32768.0
    a_lsb = cfg.accel_range_g / 32768.0
    gyro_s = np.clip(np.round(gyro_s / g_lsb), -32768, 32767) * g_lsb
    acc_s = np.clip(np.round(acc_s / a_lsb), -32768, 32767) * a_lsb
    clean_acc = at(acc_true)
    clean_gyro = at(gyro_true)
    # logger artefacts
    m = true_t.size
    held = rng.random(m) < cfg.held_prob
    held[0] = False
    idx = np.arange(m)
    idx[held] = 0
    idx = np.maximum.accumulate(idx)
    gyro_s = gyro_s[idx]
    acc_s = acc_s[idx]
    drop = rng.random(m) < cfg.dropout_prob
    drop[0] = False
    gyro_s[drop] = 0.0
    acc_s[drop] = 0.0
    keep = np.ones(m, bool)
    gaps = []
    for _ in range(cfg.n_gaps):
        for _attempt in range(50):
            a = rng.uniform(grid_t[0] + 1.0, grid_t[-1] - 1.0)
            b = a + rng.uniform(0.05, 0.5)
            if all(b + 1.0 < lo or a - 1.0 > hi for lo, hi in keep_out):
                keep &= ~((true_t >= a) & (true_t < b))
                gaps.append((round(a, 4), round(b, 4)))
                break
    return ImuOutput(
        time_s=stamps[keep],
        acc_g=acc_s[keep],
        gyro_dps=gyro_s[keep],
        true_time_s=true_t[keep],
        clean_acc_g=clean_acc[keep],
        clean_gyro_dps=clean_gyro[keep],
        held_rows=int(np.count_nonzero(held & keep & ~drop)),
        dropout_rows=int(np.count_nonzero(drop & keep)),
        gaps=tuple(gaps),
    )
