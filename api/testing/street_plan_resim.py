"""An independent re-simulation of a street plan (the JSON of ``kickflip plan --from``), for the tests
and ``benchmarks/plan_from.py``.

Plain NumPy + SciPy: nothing here uses ``kickflip.dynamics``.  A rigid board with the diagonal
inertia the JSON states (``start.inertia_kgm2``) starts in the JSON's state (``start.initial_quat``,
body to world, and ``start.initial_rate_dps``, body rates) at ``start.model_start_s``; the push is
the raised cosine of docs/interfaces.md, ``(J / d) (1 - cos(2 pi (t - onset) / d))``, along the world
direction ``direction_world`` at the body point ``(x, y, 0)``: body torque ``r x (R^T F u)``.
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
    ``"inferred"``) from the JSON's start state to its target time."""
    start = data["start"]
    flick = data[which]
    inertia = np.asarray(start["inertia_kgm2"], float)
    r = np.array([flick["point_m"][0], flick["point_m"][1], 0.0])
    u = np.asarray(flick["direction_world"], float)
    j, onset, dur = flick["impulse_Ns"], flick["onset_s"], flick["duration_s"]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, w = y[:4], y[4:7]
        s = (t - onset) / dur
        force = j / dur * (1.0 - math.cos(2 * math.pi * s)) if 0.0 < s < 1.0 else 0.0
        tau = np.cross(r, _rotation(q).T @ (force * u))
        p, qq, rr = w
        omega = np.array([[0, -p, -qq, -rr], [p, 0, rr, -qq], [qq, -rr, 0, p], [rr, qq, -p, 0]])
        return np.concatenate([0.5 * omega @ q, (tau - np.cross(w, inertia * w)) / inertia])

    t0, t_end = start["model_start_s"], data["target_time_s"]
    edges = sorted({t0, t_end, *(e for e in (onset, onset + dur) if t0 < e < t_end)})
    y0 = np.concatenate([start["initial_quat"], np.radians(start["initial_rate_dps"])])
    ts, ys = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        t_eval = np.append(np.arange(a, b, dt_s), b)
        sol = solve_ivp(rhs, (a, b), y0, "DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12)
        ts.append(sol.t[:-1])
        ys.append(sol.y[:, :-1])
        y0 = sol.y[:, -1]
    t = np.append(np.concatenate(ts), t_end)
    w, x, y, z = np.hstack([*ys, y0[:, None]])[:4] / np.linalg.norm(np.hstack([*ys, y0[:, None]])[:4], axis=0)
    return {
        "time_s": t,
        "roll_deg": np.degrees(np.unwrap(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))),
        "pitch_deg": np.degrees(np.arcsin(np.clip(2 * (w * y - x * z), -1, 1))),
    }


def street_plan_errors(data: dict) -> dict[str, float]:
    """The re-simulated plan against its target and its report: ``roll_error_deg`` (re-simulated roll
    at the target minus the target), ``report_roll_deg`` and ``report_pitch_deg`` (the JSON's roll and
    peak |pitch| minus the re-simulation's), for the plan and the rider's inferred flick."""
    out = {}
    for which in ("plan", "inferred"):
        ref = resimulate_street_plan(data, which)
        roll = float(ref["roll_deg"][-1])
        peak = float(np.max(np.abs(ref["pitch_deg"][1:])))
        out[f"{which}_roll_deg"] = roll
        out[f"{which}_report_roll_deg"] = float(data[which]["roll_deg"] - roll)
        out[f"{which}_report_pitch_deg"] = float(data[which]["max_abs_pitch_deg"] - peak)
    out["roll_error_deg"] = out["plan_roll_deg"] - float(data["target_roll_deg"])
    return out
