"""Plausibility of a recording's units, checked where the data enter, before any work.

A file in the wrong units parses cleanly and then gives confident nonsense (a
0.2 Hz "recording" of a flip, a -5 deg "kickflip" from a gyro in rad/s).  The
checks here compare what a recording shows with what any IMU on a flipping
board must show, and name the likely unit in one line (`InputError`, exit 2):

* the sample rate against the duration (a ``time_s`` column in milliseconds);
* enough samples per flick for the model (a 25-45 ms flick needs >= 100 Hz);
* gravity while still against the accelerometer units (g, m/s^2, raw counts):
  the median |a| over the quietest stretch anywhere in the recording, so a
  session with no rest at its start is judged the same way;
* the gyro against full scale (raw counts under a deg/s header) and against
  the motion (rad/s under a deg/s header): with a force column, against the
  rate the measured flick impulse gives the board; without one, a recording
  whose accelerometer shows impacts while the gyro never passes a few tens of
  deg/s and integrates to a few degrees.

Readings slightly past full scale, held repeats and dropouts are not unit
errors and pass; only the gross factors of a wrong unit are refused.
`check_samples` runs on the parsed columns (`sensing.recording`),
`check_against_experiment` where a recording meets its experiment file.
"""

from __future__ import annotations

import numpy as np

from kickflip.dynamics.errors import InputError

#: the flick the sample-rate check is judged on (the shortest flicks last about 25 ms), s
FLICK_S = 0.030
#: fewest samples per flick the model needs (the fit takes the force's shape between samples as
#: a nuisance of about one sample period)
MIN_SAMPLES_PER_FLICK = 3
#: the slowest sample rate accepted, Hz (100 Hz logs, with a little tolerance for clock drift)
MIN_RATE_HZ = MIN_SAMPLES_PER_FLICK / FLICK_S * 0.9
#: fastest plausible IMU rate once a unit factor is applied, Hz
MAX_RATE_HZ = 100_000.0
#: accelerometer sensitivities a raw log may carry, LSB per g (MPU6050 +-2 ... +-16 g)
COUNTS_PER_G = (16384.0, 8192.0, 4096.0, 2048.0)
STANDARD_GRAVITY = 9.80665
#: |a| while still (g) inside which the accelerometer is taken to read g
GRAVITY_RANGE_G = (0.5, 2.0)
#: a stretch turning slower than this (mean |gyro|, deg/s) is still
STILL_RATE_DPS = 20.0
#: the quietest stretch judged for gravity, s
STILL_WINDOW_S = 0.1
#: a gyro beyond this many full scales holds counts, not deg/s
COUNTS_FACTOR = 4.0
#: rad/s under a deg/s header: the peak stays below this 'deg/s' ...
RADS_PEAK_DPS = 40.0
#: ... but above this (a board dropped flat does not turn at all) ...
RADS_FLOOR_DPS = 2.0
#: ... while the accelerometer shows an impact above this, g ...
IMPACT_G = 3.0
#: ... and no axis integrates to more than this, deg
RADS_TURN_DEG = 20.0
#: ... in a recording no longer than this, s (one flip; a longer one may be a trick-free ride)
RADS_MAX_SPAN_S = 15.0
DEG_PER_RAD = 180.0 / np.pi


def median_interval(time_s: np.ndarray) -> float | None:
    """Median of the positive sample intervals (held repeats with equal times left out), or None."""
    dt = np.diff(np.asarray(time_s, float))
    dt = dt[dt > 0]
    return float(np.median(dt)) if len(dt) else None


def _live_rows(acc: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """Rows that are not dropouts (all six readings exactly zero)."""
    return ~(np.all(np.asarray(acc) == 0, axis=1) & np.all(np.asarray(gyro) == 0, axis=1))


def check_time_units(source: str, column: str, time_s: np.ndarray, per_second: float = 1.0) -> None:
    """The sample rate must be an IMU's: a column holding milliseconds (or microseconds) is
    named.  ``per_second``: the column's units per second (1 for ``time_s``, 1000 for ``t_ms``)."""
    t = np.asarray(time_s, float)
    dt = median_interval(t)
    if dt is None:
        return
    rate = 1.0 / dt
    if rate >= 1.0 / (FLICK_S * 10):  # at least one sample per 0.3 s: time is in seconds
        return
    span = float(t[-1] - t[0]) * per_second
    unit, names = (
        ("s", ("milliseconds", "microseconds"))
        if per_second == 1.0
        else ("ms", ("microseconds", "nanoseconds"))
    )
    what = f"{column} spans {span:.6g} {unit} for {len(t)} samples ({rate:.3g} Hz)"
    for factor, name in zip((1e-3, 1e-6), names, strict=True):
        if MIN_RATE_HZ <= rate / factor <= MAX_RATE_HZ:
            raise InputError(f"{source}: {what}: {name}? divide by {round(1 / factor):d}")
    raise InputError(f"{source}: {what}: no IMU samples this slowly; check the time column's unit")


def check_sample_rate(source: str, time_s: np.ndarray) -> None:
    """Enough samples per flick for the model (names the rate needed)."""
    dt = median_interval(time_s)
    if dt is None:
        return
    rate = 1.0 / dt
    if rate < MIN_RATE_HZ:
        need = MIN_SAMPLES_PER_FLICK / FLICK_S
        raise InputError(
            f"{source}: {rate:.3g} Hz gives {rate * FLICK_S:.1f} samples per {1e3 * FLICK_S:.0f} ms flick; "
            f"the model needs at least {MIN_SAMPLES_PER_FLICK} (log at {need:.0f} Hz or faster)"
        )


def _rolling_mean(x: np.ndarray, w: int) -> np.ndarray:
    """Means of every window of ``w`` consecutive values (len(x) - w + 1,), O(n)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    return (c[w:] - c[:-w]) / w


def still_gravity(time_s: np.ndarray, acc: np.ndarray, gyro: np.ndarray) -> tuple[float, float]:
    """Median |a| over the quietest ``STILL_WINDOW_S`` stretch anywhere in the recording: among
    the windows turning least (the slowest tenth by mean |gyro|, so a steady spin's centripetal
    reading is never taken for gravity), the one whose |a| varies least (relative spread).
    Dropouts (rows of zeros) are left out.  Returns ``(|a|, mean |gyro|)`` of that stretch."""
    live = _live_rows(acc, gyro)
    if not live.any():
        return 0.0, 0.0
    an = np.linalg.norm(np.asarray(acc, float)[live], axis=1)
    rate = np.linalg.norm(np.asarray(gyro, float)[live], axis=1)
    dt = median_interval(time_s) or 1.0
    w = int(np.clip(round(STILL_WINDOW_S / dt), 3, max(3, len(an))))
    if len(an) <= w:
        return float(np.median(an)), float(np.mean(rate))
    mean = _rolling_mean(an, w)
    spread = np.sqrt(np.maximum(_rolling_mean(an * an, w) - mean * mean, 0.0)) / np.maximum(mean, 1e-12)
    turning = _rolling_mean(rate, w)
    spread[turning > np.quantile(turning, 0.1)] = np.inf
    k = int(np.argmin(spread))
    return float(np.median(an[k : k + w])), float(turning[k])


def check_accelerometer_units(
    source: str,
    time_s: np.ndarray,
    acc_g: np.ndarray,
    gyro: np.ndarray,
    raw: bool = False,
    range_g: float = 16.0,
) -> None:
    """Gravity while still must read about 1 g.  For a CSV the likely unit is named (m/s^2,
    raw counts); for a raw log (already converted with ``range_g``) the range that fits."""
    g, turning = still_gravity(time_s, acc_g, gyro)
    lo, hi = GRAVITY_RANGE_G
    if lo <= g <= hi:
        return
    if g < lo and (not raw or turning > STILL_RATE_DPS):
        # no unit makes gravity read less (a recording with no still stretch: free fall, a spin):
        # left to the recording's own checks; a raw log's range set too high is named when still
        return
    what = f"{source}: the accelerometer reads {g:.4g} while still (1 g expected)"
    if raw:
        ratio = g  # converted with range_g: the log's range is range_g / ratio
        for actual in (2.0, 4.0, 8.0, 16.0):
            if abs(range_g / actual - ratio) < 0.25 * ratio:
                raise InputError(f"{what}: logged at +-{actual:g} g? set [sensor] accel_range_g = {actual:g}")
        raise InputError(f"{what}: check [sensor] accel_range_g ({range_g:g} g) and the ax, ay, az columns")
    if abs(g - STANDARD_GRAVITY) < 0.25 * STANDARD_GRAVITY:
        raise InputError(f"{what}: m/s^2? divide by {STANDARD_GRAVITY}")
    if abs(g - 1000.0) < 250.0:
        raise InputError(f"{what}: milli-g? divide by 1000")
    for lsb in COUNTS_PER_G:
        if abs(g - lsb) < 0.25 * lsb:
            raise InputError(
                f"{what}: raw counts ({lsb:g} per g at +-{32768 / lsb:g} g)? divide by {lsb:g}, "
                "or give the raw log's header t_ms,ax,ay,az,gx,gy,gz"
            )
    raise InputError(f"{what}: the acc_*_g columns must hold g")


def check_gyro_units(
    source: str,
    time_s: np.ndarray,
    acc_g: np.ndarray,
    gyro_dps: np.ndarray,
    full_scale_dps: float,
    columns: tuple[str, str, str] = ("gyro_x_dps", "gyro_y_dps", "gyro_z_dps"),
    lsb_per_dps: float = 16.4,
) -> None:
    """A gyro far beyond full scale holds counts; one that never turns while the accelerometer
    shows impacts holds rad/s."""
    g = np.asarray(gyro_dps, float)
    peak = np.max(np.abs(g), axis=0)
    j = int(np.argmax(peak / full_scale_dps))
    if peak[j] > COUNTS_FACTOR * full_scale_dps:
        raise InputError(
            f"{source}: {columns[j]} reads up to {peak[j]:.6g}, {peak[j] / full_scale_dps:.0f} times the "
            f"+-{full_scale_dps:.4g} deg/s full scale: raw counts? divide by {lsb_per_dps:g}, "
            "or give the raw log's header t_ms,ax,ay,az,gx,gy,gz"
        )
    t = np.asarray(time_s, float)
    why = rads_suspicion(t, acc_g, g)
    # a flip's recording is short; over a riding session a trick-free stretch with a curb drop looks
    # the same in deg/s, so there the session detector warns (`rads_suspicion`) instead
    if why is not None and t[-1] - t[0] <= RADS_MAX_SPAN_S:
        raise InputError(f"{source}: {why}")


def rads_suspicion(time_s: np.ndarray, acc_g: np.ndarray, gyro_dps: np.ndarray) -> str | None:
    """Why the gyro may hold rad/s under a deg/s header (it never turns fast while the
    accelerometer shows impacts), or None."""
    t = np.asarray(time_s, float)
    g = np.asarray(gyro_dps, float)
    rates = g - np.median(g, axis=0)
    top = float(np.max(np.linalg.norm(rates, axis=1)))
    impact = float(np.max(np.linalg.norm(np.asarray(acc_g, float), axis=1)))
    turn = np.abs(np.cumsum(0.5 * (rates[1:] + rates[:-1]) * np.diff(t)[:, None], axis=0)).max(axis=0)
    if RADS_FLOOR_DPS < top < RADS_PEAK_DPS and impact > IMPACT_G and float(turn.max()) < RADS_TURN_DEG:
        return (
            f"the gyro peaks at {top:.3g} deg/s and turns at most {turn.max():.3g} deg while the "
            f"accelerometer shows a {impact:.3g} g impact: rad/s? multiply by {DEG_PER_RAD:.4f}"
        )
    return None


def check_samples(
    source: str,
    time_column: str,
    time_s: np.ndarray,
    acc_g: np.ndarray,
    gyro_dps: np.ndarray,
    full_scale_dps: float,
    raw: bool = False,
    range_g: float = 16.0,
    lsb_per_dps: float = 16.4,
) -> None:
    """Every check that needs only the samples (time in s, accelerometer in g, gyro in deg/s)."""
    check_time_units(source, time_column, time_s, 1000.0 if raw else 1.0)
    check_sample_rate(source, time_s)
    check_accelerometer_units(source, time_s, acc_g, gyro_dps, raw, range_g)
    cols = ("gx", "gy", "gz") if raw else ("gyro_x_dps", "gyro_y_dps", "gyro_z_dps")
    check_gyro_units(source, time_s, acc_g, gyro_dps, full_scale_dps, cols, lsb_per_dps)


def expected_peak_rate_dps(rec, exp) -> float | None:
    """The body rate (deg/s) the recorded flick impulse gives the board at rest: torque per newton
    ``r x u`` over the principal inertia, times the impulse of ``force_N``; None without a flick."""
    if rec.force_N is None or float(np.max(rec.force_N)) < 0.5:
        return None
    impulse = float(np.trapezoid(rec.force_N, rec.time_s))
    torque_per_n = np.cross(np.asarray(exp.flick.point_m, float), np.asarray(exp.flick.direction, float))
    omega = torque_per_n / np.asarray(exp.board.inertia, float) * impulse
    return float(np.linalg.norm(omega)) * DEG_PER_RAD


def check_against_experiment(rec, exp) -> None:
    """The gyro against the measured flick on this board: rad/s under a deg/s header is named."""
    expected = expected_peak_rate_dps(rec, exp)
    if expected is None or expected <= 0:
        return
    g = rec.gyro_dps - np.median(rec.gyro_dps, axis=0)
    peak = float(np.max(np.linalg.norm(g, axis=1)))
    ratio = peak / expected
    if ratio < 0.05 and 0.1 <= ratio * DEG_PER_RAD <= 10.0:
        raise InputError(
            f"{rec.source}: the gyro peaks at {peak:.3g} deg/s where the recorded flick "
            f"({float(np.max(rec.force_N)):.3g} N) gives this board about {expected:.0f} deg/s: rad/s? "
            f"multiply by {DEG_PER_RAD:.4f}"
        )
