"""An independent re-simulation of a street plan (the JSON of ``kickflip plan --from``), for the tests
and ``benchmarks/plan_from.py``.

Plain NumPy + SciPy: nothing here uses ``kickflip.dynamics``.  A rigid board with the diagonal
inertia the JSON states (``start.inertia_kgm2``) starts in the JSON's state (``start.initial_quat``,
body to world, and ``start.initial_rate_dps``, body rates) at ``start.model_start_s``; the push is
the toe's on the deck as docs/interfaces.md (section 14) describes it: the pulse
``(J / d) ((1 - a) (pi/2) sin(pi s) + 2 a sin^2(pi s))``, ``s = (t - onset) / d``, of shape ``a``
(``shape``), along the direction ``direction_body`` fixed in the board at the body point
``(x, y, 0)``: body torque ``r x (F u_body)`` (the push turns with the deck).
Euler's equations with quaternion kinematics, integrated piecewise between the pulse's ends with
DOP853 at rtol 1e-10.  Roll and pitch are the ZYX angles, the roll unwrapped as ``kickflip tricks``
reads a flip (the deck normal's turns).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def resimulate_street_plan(data: dict, which: str = "plan", dt_s: float = 5e-4) -> dict[str, np.ndarray]:
    """Times and the ZYX roll (unwrapped) and pitch (deg) of the flick ``data[which]`` (``"plan"`` or
    ``"inferred"``) from the JSON's start state to its target time, and the push's world direction at
    its pulse's middle."""
    start = data["start"]
    flick = data[which]
    inertia = np.asarray(start["inertia_kgm2"], float)
    r = np.array([flick["point_m"][0], flick["point_m"][1], 0.0])
    u = np.asarray(flick["direction_body"], float)
    u = u / np.linalg.norm(u)
    j, onset, dur, a = flick["impulse_Ns"], flick["onset_s"], flick["duration_s"], flick["shape"]
    # the torque per newton: constant, as the push is fixed in the board
    arm = np.cross(r, u)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, w = y[:4], y[4:7]
        s = (t - onset) / dur
        sin = math.sin(math.pi * s)
        force = j / dur * ((1.0 - a) * 0.5 * math.pi * sin + 2.0 * a * sin * sin) if 0.0 < s < 1.0 else 0.0
        tau = force * arm
        p, qq, rr = w
        omega = np.array([[0, -p, -qq, -rr], [p, 0, rr, -qq], [qq, -rr, 0, p], [rr, qq, -p, 0]])
        return np.concatenate([0.5 * omega @ q, (tau - np.cross(w, inertia * w)) / inertia])

    t0, t_end = start["model_start_s"], data["target_time_s"]
    mid = onset + 0.5 * dur
    edges = sorted({t0, t_end, *(e for e in (onset, mid, onset + dur) if t0 < e < t_end)})
    y0 = np.concatenate([start["initial_quat"], np.radians(start["initial_rate_dps"])])
    ts, ys, u_mid = [], [], None
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        grid = np.arange(lo, hi, dt_s)
        t_eval = np.append(grid[grid < hi], hi)  # (arange's last point may round past hi)
        sol = solve_ivp(rhs, (lo, hi), y0, "DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12)
        ts.append(sol.t[:-1])
        ys.append(sol.y[:, :-1])
        y0 = sol.y[:, -1]
        if hi == mid:
            u_mid = _rotation(y0[:4]) @ u
    t = np.append(np.concatenate(ts), t_end)
    quat = np.hstack([*ys, y0[:, None]])[:4]
    w, x, y, z = quat / np.linalg.norm(quat, axis=0)
    return {
        "time_s": t,
        "roll_deg": np.degrees(np.unwrap(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))),
        "pitch_deg": np.degrees(np.arcsin(np.clip(2 * (w * y - x * z), -1, 1))),
        # the push's world direction at its pulse's middle (None: the middle outside the flight)
        "direction_world_mid": u_mid,
    }


def street_plan_errors(data: dict) -> dict[str, float]:
    """The re-simulated plan against its target and its report: ``roll_error_deg`` (re-simulated roll
    at the target minus the target), ``report_roll_deg`` and ``report_pitch_deg`` (the JSON's roll and
    peak |pitch| minus the re-simulation's), ``report_direction_deg`` (the angle between the JSON's
    world direction at the pulse's middle and the re-simulation's), for the plan and the rider's
    inferred flick."""
    out = {}
    for which in ("plan", "inferred"):
        ref = resimulate_street_plan(data, which)
        u = ref["direction_world_mid"]
        cos = float(np.clip(u @ np.asarray(data[which]["direction_world"], float), -1.0, 1.0))
        out[f"{which}_report_direction_deg"] = math.degrees(math.acos(cos))
        roll = float(ref["roll_deg"][-1])
        peak = float(np.max(np.abs(ref["pitch_deg"][1:])))
        out[f"{which}_roll_deg"] = roll
        out[f"{which}_report_roll_deg"] = float(data[which]["roll_deg"] - roll)
        out[f"{which}_report_pitch_deg"] = float(data[which]["max_abs_pitch_deg"] - peak)
    out["roll_error_deg"] = out["plan_roll_deg"] - float(data["target_roll_deg"])
    return out
