"""Trick kinds in the planner: plan time per kind on the street preset, and the re-simulated landing.

Every kind of `kickflip.dynamics.trick_kinds` for both stances on ``[board] preset = "street"``
(its ``[plan]`` defaults), through `kickflip.plan`: the time of one plan with the compiled libraries
loaded (warm: one plan of the kind first, then the median and the range of the repeats), the least
peak pitch, and the roll and heading at the target re-simulated by SciPy's DOP853 from the plan's
flick and scoop (an integrator of this study's own, sharing no code with ``kickflip.dynamics``).
"""

from __future__ import annotations

import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

TITLE = "Trick kinds: plan time per kind on the street preset, re-simulated"


def _rot(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix of a scalar-first quaternion (SciPy's, scalar last)."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def _resimulate(plan: dict, inertia) -> tuple[float, float]:
    """Roll and heading (deg, unwrapped ZYX) at the target time of a plan JSON, DOP853 rtol 1e-10."""
    inertia = np.asarray(inertia, float)
    f0, f1 = plan["start_s"], plan["start_s"] + plan["duration_s"]
    sc = plan["scoop"] or {"force_N": 0.0, "point_m": [0, 0, 0], "direction": [0, 1, 0], "start_s": 1e9}
    s0 = sc["start_s"]
    s1 = s0 + sc.get("duration_s", 1.0)

    def rhs(t, y):
        q, w = y[:4], y[4:]
        rt = _rot(q).T
        tau = np.zeros(3)
        if f0 <= t < f1:
            tau += np.cross(plan["point_m"], rt @ (plan["force_N"] * np.asarray(plan["direction"])))
        if s0 < t < s1:
            push = sc["force_N"] * math.sin(math.pi * (t - s0) / (s1 - s0)) ** 2
            tau += np.cross(sc["point_m"], rt @ (push * np.asarray(sc["direction"])))
        p, qq, r = w
        qdot = 0.5 * np.array([[0, -p, -qq, -r], [p, 0, r, -qq], [qq, -r, 0, p], [r, qq, -p, 0]]) @ q
        return np.concatenate([qdot, (tau - np.cross(w, inertia * w)) / inertia])

    t_end = plan["target_time_s"]
    edges = sorted({0.0, t_end, *(e for e in (f0, f1, s0, s1) if 0 < e < t_end)})
    y = np.array([1.0, 0, 0, 0, 0, 0, 0])
    qs = [y[:4]]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sol = solve_ivp(rhs, (a, b), y, "DOP853", rtol=1e-10, atol=1e-12, max_step=5e-4, dense_output=True)
        tt = np.linspace(a, b, max(2, int((b - a) / 2e-4)))
        qs.extend(sol.sol(tt)[:4].T[1:])
        y = sol.y[:, -1]
    w, x, yy, z = (np.asarray(qs) / np.linalg.norm(qs, axis=1)[:, None]).T
    roll = np.unwrap(np.arctan2(2 * (w * x + yy * z), 1 - 2 * (x * x + yy * yy)))
    heading = np.unwrap(np.arctan2(2 * (w * z + x * yy), 1 - 2 * (yy * yy + z * z)))
    return math.degrees(roll[-1]), math.degrees(heading[-1])


def run(quick: bool) -> str:
    import kickflip
    from kickflip.dynamics.board import STREET_BOARD
    from kickflip.dynamics.trick_kinds import PLAN_KINDS

    repeats = 1 if quick else 3
    rows = []
    worst = 0.0
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for stance in ("regular", "goofy"):
            meta = Path(tmp) / f"{stance}.toml"
            meta.write_text(f'[board]\npreset = "street"\n[rider]\nstance = "{stance}"\n')
            for kind in PLAN_KINDS:
                kickflip.plan(meta, kind=kind)  # warm: compiled (or loaded) once per problem structure
                times = []
                for _ in range(repeats):
                    t = time.perf_counter()
                    p = kickflip.plan(meta, kind=kind)
                    times.append(time.perf_counter() - t)
                j = p.to_json()
                roll, heading = _resimulate(j, STREET_BOARD.inertia)
                d_roll = roll - j["target_roll_deg"]
                d_head = heading - j["target_heading_deg"] if j["target_heading_deg"] is not None else None
                worst = max(worst, abs(d_roll), abs(d_head or 0.0))
                rows.append(
                    f"| {stance} | {kind} | {j['target_roll_deg']:+.0f} | "
                    + ("-" if d_head is None else f"{j['target_heading_deg']:+.0f}")
                    + f" | {statistics.median(times):.2f} ({min(times):.2f}-{max(times):.2f}) | "
                    f"{j['max_abs_pitch_deg']:.2f} | {d_roll:+.3f} | "
                    + ("-" if d_head is None else f"{d_head:+.3f}")
                    + f" | {j['lands_as']} | {'yes' if j['scoop'] else 'no'} |"
                )
    load1 = os.getloadavg()[0]
    return "\n".join(
        [
            'Every kind for both stances on `[board] preset = "street"` with its `[plan]` defaults, '
            "through `kickflip.plan(meta, kind=...)`: one plan of the kind first (compiling or loading its "
            f"libraries), then {repeats} timed plan(s): median (range), s. Re-simulation: the plan's flick "
            "and scoop from rest by SciPy's DOP853 (rtol 1e-10, this study's own integrator), roll and "
            "heading (unwrapped ZYX) at the target minus the target. Target: <= 5 s per trick (warm), "
            "within +-2 deg.",
            "",
            "| stance | kind | target roll (deg) | target heading (deg) | plan time (s) | peak pitch (deg) | "
            "roll error (deg) | heading error (deg) | lands as | scoop |",
            "|---|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            f"Largest re-simulated error: {worst:.3f} deg. Machine load average (1 min) before / after: "
            f"{load0:.1f} / {load1:.1f} on {os.cpu_count()} cores (other work on the machine lengthens "
            "the times).",
        ]
    )
