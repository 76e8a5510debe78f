"""Batch simulation of many flips: CasADi compiled batch vs numpy vs a scipy loop, at matched accuracy.

Every method integrates the same flips (random flick force, point and direction around the
seed paper's flick; the paper board; a 25 ms rectangular pulse at 0.029 s; flight to 0.453 s;
states at 100 Hz).  Accuracy is measured against a tight scipy DOP853 reference (rtol = atol =
1e-12, integrated piecewise between the pulse edges) on a sample of flips, and the step or
tolerance of each method is chosen so that its end-attitude error is at most
``TARGET_END_ERR_DEG``.  Timings are medians of repeats in this process.

The reference and the numpy integrator below are written from spec section 2 in plain numpy;
they do not call the CasADi model.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from kickflip.dynamics.board import PAPER_BOARD
from kickflip.dynamics.effects import LAYOUT
from kickflip.dynamics.integrators import (
    DEFAULT_MAX_STEP_S,
    force_segments,
    integrate_batch,
    make_grid,
    pulse_force,
    step_forces,
)
from kickflip.dynamics.model import get_model
from kickflip.dynamics.simulate import output_times

TITLE = "Batch simulation of 10,000 flips"

G = np.array([0.0, 0.0, -9.80665])
START_S, DURATION_S, T_END_S, FS_OUT_HZ = 0.029, 0.025, 0.453, 100.0
#: matched accuracy: largest end-attitude error over the sample of flips, deg
TARGET_END_ERR_DEG = 0.01
STEPS_MS = (5.0, 4.0, 2.0, 1.0, 0.5, 0.25)


# ----------------------------------------------------------------------------- flips


@dataclass(frozen=True)
class Flips:
    """B flicks: force (B,), point (B,3) body m, unit direction (B,3) world; inertia (3,), mass."""

    force_N: np.ndarray
    point_m: np.ndarray
    direction: np.ndarray
    inertia: np.ndarray
    mass_kg: float

    @property
    def n(self) -> int:
        return len(self.force_N)

    def subset(self, k: int) -> Flips:
        return Flips(self.force_N[:k], self.point_m[:k], self.direction[:k], self.inertia, self.mass_kg)

    def tail(self) -> Flips:
        """The last flip alone."""
        return Flips(self.force_N[-1:], self.point_m[-1:], self.direction[-1:], self.inertia, self.mass_kg)


def random_flips(n: int, seed: int = 0) -> Flips:
    """Around the paper's flick (5 N at (89.5, 42.5) mm, straight down): force 3-9 N (peak roll
    rate up to ~1600 deg/s), point within the plan ranges, direction within 20 deg of down."""
    rng = np.random.default_rng(seed)
    force = rng.uniform(3.0, 9.0, n)
    point = np.column_stack([rng.uniform(0.06, 0.13, n), rng.uniform(0.02, 0.055, n), np.zeros(n)])
    tilt = np.radians(rng.uniform(0.0, 20.0, n))
    az = rng.uniform(0.0, 2 * np.pi, n)
    direction = np.column_stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
    return Flips(force, point, direction, np.array(PAPER_BOARD.inertia), PAPER_BOARD.mass_kg)


def thetas_for(flips: Flips) -> np.ndarray:
    base = LAYOUT.vector(
        {
            "inertia_x_kgm2": flips.inertia[0],
            "inertia_y_kgm2": flips.inertia[1],
            "inertia_z_kgm2": flips.inertia[2],
            "mass_kg": flips.mass_kg,
            "flick_end_s": START_S + DURATION_S,
        }
    )
    th = np.tile(base, (flips.n, 1))
    for k, name in enumerate(("point_x_m", "point_y_m", "point_z_m")):
        th[:, LAYOUT.index[name]] = flips.point_m[:, k]
    for k, name in enumerate(("dir_x", "dir_y", "dir_z")):
        th[:, LAYOUT.index[name]] = flips.direction[:, k]
    return th


# ------------------------------------------------------- plain-numpy physics (spec section 2)


def _quat_rotmat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def rigid_rhs(x: np.ndarray, force: np.ndarray, flips: Flips) -> np.ndarray:
    """d/dt of the rigid state (B, 13) = [q, omega, pos, vel]; ``force`` (B,) N."""
    q, w, vel = x[:, 0:4], x[:, 4:7], x[:, 10:13]
    f_world = force[:, None] * flips.direction
    f_body = np.einsum("bji,bj->bi", _quat_rotmat(q), f_world)  # R^T f
    tau = np.cross(flips.point_m, f_body)
    iw = flips.inertia * w
    wdot = (tau - np.cross(w, iw)) / flips.inertia
    qw, qx, qy, qz = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    p, qq, r = w[:, 0], w[:, 1], w[:, 2]
    qdot = 0.5 * np.column_stack(
        [
            -qx * p - qy * qq - qz * r,
            qw * p + qy * r - qz * qq,
            qw * qq - qx * r + qz * p,
            qw * r + qx * qq - qy * p,
        ]
    )
    return np.column_stack([qdot, wdot, vel, f_world / flips.mass_kg + G])


def rk4_numpy(flips: Flips, t_knots: np.ndarray, out_index: np.ndarray) -> np.ndarray:
    """Classic RK4 vectorised over flips on the split grid (force at each step's start, middle and
    end, one-sided at the pulse edges; quaternion re-normalised), states at ``out_index`` (B, K, 13)."""
    b = flips.n
    x = np.zeros((b, 13))
    x[:, 0] = 1.0
    pulse = pulse_force(1.0, START_S, DURATION_S)
    out = np.empty((b, len(out_index), 13))
    want = {int(k): j for j, k in enumerate(out_index)}
    if 0 in want:
        out[:, want[0]] = x
    for i in range(len(t_knots) - 1):
        t0, h = t_knots[i], t_knots[i + 1] - t_knots[i]
        f0, fm, f1 = (
            flips.force_N * float(pulse(np.array(s))) for s in (t0 + 1e-7 * h, t0 + h / 2, t0 + h - 1e-7 * h)
        )
        k1 = rigid_rhs(x, f0, flips)
        k2 = rigid_rhs(x + h / 2 * k1, fm, flips)
        k3 = rigid_rhs(x + h / 2 * k2, fm, flips)
        k4 = rigid_rhs(x + h * k3, f1, flips)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[:, 0:4] /= np.linalg.norm(x[:, 0:4], axis=1, keepdims=True)
        if i + 1 in want:
            out[:, want[i + 1]] = x
    return out


def _rigid_rhs_scalar(
    force: float, r: tuple, u: tuple, inertia: tuple, mass: float
) -> Callable[[float, np.ndarray], list]:
    """A single-flip right-hand side in plain Python floats (the fastest form for solve_ivp)."""
    rx, ry, rz = r
    ix, iy, iz = inertia
    fx, fy, fz = force * u[0], force * u[1], force * u[2]

    def f(_t: float, s: np.ndarray) -> list:
        qw, qx, qy, qz, p, q, rr = (float(v) for v in s[:7])
        # f_body = R^T f_world
        bx = (1 - 2 * (qy * qy + qz * qz)) * fx + 2 * (qx * qy + qw * qz) * fy + 2 * (qx * qz - qw * qy) * fz
        by = 2 * (qx * qy - qw * qz) * fx + (1 - 2 * (qx * qx + qz * qz)) * fy + 2 * (qy * qz + qw * qx) * fz
        bz = 2 * (qx * qz + qw * qy) * fx + 2 * (qy * qz - qw * qx) * fy + (1 - 2 * (qx * qx + qy * qy)) * fz
        tx, ty, tz = ry * bz - rz * by, rz * bx - rx * bz, rx * by - ry * bx
        return [
            0.5 * (-qx * p - qy * q - qz * rr),
            0.5 * (qw * p + qy * rr - qz * q),
            0.5 * (qw * q - qx * rr + qz * p),
            0.5 * (qw * rr + qx * q - qy * p),
            (tx - (iz - iy) * q * rr) / ix,
            (ty - (ix - iz) * rr * p) / iy,
            (tz - (iy - ix) * p * q) / iz,
            s[10],
            s[11],
            s[12],
            fx / mass,
            fy / mass,
            fz / mass - 9.80665,
        ]

    return f


def _rigid_rhs_numpy(force: float, flip: Flips) -> Callable[[float, np.ndarray], np.ndarray]:
    """A single-flip right-hand side through the vectorised numpy code (as one usually writes it)."""
    f = np.array([force])

    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        return rigid_rhs(s[None, :], f, flip)[0]

    return rhs


def scipy_flip(
    flips: Flips, k: int, t_out: np.ndarray, method: str, rtol: float, atol: float, numpy_rhs: bool = False
) -> np.ndarray:
    """One flip with ``solve_ivp``, piecewise between the pulse edges: states at ``t_out`` (K, 13)."""
    edges = [t_out[0], START_S, START_S + DURATION_S, t_out[-1]]
    x = np.zeros(13)
    x[0] = 1.0
    out = np.empty((len(t_out), 13))
    for j, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        force = float(flips.force_N[k]) if j == 1 else 0.0
        inside = (t_out >= a) & (t_out <= b) if j == 0 else (t_out > a) & (t_out <= b)
        if j == 0 and force == 0.0:  # at rest before the flick: nothing moves
            out[inside] = x
            continue
        if numpy_rhs:
            fn = _rigid_rhs_numpy(force, flips.subset(k + 1).tail())
        else:
            fn = _rigid_rhs_scalar(
                force, tuple(flips.point_m[k]), tuple(flips.direction[k]), tuple(flips.inertia), flips.mass_kg
            )
        sol = solve_ivp(fn, (a, b), x, method=method, rtol=rtol, atol=atol, dense_output=True)
        if not sol.success:
            raise RuntimeError(sol.message)
        if inside.any():
            out[inside] = sol.sol(t_out[inside]).T
        x = sol.y[:, -1]
    return out


def reference(flips: Flips, t_out: np.ndarray) -> np.ndarray:
    """Tight DOP853 reference (rtol = atol = 1e-12): (B, K, 13)."""
    return np.stack([scipy_flip(flips, k, t_out, "DOP853", 1e-12, 1e-12) for k in range(flips.n)])


def errors(states: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(largest end-attitude error in deg: rotation angle between the quaternions; largest rate
    error over all samples in deg/s) over the flips."""
    lay = get_model("rigid").layout  # the reference integrates the rigid model's state
    qa, qb = states[:, -1, lay.attitude], ref[:, -1, lay.attitude]
    qa = qa / np.linalg.norm(qa, axis=1, keepdims=True)
    qb = qb / np.linalg.norm(qb, axis=1, keepdims=True)
    # relative rotation conj(qb) (x) qa: angle = 2 atan2(|vector part|, |scalar part|) (well conditioned)
    w = np.sum(qa * qb, axis=1)
    v = qb[:, 0:1] * qa[:, 1:] - qa[:, 0:1] * qb[:, 1:] - np.cross(qb[:, 1:], qa[:, 1:])
    ang = np.degrees(2 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w)))
    rate = np.degrees(np.abs(lay.rates_of(states) - lay.rates_of(ref)))
    return float(ang.max()), float(rate.max())


# ----------------------------------------------------------------------------- timing


def interleaved_medians(
    jobs: dict[str, Callable[[], object]], repeats: int
) -> tuple[dict[str, float], dict[str, float]]:
    """Median wall time and median process CPU time (all threads) of each job over ``repeats``
    rounds; each round runs every job once, so a change in machine load affects all alike."""
    wall: dict[str, list[float]] = {name: [] for name in jobs}
    cpu: dict[str, list[float]] = {name: [] for name in jobs}
    for _ in range(repeats):
        for name, job in jobs.items():
            c0, t0 = time.process_time(), time.perf_counter()
            job()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return (
        {name: float(np.median(v)) for name, v in wall.items()},
        {name: float(np.median(v)) for name, v in cpu.items()},
    )


def _grid(step_s: float):
    t_out = output_times(T_END_S, FS_OUT_HZ)
    grid = make_grid(t_out, [START_S, START_S + DURATION_S], step_s)
    forces = step_forces(pulse_force(1.0, START_S, DURATION_S), grid)
    return t_out, grid, forces


def casadi_batch(flips: Flips, step_s: float, compiled: bool, model: str = "rigid") -> np.ndarray:
    _, grid, forces = _grid(step_s)
    m = get_model(model)
    x0 = m.initial_state(0.0, 0.0, 0.0)
    return integrate_batch(
        m, x0, grid, forces, thetas_for(flips), tuple(grid.out_index), flips.force_N, compiled=compiled
    )


def step_study(quick: bool) -> list[str]:
    """Error of ``simulate`` vs the largest integration step, to choose ``DEFAULT_MAX_STEP_S``.

    Against the same simulation at a 0.05 ms step (RK4 converges as h^4: at 0.05 ms it is exact to
    ~1e-9 deg/s here; the oracle tests check RK4 itself against closed forms and DOP853).  Output at
    100 Hz (knots every 10 ms, so every step size is realised), flight to 0.453 s.  Effects at their
    typical sizes; table_contact's 1.5 ms release switch and rebound's onset at the flick end are
    the demanding ones.  Returns markdown table rows.
    """
    from kickflip.dynamics.experiment import default_experiment
    from kickflip.dynamics.simulate import simulate

    steps_ms = (2.0, 1.0) if quick else (4.0, 2.0, 1.0, 0.5)
    cases = [
        ("paper flick, 5 N", 5.0, "rigid", ()),
        ("paper flick, 5 N", 5.0, "paper", ()),
        ("strong flick, 11 N", 11.0, "rigid", ()),
        ("strong flick, 11 N", 11.0, "paper", ()),
        ("strong flick, 11 N", 11.0, "rigid", ("rebound",)),
        ("strong flick, 11 N", 11.0, "rigid", ("table_contact",)),
        ("strong flick, 11 N", 11.0, "rigid", ("rebound", "table_contact", "air_drag", "toe_friction")),
    ]
    if quick:
        cases = [cases[2], cases[5]]
    rows = [
        "| flick | model | effects | peak rate (deg/s) | "
        + " | ".join(f"{ms:g} ms" for ms in steps_ms)
        + " |",
        "|---|---|---|---|" + "---|" * len(steps_ms),
    ]
    for label, force, model, effects in cases:
        exp = default_experiment().with_flick(force_N=force)
        fine = simulate(exp, model, effects, t_end_s=T_END_S, fs_hz=FS_OUT_HZ, max_step_s=5e-5)
        cells = []
        for ms in steps_ms:
            tr = simulate(exp, model, effects, t_end_s=T_END_S, fs_hz=FS_OUT_HZ, max_step_s=ms * 1e-3)
            rate = np.max(np.abs(tr.rates_dps - fine.rates_dps))
            angle = np.max(np.abs(tr.euler_deg - fine.euler_deg))
            cells.append(f"{rate:.1e} / {angle:.1e}")
        peak = np.max(np.abs(fine.rates_dps))
        rows.append(
            f"| {label} | {model} | {', '.join(effects) or 'none'} | {peak:.0f} | " + " | ".join(cells) + " |"
        )
    return rows


def _fmt(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def _scipy_loop(sub: Flips, t_out: np.ndarray, method: str, rtol: float, numpy_rhs: bool = False):
    def loop() -> None:
        for k in range(sub.n):
            scipy_flip(sub, k, t_out, method, rtol, rtol * 1e-2, numpy_rhs)

    return loop


def run(quick: bool) -> str:
    n_flips = 10_000
    n_ref = 8 if quick else 30
    n_scipy = 40 if quick else 200
    n_vm = 400 if quick else 2000
    repeats = 3 if quick else 5
    flips = random_flips(n_flips, seed=1)
    sample = flips.subset(n_ref)
    t_out = output_times(T_END_S, FS_OUT_HZ)
    ref = reference(sample, t_out)

    # 1. RK4 step: error vs step on the sample (the CasADi VM; compiled code and the numpy RK4 are
    #    the same scheme, equal to rounding, as the errors at the chosen step below show)
    step_rows, rk4_errors = [], {}
    for ms in STEPS_MS:
        err = errors(casadi_batch(sample, ms * 1e-3, compiled=False), ref)
        rk4_errors[ms] = err
        steps = _grid(ms * 1e-3)[1].steps
        step_rows.append(f"| {ms:g} | {steps} | {err[0]:.2e} | {err[1]:.2e} |")
    step_ms = max(ms for ms in STEPS_MS if rk4_errors[ms][0] <= TARGET_END_ERR_DEG)
    step_s = step_ms * 1e-3
    n_steps = _grid(step_s)[1].steps
    n_free = sum(n for free, n in force_segments(_grid(step_s)[2]) if free)

    # 2. scipy solve_ivp: loosest tolerance meeting the target, for RK45 and DOP853
    scipy_choice = {}
    for method in ("RK45", "DOP853"):
        for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
            out = np.stack([scipy_flip(sample, k, t_out, method, rtol, rtol * 1e-2) for k in range(sample.n)])
            err = errors(out, ref)
            if err[0] <= TARGET_END_ERR_DEG:
                scipy_choice[method] = (rtol, err)
                break

    # 3. errors of the batch methods at the chosen step, and a first (compiling) call
    sub_scipy, sub_vm = flips.subset(n_scipy), flips.subset(n_vm)
    t0 = time.perf_counter()
    full = casadi_batch(flips, step_s, compiled=True)
    compile_s = time.perf_counter() - t0
    casadi_batch(flips, step_s, compiled=True, model="paper")
    casadi_batch(sub_vm, step_s, compiled=False)
    _, grid, _ = _grid(step_s)
    err_batch = errors(full[:n_ref], ref)  # the sample is the batch's first flips
    err_vm = errors(casadi_batch(sample, step_s, compiled=False), ref)
    err_np = errors(rk4_numpy(sample, grid.t_s, grid.out_index), ref)
    rtol_rk45, err_rk45 = scipy_choice["RK45"]
    err_np_rhs = errors(
        np.stack(
            [scipy_flip(sample, k, t_out, "RK45", rtol_rk45, rtol_rk45 * 1e-2, True) for k in range(sample.n)]
        ),
        ref,
    )

    # 4. timings, interleaved round by round
    jobs: dict[str, Callable[[], object]] = {
        "batch": lambda: casadi_batch(flips, step_s, compiled=True),
        "batch_paper": lambda: casadi_batch(flips, step_s, compiled=True, model="paper"),
        "vm": lambda: casadi_batch(sub_vm, step_s, compiled=False),
        "numpy": lambda: rk4_numpy(flips, grid.t_s, grid.out_index),
        "scipy_np_rhs": _scipy_loop(flips.subset(max(10, n_scipy // 4)), t_out, "RK45", rtol_rk45, True),
    }
    for method, (rtol, _) in scipy_choice.items():
        jobs[f"scipy_{method}"] = _scipy_loop(sub_scipy, t_out, method, rtol)
    load_before = os.getloadavg()[0]
    med, med_cpu = interleaved_medians(jobs, repeats)
    load_after = os.getloadavg()[0]
    counts = {
        "batch": n_flips,
        "batch_paper": n_flips,
        "vm": n_vm,
        "numpy": n_flips,
        "scipy_np_rhs": max(10, n_scipy // 4),
        **{f"scipy_{m}": n_scipy for m in scipy_choice},
    }
    rate = {k: counts[k] / med[k] for k in jobs}
    cpu_us = {k: med_cpu[k] / counts[k] * 1e6 for k in jobs}
    best = max(scipy_choice, key=lambda m: rate[f"scipy_{m}"])
    base = rate[f"scipy_{best}"]
    base_cpu = med_cpu[f"scipy_{best}"] / counts[f"scipy_{best}"] * 1e6

    rows = [
        ("CasADi compiled batch (`integrate_batch`), rigid", "batch", f"{step_ms:g} ({n_steps})", err_batch),
        ("CasADi compiled batch, model paper", "batch_paper", f"{step_ms:g} ({n_steps})", None),
        ("CasADi uncompiled (virtual machine), rigid", "vm", f"{step_ms:g} ({n_steps})", err_vm),
        ("numpy RK4 vectorised over flips", "numpy", f"{step_ms:g} ({n_steps})", err_np),
    ]
    rows += [
        (
            f"scipy `solve_ivp` loop, {m} rtol {scipy_choice[m][0]:g}, float right-hand side",
            f"scipy_{m}",
            "adaptive",
            scipy_choice[m][1],
        )
        for m in scipy_choice
    ]
    rows.append(
        (
            f"scipy `solve_ivp` loop, RK45 rtol {rtol_rk45:g}, numpy right-hand side",
            "scipy_np_rhs",
            "adaptive",
            err_np_rhs,
        )
    )
    compiled_rate = rate["batch"]
    lines = [
        f"{n_flips:,} flips, random around the seed paper's flick (force 3-9 N, point x 60-130 mm, "
        "y 20-55 mm, direction within 20 deg of straight down), paper board, 25 ms pulse at 0.029 s, "
        f"flight to {T_END_S} s, states (13: quaternion, rates, position, velocity) at {FS_OUT_HZ:g} Hz. "
        f"Threads: 2 (`os.cpu_count()` = {os.cpu_count()}). Errors against a DOP853 reference "
        f"(rtol = atol = 1e-12, piecewise between the pulse edges) on {n_ref} of the flips; every "
        f"method is set to an end-attitude error <= {TARGET_END_ERR_DEG} deg (rotation angle between "
        "the quaternions). Rate errors are the largest over all samples and flips; the MPU6050's "
        "noise is 0.05 deg/s.",
        "",
        "### RK4 error vs step (CasADi, model rigid)",
        "",
        "| max step (ms) | steps per flip | max end-attitude error (deg) | max rate error (deg/s) |",
        "|---|---|---|---|",
        *step_rows,
        "",
        f"Chosen RK4 step for the matched comparison: {step_ms:g} ms, the largest meeting the target "
        "(the grid's knots include the 100 Hz output times and the pulse edges, so a step is at most "
        "this long). The error falls ~16x per halving: fourth order through the pulse edges.",
        "",
        "### Throughput at matched accuracy",
        "",
        "| method | flips timed | step, ms (steps) | max end-attitude error (deg) | max rate error (deg/s) "
        "| flips/s | vs scipy loop | CPU time per flip (us) | CPU vs scipy loop |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, key, step, e in rows:
        es = ("-", "-") if e is None else (f"{e[0]:.2e}", f"{e[1]:.2e}")
        lines.append(
            f"| {name} | {counts[key]:,} | {step} | {es[0]} | {es[1]} | {_fmt(rate[key])} "
            f"| {rate[key] / base:.1f}x | {_fmt(cpu_us[key])} | {base_cpu / cpu_us[key]:.1f}x |"
        )
    lines += [
        "",
        f"Baseline (1.0x): the faster scipy loop ({best}, loosest rtol meeting the target, atol = rtol/100, "
        "a hand-written float right-hand side, integrated piecewise between the pulse edges). Loops are "
        "timed on a subset and scaled to flips/s (the time per flip does not depend on the count). "
        f"Timings: medians of {repeats} interleaved rounds (each round runs every method once). "
        f"Machine load average (1 min) before / after the timings: {load_before:.1f} / {load_after:.1f} "
        "on 2 cores (other work on the machine slows every method; the ratios are less affected).",
        "",
        f"**Compiled batch: {_fmt(compiled_rate)} flips/s = {compiled_rate / base:.0f}x the scipy loop** "
        f"in wall time; {base_cpu / cpu_us['batch']:.0f}x less CPU time per flip "
        f"(targets: >= 10,000 flips/s and >= 150x). First call (C code generation and compilation): "
        f"{compile_s:.1f} s, not included. With every effect neutral the batch uses the specialised "
        "step (`dynamics.integrators.neutral_step`), and on the steps without flick force (before and "
        f"after the pulse, {n_free} of the {n_steps} here) a force-free step "
        "(`dynamics.integrators.force_segments`): no force to turn into the body frame, about 45 % "
        "fewer operations; the paper model gains more there, its six sin/cos of the rotation matrix "
        "fold away with the force. Library default step `DEFAULT_MAX_STEP_S` = "
        f"{DEFAULT_MAX_STEP_S * 1e3:g} ms (chosen for the effects, see below).",
    ]
    lines += [
        "",
        "### The library's integration step (`DEFAULT_MAX_STEP_S`)",
        "",
        "Largest rate error (deg/s) / largest angle error (deg) of `simulate` over the flight, against "
        "the same simulation at a 0.05 ms step, by largest step:",
        "",
        *step_study(quick),
        "",
        "The requirement is an integration error well below the MPU6050's gyro noise (0.05 deg/s) for "
        "flicks up to the gyro range, with any effect on. 2 ms would do for the base model, but "
        "table_contact's 1.5 ms switch then costs ~0.06 deg/s; at 1 ms every case stays at or below "
        "~3e-3 deg/s (>= 15x under the noise), so `DEFAULT_MAX_STEP_S` = 1 ms.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(run("--quick" in sys.argv))
