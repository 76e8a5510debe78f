"""`find_tricks`: every trick of a recording of any length.

The steps, each in its own module:

1. `samples`: held repeats, dropouts and gaps; only real samples are used.
2. `mounting`: the board-frame readings through ``[sensor] axes``.
3. `still`: still stretches, the gyro bias (else from riding, with a warning).
4. `flight`: free fall (no ``r`` needed: the free-fall score), then the sensor
   position ``r`` (given, or fitted to the flights), then the flights proper:
   runs where the centre of mass's specific force is about 0 g.
5. `events`: per flight the pop before it (a trick starts with one; a drop off
   a curb does not), the takeoff and the landing impact.
6. Saturated gyro samples through the trick rebuilt from torque-free rotation
   (`sensing.filters.ekf.repair_saturation`), the residual tilt from gravity
   (`mounting.estimate_tilt`), then roll, heading and the kind (`kinds`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kickflip.dynamics.board import STREET_BOARD
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.model import GRAVITY_MPS2
from kickflip.dynamics.rotations import euler_to_quat, gravity_tilt, quat_to_euler_unwrapped_deg
from kickflip.sensing.filters.ekf import repair_saturation
from kickflip.sensing.filters.gyro import integrate_gyro
from kickflip.sensing.plausibility import rads_suspicion
from kickflip.sensing.recording import Recording, acc_full_scale_g, gyro_full_scale_dps
from kickflip.sensing.sessions import events, flight
from kickflip.sensing.sessions.kinds import classify, turns
from kickflip.sensing.sessions.mounting import Mounting, axes_matrix, estimate_tilt
from kickflip.sensing.sessions.report import Trick, TrickReport
from kickflip.sensing.sessions.samples import sample_quality
from kickflip.sensing.sessions.still import gyro_bias, runs, still_mask

#: free-fall score below this (g) marks a candidate flight
CANDIDATE_G = 0.12
#: free flight: the centre of mass's specific force below this, g
FREE_FALL_G = 0.3
#: shortest free fall of a trick, s
MIN_FREE_FALL_S = 0.05
#: free-fall runs closer than this, or with at most `MERGE_SAMPLES` samples between and more on
#: either side (a tre flip's precession at 100 Hz fails the free-fall test at a sample or two),
#: with nothing above `IMPACT_G` between, are one flight, s
MERGE_S = 0.03
MERGE_SAMPLES = 2
IMPACT_G = 1.5
#: ... or closer than this with the specific force smooth throughout, s
BRIDGE_S = 0.3
#: with the gyro clipped: free flight if the specific force strays from a line through its
#: neighbours by less than this share of 1 + |f| (`flight.smooth_force`)
SMOOTH_G = 0.02
#: ... the share scaled by the square of the sample spacing over this (`flight.smooth_force`), s
SMOOTH_SPACING_S = 0.005
#: the free fall starts at most this long after the takeoff (the feet leave the board), s
SCOOP_MAX_S = 0.3
#: a pop starts from the ground: at least this long after the last trick's landing, s
ON_GROUND_S = 0.2
#: around each candidate flight this much is not riding (bias and tilt), s
TRICK_MARGIN_S = 0.6
#: riding samples for the tilt: rates below this, deg/s
TILT_RATE_DPS = 60.0
#: landed: from this long after the impact, the deck normal within `LANDED_DEG` of up
SETTLE_S = (0.15, 0.45)
LANDED_DEG = 30.0
#: the centripetal roll rate needs the sensor at least this far from the board's long axis, m
MIN_SPIN_ARM_M = 0.02
#: a heading change beyond this (deg) is a shove
SHOVE_DEG = 90.0


def session_experiment() -> Experiment:
    """Defaults for a session without an experiment file: a street board, regular stance."""
    return Experiment(board=STREET_BOARD, source="<street defaults>")


def _merged_runs(
    mask: np.ndarray, time_s: np.ndarray, big: np.ndarray, smooth: np.ndarray
) -> list[tuple[int, int]]:
    """Free-fall runs, joined across short breaks without an impact, and across longer breaks
    (up to `BRIDGE_S`) where the specific force stays smooth (a fast tumble, sparsely sampled,
    spoils the lever-arm terms but not the smoothness; an impact spoils both)."""
    out: list[tuple[int, int]] = []
    for a, b in runs(mask):
        gap = time_s[a] - time_s[out[-1][1] - 1] if out else np.inf
        between = slice(out[-1][1], a) if out else slice(0, 0)
        # a hole of a sample or two inside a flight, with free fall either side for longer than
        # the hole (short scraps of free fall while the feet still press are not bridged)
        hole = bool(out) and a - out[-1][1] <= MERGE_SAMPLES < min(out[-1][1] - out[-1][0], b - a)
        close = gap <= MERGE_S or (hole and gap <= BRIDGE_S)
        if (close and not big[between].any()) or (gap <= BRIDGE_S and smooth[between].all()):
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def _end_without_torque(a: int, b: int, calm: np.ndarray) -> tuple[int, int]:
    """The flight ``[a, b)`` up to its last ``calm`` sample (free and torque-free), or as it is
    without one."""
    last = np.flatnonzero(calm[a:b])
    return (a, a + int(last[-1]) + 1) if len(last) else (a, b)


def _span(time_s: np.ndarray, t0: float, t1: float) -> slice:
    """The samples with ``t0 <= t < t1`` of sorted times, as a slice (no full-length mask)."""
    return slice(int(np.searchsorted(time_s, t0)), int(np.searchsorted(time_s, t1)))


def _interp(time_s: np.ndarray, values: np.ndarray, at: float) -> np.ndarray:
    return np.array([np.interp(at, time_s, values[:, i]) for i in range(values.shape[1])])


def _window(time_s: np.ndarray, values: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples strictly inside ``(t0, t1)`` with the values interpolated at both ends."""
    inside = (time_s > t0) & (time_s < t1)
    ts = np.concatenate([[t0], time_s[inside], [t1]])
    vs = np.vstack([_interp(time_s, values, t0), values[inside], _interp(time_s, values, t1)])
    return ts, vs


def find_tricks(recording: Recording, experiment: Experiment | None = None) -> TrickReport:
    """Every trick in ``recording`` (any length, any 6-axis IMU), in time order.

    Parameters
    ----------
    recording
        The samples as logged (sensor axes), e.g. from
        ``load_recording(path, exp.sensor, rest=False)``.
    experiment
        Board (inertia), ``[sensor]`` axes, full scales and position (estimated
        from the flights when absent), ``[rider] stance``.  Default: a street board,
        identity axes, regular stance.

    Returns
    -------
    TrickReport
        The tricks (kind, pop, takeoff, landing, airtime, roll, heading, peak
        rates, saturation, landed, warnings) and what was found about the
        recording (rate, held repeats, dropouts, gaps, mounting, gyro bias).
    """
    exp = experiment or session_experiment()
    quality = sample_quality(recording)
    keep = quality.keep
    warnings = quality.warnings()
    perm = axes_matrix(exp.sensor.axes)
    t = recording.time_s[keep]
    acc = recording.acc_g[keep] @ perm.T
    gyro = recording.gyro_dps[keep] @ perm.T
    gsat = (recording.gyro_saturated[keep].astype(float) @ np.abs(perm).T) > 0
    asat = (recording.acc_saturated[keep].astype(float) @ np.abs(perm).T) > 0
    n = len(t)
    units = rads_suspicion(t, acc, gyro) if n > 1 else None
    if units is not None:
        warnings.append(units)
    empty = TrickReport(
        tricks=(),
        source=recording.source,
        sample_rate_hz=quality.sample_rate_hz,
        duration_s=float(recording.time_s[-1] - recording.time_s[0]) if recording.n else 0.0,
        samples=recording.n,
        held_repeats=quality.held_repeats,
        held_fraction=quality.held_fraction,
        dropouts=quality.dropouts,
        gaps_s=quality.gaps_s,
        mounting=Mounting(exp.sensor.axes).to_json(),
        gyro_bias={},
        sensor_position_m=tuple(exp.sensor.position_m),
        sensor_position_from="given" if "position_m" in exp.sensor_keys else "none",
        stance=exp.rider.stance,
        warnings=tuple(warnings),
    )
    if n < 10:
        return replace(empty, warnings=(*warnings, f"only {n} usable samples: no tricks looked for"))

    # 1. free fall without knowing r; candidate tricks; bias and tilt from what is not a trick
    still = still_mask(t, acc, gyro)
    bias0 = gyro_bias(t, gyro, still, np.ones(n, bool))
    w = np.radians(gyro - bias0.bias_dps)
    lever = flight.lever_matrices(w, flight.angular_acceleration(t, w))
    score = flight.free_fall_score(t, acc, lever, asat)
    cand = [
        (a, b)
        for a, b in runs(
            np.where(
                gsat.any(axis=1),
                (flight.smooth_force(t, acc) < SMOOTH_G) & ~asat.all(axis=1),
                score < CANDIDATE_G,
            )
        )
        if t[b - 1] - t[a] >= MIN_FREE_FALL_S
    ]
    riding = np.ones(n, bool)
    for a, b in cand:
        riding[_span(t, t[a] - TRICK_MARGIN_S, t[b - 1] + TRICK_MARGIN_S)] = False
    riding &= ~still
    if riding.sum() < 10:  # a short recording: all but the candidate flights themselves
        riding = ~still
        for a, b in cand:
            riding[a:b] = False
    bias = gyro_bias(t, gyro, still, riding)
    if bias.source == "riding":
        warnings.append(
            "no still stretch: gyro bias from the median rate while riding "
            f"({', '.join(f'{b:.2f}' for b in bias.bias_dps)} deg/s); rolls and headings may be off by it"
        )
    w = np.radians(gyro - bias.bias_dps)
    wd = flight.angular_acceleration(t, w)
    lever = flight.lever_matrices(w, wd)
    speed_dps = np.degrees(np.linalg.norm(w, axis=1))
    if still.any():
        mounting = estimate_tilt(acc[still], exp.sensor.axes, "still")
    else:
        calm = riding & (speed_dps < TILT_RATE_DPS) & ~asat.any(axis=1)
        mounting = estimate_tilt(acc[calm], exp.sensor.axes, "riding")
    tilt = mounting.tilt

    # 2. the sensor position: given (board frame) or fitted to the flights and scoops
    limit = np.array([exp.board.length_m / 2, exp.board.width_m / 2 + 0.05, 0.15])
    pops = {}
    for a, b in cand:
        p = events.pop_time(t, np.degrees(w[:, 1]), a)
        if p is not None:
            pops[(a, b)] = p
    if "position_m" in exp.sensor_keys:
        r = tilt.T @ np.asarray(exp.sensor.position_m, float)
        r_from = "given"
    else:
        fl = np.zeros(n, bool)
        sc = np.zeros(n, bool)
        for (a, b), (_, k_peak) in pops.items():
            fl[a:b] = True
            sc[k_peak:a] = True
        fl &= ~gsat.any(axis=1)
        sc &= ~gsat.any(axis=1) & ~asat.any(axis=1)
        r = flight.sensor_position(acc, lever, fl, sc, limit, asat)
        r_from = "estimated from the flights" if fl.any() else "none (no flight to estimate it from)"
    r_board = tilt @ r

    # 3. flights proper: the centre of mass falls freely
    fc = flight.centre_of_mass_force(acc, lever, r)
    fc_norm = np.linalg.norm(flight.clipped_residual(fc, acc, asat), axis=1)
    # a clipped gyro spoils the lever-arm terms: there, torque-free flight shows as a specific
    # force that changes slowly (no ground contact, no impact)
    clipped = gsat.any(axis=1)
    smooth = flight.smooth_force(t, acc)
    # free fall by the one r of the recording, or by a window's own r (a fast tumble at a low
    # rate: the gyro's lever-arm terms are off by a few per cent of many g, an r error as well)
    score = flight.free_fall_score(t, acc, lever, asat)
    free = np.where(
        clipped,
        (flight.smooth_force(t, acc, SMOOTH_SPACING_S) < SMOOTH_G) & ~asat.all(axis=1),
        (flight.free_fall_force(t, w, acc, r, asat) < FREE_FALL_G) | (score < CANDIDATE_G),
    )
    # a flight ends at its last free sample without a torque (where the gyro is not clipped): in the
    # landing impact the lever-arm terms of the impact's own angular acceleration (with an
    # accelerometer at full scale, which only bounds the force) can pass the free-fall test for a
    # sample or two, and a clipped gyro hides the impact between from `_merged_runs`; its angular
    # acceleration is far from torque-free rotation
    torqued = (flight.torque_free_residual(t, w @ tilt.T, exp.board.inertia) > 1.0) & ~clipped
    flights = [
        (a, b)
        for a, b in (
            _end_without_torque(a, b, free & ~torqued)
            for a, b in _merged_runs(free, t, (fc_norm > IMPACT_G) & ~clipped, smooth < SMOOTH_G)
        )
        if t[b - 1] - t[a] >= MIN_FREE_FALL_S
    ]
    normal = fc @ tilt[2]  # deck-normal component, board frame
    # a tail strike that drives the deck-normal axis to full scale reads as full scale, whatever
    # the lever-arm terms of the pop's angular acceleration leave of the clipped reading
    clipped_up = asat[:, 2] & (acc[:, 2] > 0)
    delay_s = float(exp.sensor.delay_ms) * 1e-3
    normal = np.where(clipped_up, np.maximum(normal, acc_full_scale_g(exp.sensor)), normal)

    full_scale = gyro_full_scale_dps(exp.sensor) - float(np.max(np.abs(bias.bias_dps)))
    inertia = tuple(exp.board.inertia)
    tricks: list[Trick] = []
    for a, b in flights:
        if b >= n:
            warnings.append(f"the recording ends in free fall (from {t[a]:.3f} s): not counted")
            continue
        p = events.pop_time(t, np.degrees(w[:, 1]), a)
        if p is None:
            continue  # free fall without a pop: a drop, not a trick
        strike = events.tail_strike(t, normal, p[0], p[1], a, delay_s)
        if strike is None or t[a] - strike[1] > SCOOP_MAX_S:
            continue  # nose up without a tail strike, or no free fall after it: not a pop
        pop_s, takeoff = strike
        if tricks and pop_s < tricks[-1].landing_s + ON_GROUND_S:
            continue  # within the last trick, or its landing (front truck first, the rear slapping down)
        trick = _measure(
            t,
            w,
            gsat,
            asat,
            acc,
            tilt,
            exp,
            full_scale,
            inertia,
            pop_s,
            takeoff,
            a,
            b,
            quality,
            keep,
            recording,
            r,
        )
        tricks.append(trick)
    return replace(
        empty,
        tricks=tuple(tricks),
        mounting=mounting.to_json(),
        gyro_bias=bias.to_json(),
        sensor_position_m=tuple(float(v) for v in r_board),
        sensor_position_from=r_from,
        warnings=tuple(warnings),
    )


def _close_roll(
    seg_t: np.ndarray,
    seg_w: np.ndarray,
    clipped_x: np.ndarray,
    tilt: np.ndarray,
    pop_s: float,
    landing_s: float,
    g0: np.ndarray,
    g1: np.ndarray,
    spin_dps: float | None = None,
) -> np.ndarray:
    """Clipped roll rates of a flight that landed level, raised until the roll from the pop to the
    settled board agrees with gravity before and after (modulo whole turns).

    A clipped sample is a lower bound of the rate; the gyro outside the clip and gravity either
    side fix the rest: the missing roll is the part of a turn, in the spin's direction, that
    closes the roll between the two gravity directions, spread evenly over the clipped samples.
    Which part: with ``spin_dps`` (the clipped samples' roll rate from the centripetal force,
    `_centripetal_rate`) the whole turns nearest to what that rate implies, else the least."""
    if not clipped_x.any():
        return seg_w
    t_end = landing_s + 0.5 * (SETTLE_S[0] + SETTLE_S[1])
    ts, vs = _window(seg_t, seg_w @ tilt.T, pop_s, t_end)
    _, ind = _window(seg_t, clipped_x[:, None].astype(float), pop_s, t_end)
    rolled = float(np.sum(0.5 * (vs[1:, 0] + vs[:-1, 0]) * np.diff(ts)))
    clip_s = float(np.sum(0.5 * (ind[1:, 0] + ind[:-1, 0]) * np.diff(ts)))
    if clip_s <= 0:
        return seg_w
    expected = float(np.degrees(np.arctan2(g1[1], g1[2]) - np.arctan2(g0[1], g0[2])))
    spin = np.sign(np.median(seg_w[clipped_x, 0]))
    missing = spin * ((spin * (expected - rolled)) % 360.0)
    if spin_dps is not None:
        implied = spin * max(spin_dps - float(np.mean(np.abs(seg_w[clipped_x, 0]))), 0.0) * clip_s
        missing += spin * 360.0 * np.round((implied - missing) * spin / 360.0)
    elif abs(missing) > 300.0:  # the rebuild overshot by a little rather than fell short by most of a turn
        missing -= spin * 360.0
    out = seg_w.copy()
    out[clipped_x, 0] += missing / clip_s
    return out


def _centripetal_rate(acc_g: np.ndarray, r_m: np.ndarray, tilt: np.ndarray, use: np.ndarray) -> float | None:
    """The roll rate (deg/s) of the samples ``use`` of a flight from the centripetal force: a board
    spinning at ``s`` about its long axis ``e`` reads ``-s^2 r_perp`` at ``r`` (``r_perp``: the part
    of ``r`` across ``e``), whatever the gyro's range.  None with the sensor within
    `MIN_SPIN_ARM_M` of the axis or no sample."""
    e = tilt[0]  # the board's x in the permuted sensor frame
    r_perp = r_m - (e @ r_m) * e
    arm = float(np.linalg.norm(r_perp))
    if arm < MIN_SPIN_ARM_M or not use.any():
        return None
    s2 = -(acc_g[use] @ r_perp) * GRAVITY_MPS2 / arm**2
    return float(np.degrees(np.sqrt(max(float(np.median(s2)), 0.0))))


def _attitude(
    seg_t: np.ndarray, seg_w: np.ndarray, tilt: np.ndarray, pop_s: float, landing_s: float, g0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, board-frame rates (deg/s) from ``pop_s`` to ``landing_s`` and the unwrapped ZYX
    angles (deg) from level (gravity ``g0`` before the pop, heading 0) through the trick."""
    ts, vs = _window(seg_t, seg_w @ tilt.T, pop_s, landing_s)
    r0, p0 = gravity_tilt(g0)
    quat = integrate_gyro(ts, np.radians(vs), euler_to_quat(float(r0), float(p0), 0.0))
    return ts, vs, quat_to_euler_unwrapped_deg(quat)


def _measure(
    t, w, gsat, asat, acc, tilt, exp, full_scale, inertia, pop_s, takeoff_s, a, b, quality, keep, recording, r
) -> Trick:
    """Roll, heading, kind and the rest of one trick (pop at ``pop_s``, free fall ``[a, b)``)."""
    landing_s = events.midpoint(t, b - 1)
    notes: list[str] = []
    # rebuild saturated rates: torque-free physics in the free fall, splines elsewhere
    lo = int(np.searchsorted(t, pop_s - 0.05))
    hi = min(int(np.searchsorted(t, landing_s + SETTLE_S[1])) + 1, len(t))
    seg_t = t[lo:hi]
    seg_w = np.degrees(w[lo:hi])
    seg_sat = gsat[lo:hi]
    seg_asat = asat[lo:hi]
    in_flight = np.zeros(hi - lo, bool)
    in_flight[max(a - lo, 0) : max(b - lo, 0)] = True
    n_sat = int(seg_sat[(seg_t >= pop_s) & (seg_t <= landing_s)].any(axis=1).sum())
    before = _span(t, pop_s - 0.3, pop_s - 0.02)
    g0 = (acc[before] @ tilt.T).mean(axis=0) if len(acc[before]) >= 2 else np.array([0.0, 0.0, 1.0])
    settle = _span(t, landing_s + SETTLE_S[0], landing_s + SETTLE_S[1])
    g1 = (acc[settle] @ tilt.T).mean(axis=0) if len(acc[settle]) >= 2 else None
    landed = False
    if g1 is not None:
        up = np.clip(g1[2] / max(float(np.linalg.norm(g1)), 1e-9), -1.0, 1.0)
        landed = bool(np.degrees(np.arccos(up)) < LANDED_DEG)
    else:
        notes.append("the recording ends before the board settles after the landing")
    if n_sat:
        seg_w, _ = repair_saturation(seg_t, seg_w, seg_sat, full_scale, in_flight, inertia)
        notes.append(
            f"{n_sat} samples with the gyro at full scale, rebuilt (torque-free rotation, level landing)"
        )
        # closing the roll by gravity holds where the body-x integral is whole turns: not for a
        # shove, whose precession leaves it off by up to a quarter turn
        if landed and abs(_attitude(seg_t, seg_w, tilt, pop_s, landing_s, g0)[2][-1, 2]) < SHOVE_DEG:
            clipped_x = seg_sat[:, 0] & in_flight
            readable = clipped_x & ~seg_asat.any(axis=1)
            # the readable samples must be most of the clipped ones: where the accelerometer clips
            # too, the ones left are the slowest (the edges of the clip)
            spin = (
                _centripetal_rate(acc[lo:hi], np.asarray(r, float), tilt, readable)
                if readable.sum() >= 0.5 * clipped_x.sum()
                else None
            )
            seg_w = _close_roll(seg_t, seg_w, clipped_x, tilt, pop_s, landing_s, g0, g1, spin)
    ts, vs, euler = _attitude(seg_t, seg_w, tilt, pop_s, landing_s, g0)
    roll = float(np.sum(0.5 * (vs[1:, 0] + vs[:-1, 0]) * np.diff(ts)))
    peak = tuple(float(v) for v in np.max(np.abs(vs), axis=0))
    d_roll, d_yaw = float(euler[-1, 0] - euler[0, 0]), float(euler[-1, 2] - euler[0, 2])
    flip, shove = turns(d_roll, d_yaw, exp.rider.stance)
    kind = classify(d_roll, d_yaw, exp.rider.stance)
    for g0_, g1_ in quality.gaps_s:
        if g1_ > pop_s and g0_ < landing_s:
            notes.append(f"a gap in the time stamps inside the trick ({g0_:.3f}-{g1_:.3f} s)")
    raw_t = recording.time_s
    missing = int((~keep[_span(raw_t, pop_s, landing_s)]).sum())
    if missing:
        notes.append(f"{missing} held or dropped rows inside the trick treated as missing")
    if (
        abs(abs(d_roll) - 360 * abs(round(d_roll / 360))) > 60
        or abs(abs(d_yaw) - 180 * abs(round(d_yaw / 180))) > 45
    ):
        notes.append(f"far from a whole flip or half shove (roll {d_roll:.0f} deg, heading {d_yaw:.0f} deg)")
    return Trick(
        kind=kind,
        pop_s=float(pop_s),
        takeoff_s=float(takeoff_s),
        free_fall_s=float(t[a]),
        landing_s=landing_s,
        airtime_s=landing_s - float(takeoff_s),
        roll_deg=roll,
        yaw_deg=d_yaw,
        pitch_peak_deg=float(np.max(np.abs(euler[:, 1]))),
        flip_turns=flip,
        shove_half_turns=shove,
        peak_rate_dps=peak,  # type: ignore[arg-type]
        saturated_samples=n_sat,
        landed=landed,
        warnings=tuple(notes),
    )
