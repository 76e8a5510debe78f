"""Randomised, seeded street sessions with their own truth, for the tests and the ``tricks`` benchmark.

``generate_session(seed, **options)`` draws a whole riding session on a street board: riding with
carving and vibration, bumps and curb drops, sometimes standing still first, and tricks of every
kind (`KINDS`) for a regular or goofy rider, each simulated by `street_trick` (pop, flick and scoop,
feet levelling, torque-free flight, a landing on one truck then the other); the IMU of `street_imu`
(off-centre, misoriented, 100-1000 Hz, jitter, held repeats, dropouts, gaps, bias, noise,
quantisation, clipping).  Nothing here uses ``kickflip.dynamics``: the truth shares no code with
the tool it tests.

Options (each drawn from the seed when absent): ``duration_s``, ``rate_hz``, ``n_tricks``,
``kinds`` (a sequence to draw from, or one kind), ``trick_free``, ``stance``, ``still_first``,
``axes``, ``gyro_range_dps``, ``accel_range_g``, ``tilt_deg``, ``position_m``, ``position_given``,
``held_prob``, ``dropout_prob``, ``n_gaps``, ``n_bumps``, ``n_curbs``.

`StreetSession.truth` is one session in the format of ``shared/data/street/truth.json`` plus
``riding_s``, ``stance`` and details (see `StreetSession`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from kickflip.testing.street_imu import ImuConfig, ImuOutput, draw_imu, record
from kickflip.testing.street_ride import Bump, CurbDrop, RidePlan, draw_ride, ride_signals, riding_intervals
from kickflip.testing.street_rotations import euler_rates_to_body, euler_to_rot, smoothstep
from kickflip.testing.street_trick import (
    G_UP,
    KINDS,
    RideBase,
    StreetBoardTruth,
    TrickPiece,
    TrickRejected,
    draw_board,
    draw_plan,
    simulate_trick,
)

__all__ = ["KINDS", "StreetSession", "generate_session"]

CSV_HEADER = "time_s,acc_x_g,acc_y_g,acc_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps"
TRICK_SPACING_S = 2.5
MAX_ATTEMPTS = 8


@dataclass(frozen=True)
class StreetSession:
    """A generated session.

    ``time_s`` (N,), ``acc_g`` (N, 3), ``gyro_dps`` (N, 3): what the logger wrote (sensor axes).
    ``truth``: the session's truth (the format of one session of ``truth.json``: sample_rate_hz,
    axes, tilt_deg, sensor_position_m, sensor_position_given, held_repeats, tricks; plus riding_s,
    stance, and details of the IMU and the logger).  ``pieces``: the simulated tricks.  ``grid_*``:
    the true motion on the generator's fine grid (body rate and angular acceleration, rad/s and
    rad/s^2, specific force at the centre of mass, body, m/s^2, attitude quaternions, scalar last).
    ``imu``: the sensor, ``output``: the logger's output with the noise-free readings.
    """

    seed: int
    time_s: np.ndarray
    acc_g: np.ndarray
    gyro_dps: np.ndarray
    truth: dict
    imu: ImuConfig
    board: StreetBoardTruth
    ride: RidePlan
    pieces: tuple[TrickPiece, ...]
    grid_time_s: np.ndarray
    grid_quat: np.ndarray
    grid_omega: np.ndarray
    grid_domega: np.ndarray
    grid_f_com: np.ndarray
    output: ImuOutput

    @property
    def stance(self) -> str:
        return self.truth["stance"]

    def experiment_toml(self) -> str:
        """The experiment file a user would write: board preset, stance, axes and full scales (the
        sensor position only when the session says it is known; never the tilt)."""
        lines = ["[board]", 'preset = "street"', "", "[rider]", f'stance = "{self.stance}"', "", "[sensor]"]
        if self.imu.position_given:
            pos = ", ".join(f"{v:.3f}" for v in self.imu.position_m)
            lines.append(f"position_m = [{pos}]")
        axes = ", ".join(f'"{a}"' for a in self.imu.axes)
        lines += [
            f"axes = [{axes}]",
            f"gyro_range_dps = {self.imu.gyro_range_dps:g}",
            f"accel_range_g = {self.imu.accel_range_g:g}",
        ]
        return "\n".join(lines) + "\n"

    def csv_text(self) -> str:
        rows = np.column_stack([self.time_s, self.acc_g, self.gyro_dps])
        fmt = "%.6f,%.5f,%.5f,%.5f,%.4f,%.4f,%.4f"
        body = "\n".join(fmt % tuple(r) for r in rows) if len(rows) < 2000 else _fast_rows(rows)
        return CSV_HEADER + "\n" + body + "\n"

    def write(self, folder: Path, name: str) -> tuple[Path, Path]:
        """Write ``folder/name.csv`` (spec section 3 columns) and ``folder/name.toml``; each to a
        temporary file first, then renamed.  Returns the two paths."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        out = []
        for suffix, text in ((".csv", self.csv_text()), (".toml", self.experiment_toml())):
            path = folder / f"{name}{suffix}"
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, path)
            out.append(path)
        return out[0], out[1]


def _fast_rows(rows: np.ndarray) -> str:
    import io

    buf = io.StringIO()
    np.savetxt(buf, rows, fmt=["%.6f", "%.5f", "%.5f", "%.5f", "%.4f", "%.4f", "%.4f"], delimiter=",")
    return buf.getvalue().rstrip("\n")


# ----------------------------------------------------------------------------- layout


def _pick(rng: np.random.Generator, options: dict, key: str, draw):
    value = options.get(key)
    return draw() if value is None else value


def _trick_times(rng: np.random.Generator, intervals: list[tuple[float, float]], n: int) -> list[float]:
    """``n`` pop times inside the riding ``intervals``, at least `TRICK_SPACING_S` apart."""
    slots = [(a + 1.5, b - 1.5) for a, b in intervals if b - a > 3.2]
    times: list[float] = []
    for _ in range(n):
        for _attempt in range(200):
            lengths = np.array([max(b - a, 0.0) for a, b in slots])
            if lengths.sum() <= 0:
                return sorted(times)
            k = int(rng.choice(len(slots), p=lengths / lengths.sum()))
            t = rng.uniform(*slots[k])
            if all(abs(t - u) >= TRICK_SPACING_S for u in times):
                times.append(float(t))
                break
    return sorted(times)


def _obstacles(
    rng: np.random.Generator, intervals, tricks: list[float], n_bumps: int, n_curbs: int
) -> tuple[tuple[Bump, ...], tuple[CurbDrop, ...]]:
    def free_time() -> float | None:
        lengths = np.array([b - a for a, b in intervals])
        for _ in range(100):
            k = int(rng.choice(len(intervals), p=lengths / lengths.sum()))
            a, b = intervals[k]
            if b - a < 1.0:
                continue
            t = rng.uniform(a + 0.4, b - 0.4)
            if all(abs(t - u) > 1.2 for u in tricks):
                return float(t)
        return None

    bumps = []
    for _ in range(n_bumps):
        t = free_time()
        if t is not None:
            # the wheels' urethane and the bushings spread a crack over tens of milliseconds
            bumps.append(Bump(t, rng.uniform(0.001, 0.005), rng.uniform(0.025, 0.08)))
    curbs = []
    for _ in range(n_curbs):
        t = free_time()
        if t is not None:
            curbs.append(
                CurbDrop(t, rng.uniform(0.04, 0.16), rng.uniform(0.05, 0.3), rng.uniform(0.025, 0.05))
            )
    return tuple(bumps), tuple(curbs)


# ----------------------------------------------------------------------------- session


def generate_session(seed: int, **options) -> StreetSession:
    """A seeded random street session (see the module docstring for ``options``)."""
    rng = np.random.default_rng(seed)
    unknown = set(options) - _OPTIONS
    if unknown:
        raise TypeError(f"unknown options {sorted(unknown)}; expected {sorted(_OPTIONS)}")
    duration = float(_pick(rng, options, "duration_s", lambda: rng.uniform(40.0, 120.0)))
    stance = str(_pick(rng, options, "stance", lambda: "regular" if rng.random() < 0.6 else "goofy"))
    if stance not in ("regular", "goofy"):
        raise ValueError(f"stance must be 'regular' or 'goofy', got {stance!r}")
    trick_free = bool(_pick(rng, options, "trick_free", lambda: rng.random() < 0.15))
    kinds = options.get("kinds") or KINDS
    if isinstance(kinds, str):
        kinds = (kinds,)
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"unknown trick kind {k!r}; choose from {KINDS}")
    still_first = bool(_pick(rng, options, "still_first", lambda: rng.random() < 0.5))
    board = draw_board(rng)
    imu = draw_imu(rng, **{k: options.get(k) for k in _IMU_OPTIONS})
    ride = draw_ride(rng, duration, board.wheelbase_m, still_first, stop_mid=rng.random() < 0.3)
    intervals = riding_intervals(ride)
    riding_total = sum(b - a for a, b in intervals)
    n_default = 0 if trick_free else max(1, int(round(riding_total / rng.uniform(6.0, 12.0))))
    n_tricks = 0 if trick_free else int(_pick(rng, options, "n_tricks", lambda: n_default))
    pops = _trick_times(rng, intervals, n_tricks)
    n_bumps = int(
        _pick(rng, options, "n_bumps", lambda: int(rng.poisson(riding_total * rng.uniform(0.05, 0.4))))
    )
    n_curbs = int(_pick(rng, options, "n_curbs", lambda: int(rng.integers(0, 3))))
    bumps, curbs = _obstacles(rng, intervals, pops, n_bumps, n_curbs)
    ride = dataclasses.replace(ride, bumps=bumps, curbs=curbs)

    fs_grid = 2000.0 if imu.rate_hz <= 400 else 4000.0
    grid = np.arange(0.0, duration, 1.0 / fs_grid)
    sig = ride_signals(ride, grid, rng)
    yaw_offset = np.zeros_like(grid)
    pieces: list[TrickPiece] = []
    kind_list = [str(kinds[int(rng.integers(len(kinds)))]) for _ in pops]
    for pop, kind in zip(pops, kind_list, strict=True):
        piece = _one_trick(rng, kind, stance, pop, board, sig, yaw_offset)
        if piece is None:
            continue
        pieces.append(piece)
        yaw_offset[grid >= piece.plan.landing_s] += piece.yaw_offset_rad
    quat, omega, domega, f_com = _assemble(sig, yaw_offset, pieces, board)
    keep_out = [(p.plan.snap_s, p.plan.settle_s) for p in pieces]
    out = record(imu, grid, omega, domega, f_com, rng, keep_out)
    truth = _session_truth(imu, out, pieces, ride, stance, intervals)
    return StreetSession(
        seed=seed,
        time_s=out.time_s,
        acc_g=out.acc_g,
        gyro_dps=out.gyro_dps,
        truth=truth,
        imu=imu,
        board=board,
        ride=ride,
        pieces=tuple(pieces),
        grid_time_s=grid,
        grid_quat=quat,
        grid_omega=omega,
        grid_domega=domega,
        grid_f_com=f_com,
        output=out,
    )


_IMU_OPTIONS = (
    "rate_hz",
    "axes",
    "gyro_range_dps",
    "accel_range_g",
    "tilt_deg",
    "position_m",
    "position_given",
    "held_prob",
    "dropout_prob",
    "n_gaps",
)
_OPTIONS = {
    "duration_s",
    "n_tricks",
    "kinds",
    "trick_free",
    "stance",
    "still_first",
    "n_bumps",
    "n_curbs",
    *_IMU_OPTIONS,
}


def _travel_accel(sig, yaw_offset: np.ndarray, idx: slice | np.ndarray) -> np.ndarray:
    """Horizontal acceleration of the centre of mass (world, m/s^2): speed changes along the travel
    direction and the centripetal part of carving (the direction of travel follows the board's
    heading or its reverse after a half-turn)."""
    heading = sig.yaw[idx] + yaw_offset[idx]
    reverse = np.cos(yaw_offset[idx]) < 0.0
    chi = heading + np.where(reverse, np.pi, 0.0)
    d = np.stack([np.cos(chi), np.sin(chi), np.zeros_like(chi)], axis=1)
    d_perp = np.stack([-np.sin(chi), np.cos(chi), np.zeros_like(chi)], axis=1)
    return sig.accel_mps2[idx, None] * d + (sig.speed_mps[idx] * sig.dyaw[idx])[:, None] * d_perp


def _one_trick(rng, kind, stance, pop, board, sig, yaw_offset) -> TrickPiece | None:
    t = sig.time_s
    for _ in range(MAX_ATTEMPTS):
        plan = draw_plan(kind, stance, pop, rng)
        m = (t >= plan.snap_s - 0.1) & (t <= plan.settle_s + 0.1)
        idx = np.flatnonzero(m)
        base = RideBase(
            time_s=t[idx],
            angles=(sig.roll[idx], sig.pitch[idx], sig.yaw[idx] + yaw_offset[idx]),
            rates=(sig.droll[idx], sig.dpitch[idx], sig.dyaw[idx]),
            accel_world=_travel_accel(sig, yaw_offset, idx),
        )
        try:
            return simulate_trick(plan, board, base)
        except TrickRejected:
            continue
    return None


def _assemble(sig, yaw_offset: np.ndarray, pieces: Sequence[TrickPiece], board: StreetBoardTruth):
    t = sig.time_s
    dt = float(t[1] - t[0])
    env = sig.vib_env.copy()
    for p in pieces:
        a, b = p.plan.snap_s - 0.05, p.plan.settle_s
        quiet = 1.0 - smoothstep((t - (a - 0.03)) / 0.03) * (1.0 - smoothstep((t - b) / 0.08))
        env *= quiet
    d_env = np.gradient(env, dt)
    angles = (
        sig.roll + env * sig.vib_angles[:, 0],
        sig.pitch + env * sig.vib_angles[:, 1],
        sig.yaw + yaw_offset + env * sig.vib_angles[:, 2],
    )
    rates = tuple(
        base + env * sig.vib_rates[:, k] + d_env * sig.vib_angles[:, k]
        for k, base in enumerate((sig.droll, sig.dpitch, sig.dyaw))
    )
    rot = euler_to_rot(*angles)
    omega = euler_rates_to_body(angles, rates)
    domega = np.gradient(omega, dt, axis=0)
    acc = _travel_accel(sig, yaw_offset, slice(None))
    acc[:, 2] += sig.vertical_mps2 + env * sig.vib_vertical_mps2
    f_com = rot.inv().apply(acc + G_UP)
    quat = rot.as_quat()
    for p in pieces:
        m = (t >= p.time_s[0]) & (t <= p.time_s[-1])
        tt = t[m]
        q = p.rot.as_quat()
        flips = np.where(np.sum(q[1:] * q[:-1], axis=1) < 0.0, -1.0, 1.0)
        q[1:] *= np.cumprod(flips)[:, None]  # a continuous quaternion path for interpolation
        qi = np.stack([np.interp(tt, p.time_s, q[:, k]) for k in range(4)], axis=1)
        qi /= np.linalg.norm(qi, axis=1, keepdims=True)
        quat[m] = qi
        for arr, src in ((omega, p.omega), (domega, p.domega), (f_com, p.f_body)):
            arr[m] = np.stack([np.interp(tt, p.time_s, src[:, k]) for k in range(3)], axis=1)
    return quat, omega, domega, f_com


def _session_truth(imu: ImuConfig, out: ImuOutput, pieces, ride: RidePlan, stance: str, intervals) -> dict:
    trick_time = sum(p.plan.settle_s - p.plan.snap_s for p in pieces)
    riding = sum(b - a for a, b in intervals) - trick_time
    return {
        "sample_rate_hz": imu.rate_hz,
        "axes": list(imu.axes),
        "tilt_deg": [round(v, 3) for v in imu.tilt_deg],
        "sensor_position_m": list(imu.position_m),
        "sensor_position_given": imu.position_given,
        "held_repeats": round(out.held_rows / max(out.time_s.size, 1), 4),
        "tricks": [p.truth for p in pieces],
        "riding_s": round(max(riding, 0.0), 3),
        "stance": stance,
        "duration_s": ride.duration_s,
        "still_s": [[max(a, 0.0), b] for a, b in ride.still],
        "gyro_range_dps": imu.gyro_range_dps,
        "accel_range_g": imu.accel_range_g,
        "lpf_hz": round(imu.lpf_hz, 2),
        "dropout_rows": out.dropout_rows,
        "gaps_s": [list(g) for g in out.gaps],
        "bumps_s": [round(b.time_s, 4) for b in ride.bumps],
        "curbs_s": [round(c.time_s, 4) for c in ride.curbs],
    }


def quat_rotation(session: StreetSession) -> Rotation:
    """The true attitude on the session's fine grid."""
    return Rotation.from_quat(session.grid_quat)
