"""The events of one trick, from physics, between samples where the data allow.

- Pop (`pop_time`, `tail_strike`): a pop turns the nose up (a pitch rate of
  hundreds of deg/s, negative about the board's y) and strikes the tail on the
  ground: a spike of the centre of mass's specific force along the deck normal.
  The strike starts between the last sample below `POP_FORCE_G` and the first
  above; within that interval, at the onset of the nose-up rate extrapolated
  linearly back to the rate before (when the rate rises with the strike), else
  where the spike crosses `POP_FORCE_G`.
- Takeoff: the tail leaves the ground where the spike has fallen back below
  `TAKEOFF_LEVEL_G` for good; the falling edge through the samples either side,
  extrapolated to 0 g (no push from the ground), gives the instant.  "For good" holds for
  `TAKEOFF_HOLD_S` beyond the settling time of the sensor's low-pass filter (``[sensor] delay_ms``): the
  tail strike can drive the accelerometer past its range before the filter (a sensor off the
  centre of mass reads the deck's ringing in pitch times its lever arm), and the filtered
  reading of a clipped input, below full scale and so not flagged, can dip below the level for
  a reading or two while the ground still pushes.
- Free fall and landing: from the free-flight mask (`sessions.flight`); the
  landing impact lies between the last free sample and the first that is not,
  taken at the midpoint.
"""

from __future__ import annotations

import numpy as np

#: a pop turns the nose up faster than this, deg/s
POP_RATE_DPS = 200.0
#: the pop is looked for this long before the free fall, s
POP_SEARCH_S = 0.4
#: the steep part of the pop starts below this fraction of the peak nose-up rate
POP_ONSET_FRACTION = 0.15
#: the tail strike's specific force along the deck normal reaches at least this, g
POP_FORCE_G = 2.5
#: the tail has left the ground once the spike is back below this, g, for this long, s
TAKEOFF_LEVEL_G = 1.0
TAKEOFF_HOLD_S = 0.015
#: a step through a second-order Butterworth low-pass filter is 93 % through after this many group
#: delays (its step response, computed: 49 % at one delay, 100 % at about 2.4): a dip of the readings
#: shorter than that can be the filter's rendering of an input clipped before it
FILTER_SETTLE_DELAYS = 2.0
#: ... after which it stays below this (the feet may press, the ground no longer pushes), g
TAKEOFF_HOLD_G = 1.8
#: the tail strike rises at least this far above the force before it, g
STRIKE_RISE_G = 1.5
#: the run-up to a tail strike (the tail loaded, the board pivoting on its rear wheels) lasts
#: at most this, s
RUN_UP_S = 0.15
#: the tail strike lasts at most this, s
POP_MAX_S = 0.1


def pop_time(time_s: np.ndarray, pitch_dps: np.ndarray, before: int) -> tuple[float, int] | None:
    """``(pop_s, k_peak)`` for a free fall starting at sample ``before``, or None without a pop."""
    t0 = time_s[before] - POP_SEARCH_S
    lo = int(np.searchsorted(time_s, t0))
    if before - lo < 3:
        return None
    seg = pitch_dps[lo:before]
    k_peak = lo + int(np.argmin(seg))
    peak = float(pitch_dps[k_peak])
    pre_lo = int(np.searchsorted(time_s, time_s[k_peak] - 0.3))
    pre_hi = max(int(np.searchsorted(time_s, time_s[k_peak] - 0.12)), pre_lo + 1)
    base = float(np.median(pitch_dps[pre_lo:pre_hi])) if pre_hi <= k_peak else 0.0
    if peak - base > -POP_RATE_DPS:
        return None
    level = base + POP_ONSET_FRACTION * (peak - base)
    k = k_peak
    while k > lo and pitch_dps[k - 1] < level:
        k -= 1
    # k: the first sample of the steep descent; extrapolate its slope back to the base rate
    if k + 1 <= k_peak:
        slope = (pitch_dps[k + 1] - pitch_dps[k]) / (time_s[k + 1] - time_s[k])
    else:
        slope = (pitch_dps[k] - base) / (time_s[k] - time_s[k - 1])
    start = time_s[k] - (pitch_dps[k] - base) / slope if slope < 0 else time_s[k - 1]
    start = float(np.clip(start, time_s[max(k - 1, 0)], time_s[k]))
    return start, k_peak


def tail_strike(
    time_s: np.ndarray,
    normal_g: np.ndarray,
    onset_s: float,
    k_pitch: int,
    before: int,
    filter_delay_s: float = 0.0,
) -> tuple[float, float] | None:
    """``(pop_s, takeoff_s)`` of the tail strike's spike of the deck-normal specific force (g)
    around the nose-up peak ``k_pitch`` and before the free fall at ``before``; ``onset_s`` the
    nose-up rate's extrapolated onset.  None without a spike that ends within `POP_MAX_S`.

    The strike is a jump over the level before it (the board may already be lifting as it pivots
    on its rear wheels): it starts where the force first rises `STRIKE_RISE_G`, or a fifth of the
    jump, above that level; the tail has left the ground where the force falls below
    `TAKEOFF_LEVEL_G` for good (for `TAKEOFF_HOLD_S` past the settling time of a low-pass filter of
    group delay ``filter_delay_s``, or until the free fall)."""
    lo = int(np.searchsorted(time_s, time_s[k_pitch] - POP_SEARCH_S / 2))
    hi = min(int(np.searchsorted(time_s, time_s[k_pitch] + POP_MAX_S / 2)) + 1, before)
    if hi - lo < 2:
        return None
    k_peak = lo + int(np.argmax(normal_g[lo:hi]))
    peak = float(normal_g[k_peak])
    pre = normal_g[
        int(np.searchsorted(time_s, time_s[k_peak] - 0.06)) : int(
            np.searchsorted(time_s, time_s[k_peak] - 0.015)
        )
    ]
    base = float(np.median(pre)) if len(pre) else 1.0
    # the rise counts from the lowest level of the run-up (a rider who loads the tail first
    # raises the force over tens of ms before the strike itself)
    run_up = normal_g[int(np.searchsorted(time_s, time_s[k_peak] - RUN_UP_S)) : max(k_peak - 1, lo)]
    low = min(base, float(np.min(run_up))) if len(run_up) else base
    if peak < POP_FORCE_G or peak - low < STRIKE_RISE_G:
        return None
    level = base + max(STRIKE_RISE_G, 0.2 * (peak - base))
    k = k_peak
    while k - 1 > lo and normal_g[k - 1] >= level:
        k -= 1
    t0, t1 = float(time_s[k - 1]), float(time_s[k])
    if t0 <= onset_s <= t1:
        pop_s = onset_s
    else:
        a, b = normal_g[k - 1], normal_g[k]
        pop_s = t0 + float(np.clip((level - a) / (b - a), 0.0, 1.0)) * (t1 - t0) if b > a else t0
    end = min(int(np.searchsorted(time_s, pop_s + POP_MAX_S)) + 1, before + 1, len(time_s))
    hold_s = TAKEOFF_HOLD_S + FILTER_SETTLE_DELAYS * max(float(filter_delay_s), 0.0)
    takeoff = _spike_end(time_s, normal_g, k_peak, end, before, hold_s)
    return None if takeoff is None else (pop_s, takeoff)


def _spike_end(
    time_s: np.ndarray, normal_g: np.ndarray, k_peak: int, hi: int, before: int, hold_s: float
) -> float | None:
    """Where the spike peaking at ``k_peak`` falls below `TAKEOFF_LEVEL_G` and then stays below
    `TAKEOFF_HOLD_G` for ``hold_s`` (or until the free fall at ``before``), crossing before
    sample ``hi``."""
    for k in range(k_peak, hi - 1):
        if normal_g[k] >= TAKEOFF_LEVEL_G > normal_g[k + 1]:
            stop = min(int(np.searchsorted(time_s, time_s[k + 1] + hold_s)), before)
            if np.all(normal_g[k + 1 : max(stop, k + 2)] < TAKEOFF_HOLD_G):
                # the falling edge, extrapolated to where the ground's push is gone (0 g)
                a, b = normal_g[k], normal_g[k + 1]
                dt = time_s[k + 1] - time_s[k]
                return float(time_s[k] + min(a / (a - b), 1.0) * dt)
    return None  # not back down within POP_MAX_S: no tail strike, something else pushes


def midpoint(time_s: np.ndarray, k_last_free: int) -> float:
    """Halfway between the last free-flight sample and the next (the first impact sample)."""
    k = min(k_last_free + 1, len(time_s) - 1)
    return float(0.5 * (time_s[k_last_free] + time_s[k]))
