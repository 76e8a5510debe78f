"""The rest window at the start of a recording: gyro bias, gyro noise, initial tilt.

A recording starts with the board at rest (spec section 3).  The window runs
from the first sample until the first sign of motion: the gyro leaving its
initial level, the specific-force vector leaving its initial value, or the
flick force rising.  Thresholds are multiples of the noise measured in a
short seed window at the very start, with floors at a few sensor counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.rotations import gravity_tilt
from kickflip.sensing.recording import Recording

#: shortest rest window, s and samples
MIN_REST_S = 0.1
MIN_REST_SAMPLES = 10
#: motion thresholds: this many robust standard deviations of the seed window ...
MOTION_SIGMAS = 8.0
#: ... but never below these floors (several counts of the MPU6050 at full range)
GYRO_FLOOR_DPS = 3.0
ACC_FLOOR_G = 0.1
FORCE_FLOOR_N = 0.2
#: the seed window must look like rest: |a| within this of 1 g, gyro spread below this
REST_GRAVITY_TOLERANCE_G = 0.3
REST_MAX_GYRO_SPREAD_DPS = 5.0


@dataclass(frozen=True)
class RestCalibration:
    """What the rest window tells: samples ``[start_index, end_index)``, gyro bias
    and noise (deg/s, sensor axes, std at rest), the mean specific force (g) and
    the initial roll and pitch from gravity (paper eqs 21-22, radians)."""

    start_index: int
    end_index: int
    gyro_bias_dps: np.ndarray
    gyro_noise_dps: np.ndarray
    acc_mean_g: np.ndarray
    roll_rad: float
    pitch_rad: float

    @property
    def n(self) -> int:
        return self.end_index - self.start_index


def _robust_std(x: np.ndarray) -> np.ndarray:
    return 1.4826 * np.median(np.abs(x - np.median(x, axis=0)), axis=0)


def motion_onset(rec: Recording) -> tuple[int, int]:
    """``(seed_n, onset)``: the seed window length and the index of the first moving sample
    (``rec.n`` if the board never moves).  Raises `InputError` if the start is not at rest."""
    t = rec.time_s
    seed_n = max(MIN_REST_SAMPLES, int(np.searchsorted(t, t[0] + MIN_REST_S)))
    if rec.n < seed_n + 2:
        raise InputError(f"{rec.source}: too short for a rest window ({rec.n} samples)")
    g0, a0 = rec.gyro_dps[:seed_n], rec.acc_g[:seed_n]
    gmed, amed = np.median(g0, axis=0), np.median(a0, axis=0)
    anorm = float(np.linalg.norm(amed))
    if abs(anorm - 1.0) > REST_GRAVITY_TOLERANCE_G:
        raise InputError(
            f"{rec.source}: no rest window at the start: the accelerometer reads {anorm:.2f} g "
            f"over the first {t[seed_n - 1] - t[0]:.3f} s (1 g expected at rest)"
        )
    spread = float(np.max(np.ptp(g0, axis=0)))
    if spread > REST_MAX_GYRO_SPREAD_DPS * 4 or float(np.max(_robust_std(g0))) > REST_MAX_GYRO_SPREAD_DPS:
        raise InputError(
            f"{rec.source}: no rest window at the start: the gyro varies by {spread:.1f} deg/s "
            f"over the first {t[seed_n - 1] - t[0]:.3f} s"
        )
    g_thr = np.maximum(MOTION_SIGMAS * _robust_std(g0), GYRO_FLOOR_DPS)
    a_thr = max(MOTION_SIGMAS * float(np.max(_robust_std(a0))), ACC_FLOOR_G)
    moving = np.any(np.abs(rec.gyro_dps - gmed) > g_thr, axis=1)
    moving |= np.linalg.norm(rec.acc_g - amed, axis=1) > a_thr
    if rec.force_N is not None:
        f0 = rec.force_N[:seed_n]
        moving |= rec.force_N - np.median(f0) > max(MOTION_SIGMAS * float(_robust_std(f0)), FORCE_FLOOR_N)
    # motion = two moving samples in a row (a lone spike at rest is noise)
    both = moving[:-1] & moving[1:]
    onset = int(np.argmax(both)) if both.any() else rec.n
    return seed_n, onset


def calibrate_rest(rec: Recording) -> RestCalibration:
    """Find the initial rest window and measure bias, noise and tilt there."""
    seed_n, onset = motion_onset(rec)
    end = onset - 1  # the sample just before the onset may already move a little
    if end < seed_n:
        dur = rec.time_s[max(onset, 1) - 1] - rec.time_s[0]
        raise InputError(
            f"{rec.source}: no rest window at the start: the board moves after {dur:.3f} s "
            f"(at t = {rec.time_s[min(onset, rec.n - 1)]:.3f} s); a recording must start with at least "
            f"{MIN_REST_S} s at rest"
        )
    g, a = rec.gyro_dps[:end], rec.acc_g[:end]
    acc_mean = a.mean(axis=0)
    roll, pitch = gravity_tilt(acc_mean)
    return RestCalibration(
        start_index=0,
        end_index=end,
        gyro_bias_dps=g.mean(axis=0),
        gyro_noise_dps=g.std(axis=0, ddof=1),
        acc_mean_g=acc_mean,
        roll_rad=float(roll),
        pitch_rad=float(pitch),
    )
