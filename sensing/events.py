"""The phases of a flip in a recording: flick, free flight, landing impact.

- Flick start and end: from ``force_N`` when the recording has it (threshold
  crossings of the force pulse, interpolated between samples), else from the
  gyro (onset of rotation extrapolated back to zero rate; end where the
  angular acceleration has fallen below a fraction of its peak).
- Flight: from the first sample after the flick end.
- Landing impact: the first sample in flight where the specific force jumps
  (a spike of several g) and grows, or the rates jump and the rotation
  slows (the board hits the ground and its rotation collapses).  An impact
  arrives in free fall: the specific force rises and the spin is braked.
  The end of a push goes the other way: a board still pushed after an
  early force record has fallen to zero reads a drop of several g as the
  push lets go, and its rates still grow by a push's step a sample; that is
  no landing.  Free flight itself is smooth: torque-free rotation
  changes the rates slowly and the accelerometer reads a near-constant vector
  (about 0 g at the centre of mass, plus the lever-arm terms).

The fit window (`Events.fit_start_index`, `fit_end_index`) runs from the last
sample at or before the flick start to just before the landing impact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.sensing.recording import Recording
from kickflip.sensing.rest import RestCalibration

#: force threshold: this fraction of the peak, but at least FORCE_MIN_N
FORCE_FRACTION = 0.05
FORCE_MIN_N = 0.1
#: a flick must reach this peak force to be detected from force_N
FORCE_PEAK_MIN_N = 0.5
#: gyro onset: rate magnitude above max(this many noise std, GYRO_ONSET_MIN_DPS)
GYRO_ONSET_SIGMAS = 10.0
GYRO_ONSET_MIN_DPS = 5.0
#: gyro flick end: angular acceleration below this fraction of its peak
ACCEL_END_FRACTION = 0.15
#: longest flick the gyro-based detector considers, s
FLICK_MAX_S = 0.1
#: landing: a jump of the specific force of more than this between samples ...
LANDING_ACC_JUMP_G = 2.0
#: ... or a jump of the rates of more than max(this, LANDING_RATE_FRACTION x |rate|)
LANDING_RATE_JUMP_DPS = 150.0
LANDING_RATE_FRACTION = 0.2


@dataclass(frozen=True)
class Events:
    """Times (s, recording clock) of the phases, and the fit window (sample indices,
    end exclusive).  ``landing_s`` is the first sample showing the impact (None if the
    recording ends in flight); ``flick_source`` is "force" or "gyro"."""

    flick_start_s: float
    flick_end_s: float
    landing_s: float | None
    flight_start_s: float
    fit_start_index: int
    fit_end_index: int
    flick_source: str = "force"

    @property
    def flick_duration_s(self) -> float:
        return self.flick_end_s - self.flick_start_s


def _crossing(t: np.ndarray, y: np.ndarray, i: int, level: float) -> float:
    """Time where y crosses ``level`` between samples i and i+1 (linear)."""
    y0, y1 = y[i], y[i + 1]
    if y1 == y0:
        return float(t[i])
    a = np.clip((level - y0) / (y1 - y0), 0.0, 1.0)
    return float(t[i] + a * (t[i + 1] - t[i]))


def _flick_from_force(rec: Recording, rest: RestCalibration) -> tuple[float, float] | None:
    f = rec.force_N
    if f is None:
        return None
    f = f - np.median(f[rest.start_index : rest.end_index])
    i_peak = int(np.argmax(f[rest.end_index :])) + rest.end_index
    peak = float(f[i_peak])
    if peak < FORCE_PEAK_MIN_N:
        return None
    thr = max(FORCE_FRACTION * peak, FORCE_MIN_N)
    below_before = np.nonzero(f[:i_peak] < thr)[0]
    i0 = int(below_before[-1]) if len(below_before) else 0
    below_after = np.nonzero(f[i_peak:] < thr)[0]
    if len(below_after) == 0:
        raise InputError(f"{rec.source}: the flick force never falls back below {thr:.2f} N")
    i1 = int(below_after[0]) + i_peak - 1
    return _crossing(rec.time_s, f, i0, thr), _crossing(rec.time_s, f, i1, thr)


def _flick_from_gyro(rec: Recording, rest: RestCalibration, w: np.ndarray) -> tuple[float, float]:
    t = rec.time_s
    speed = np.linalg.norm(w, axis=1)
    noise = float(np.linalg.norm(rest.gyro_noise_dps))
    thr = max(GYRO_ONSET_SIGMAS * noise, GYRO_ONSET_MIN_DPS)
    moving = np.nonzero(speed[rest.end_index :] > thr)[0]
    if len(moving) == 0:
        raise InputError(
            f"{rec.source}: no flick found: the gyro never exceeds {thr:.1f} deg/s after the rest"
        )
    k = int(moving[0]) + rest.end_index
    if k + 1 < rec.n and speed[k + 1] > speed[k]:
        slope = (speed[k + 1] - speed[k]) / (t[k + 1] - t[k])
        start = float(np.clip(t[k] - speed[k] / slope, t[k - 1], t[k]))
    else:
        start = float(t[k - 1])
    # angular acceleration magnitude per interval, from the first moving sample on
    acc = np.linalg.norm(np.diff(w, axis=0), axis=1) / np.diff(t)
    # the flick is short: look for its peak within FLICK_MAX_S of the onset (not at the landing)
    seg = acc[k - 1 : max(int(np.searchsorted(t, t[k] + FLICK_MAX_S)), k + 1)]
    i_peak = int(np.argmax(seg))
    low = np.nonzero(seg[i_peak:] < ACCEL_END_FRACTION * seg[i_peak])[0]
    j = (int(low[0]) + i_peak if len(low) else len(seg) - 1) + k - 1
    return start, float(t[j])


def _landing(rec: Recording, w: np.ndarray, i_flight: int) -> int | None:
    if i_flight + 1 >= rec.n:
        return None
    da = np.linalg.norm(np.diff(rec.acc_g, axis=0), axis=1)  # da[k-1] = |a_k - a_{k-1}|
    rises = np.diff(np.linalg.norm(rec.acc_g, axis=1)) > 0  # |a_k| > |a_{k-1}|
    dw = np.linalg.norm(np.diff(w, axis=0), axis=1)
    speed = np.linalg.norm(w, axis=1)
    rate_thr = np.maximum(LANDING_RATE_JUMP_DPS, LANDING_RATE_FRACTION * speed[:-1])
    slows = np.diff(speed) < 0
    hit = ((da > LANDING_ACC_JUMP_G) & rises) | ((dw > rate_thr) & slows)
    hit[:i_flight] = False  # only jumps into samples after the first flight sample
    idx = np.nonzero(hit)[0]
    return int(idx[0]) + 1 if len(idx) else None


def detect_events(rec: Recording, rest: RestCalibration) -> Events:
    """Flick, flight and landing of a recording whose rest window is ``rest``."""
    t = rec.time_s
    w = rec.gyro_dps - rest.gyro_bias_dps
    flick = _flick_from_force(rec, rest)
    source = "force"
    if flick is None:
        flick, source = _flick_from_gyro(rec, rest, w), "gyro"
    start, end = flick
    i_flight = int(np.searchsorted(t, end - 1e-12))
    if i_flight >= rec.n:
        raise InputError(f"{rec.source}: the recording ends during the flick (at {t[-1]:.3f} s)")
    k_land = _landing(rec, w, i_flight)
    fit_start = max(int(np.searchsorted(t, start + 1e-12)) - 1, 0)
    fit_end = rec.n if k_land is None else k_land
    if fit_end - fit_start < 3:
        raise InputError(f"{rec.source}: the flight between flick and landing is too short to use")
    return Events(
        flick_start_s=start,
        flick_end_s=end,
        landing_s=None if k_land is None else float(t[k_land]),
        flight_start_s=float(t[i_flight]),
        fit_start_index=fit_start,
        fit_end_index=fit_end,
        flick_source=source,
    )
