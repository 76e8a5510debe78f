"""A street plan in words and numbers: the plan's flick beside the rider's, the change between them.

The change is said the way a rider would act on it: along the board ("12 mm nearer the nose"),
across it ("8 mm further out": towards the edge the toe pushes on), the push ("15 % harder"), its
direction ("10 deg further out": the push tilted more across the deck, away from the board's
middle line; "5 deg more towards the nose"), and its timing ("6 ms earlier", "20 ms quicker").  A
change smaller than twice the standard error of the inferred value is within what the recording
pins down, and is said so.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kickflip.planner.plan.street_problem import FLICK, StreetPlanProblem

#: changes below these are "the same": mm, %, deg, ms
SAME = {"mm": 1.0, "pct": 1.0, "deg": 1.0, "ms": 1.0}
#: the aspects of a change: name, its number (`change`), unit, the words for more and for less, what
#: stays "the same", the decision it is the change of
ASPECTS = (
    (
        "point_x",
        "point_x_mm",
        "mm",
        "nearer the nose",
        "nearer the tail",
        "point along the board",
        "point_x_m",
    ),
    ("point_y", "point_out_mm", "mm", "further out", "further in", "point across the deck", "point_y_m"),
    ("impulse", "impulse_pct", "pct", "harder", "softer", "push", "impulse_Ns"),
    ("tilt_out", "tilt_out_board_deg", "deg", "further out", "further in", "direction across", "dir_q"),
    (
        "tilt_nose",
        "tilt_nose_board_deg",
        "deg",
        "more towards the nose",
        "more towards the tail",
        "direction along",
        "dir_p",
    ),
    ("onset", "onset_ms", "ms", "later", "earlier", "onset", "onset_s"),
    ("duration", "duration_ms", "ms", "longer", "quicker", "duration", "duration_s"),
)
#: a change within this many standard errors of the inferred value is within its uncertainty
WITHIN_SE = 2.0


def flick_numbers(problem: StreetPlanProblem, z: np.ndarray) -> dict[str, Any]:
    """A flick (`FLICK` decisions) in the JSON's terms, with its flight from the trick's start."""
    v = FLICK.unpack(np.asarray(z, float))
    ev = problem.evaluate(z)
    u_world = ev["direction_world"]
    tilt = math.degrees(math.atan(math.hypot(v["dir_p"], v["dir_q"])))
    return {
        "impulse_Ns": float(v["impulse_Ns"]),
        "peak_force_N": float(problem.peak_share * v["impulse_Ns"] / v["duration_s"]),
        "onset_s": float(v["onset_s"]),
        "onset_after_start_s": float(v["onset_s"] - problem.start_s),
        "duration_s": float(v["duration_s"]),
        "shape": problem.shape,
        "point_m": [float(v["point_x_m"]), float(v["point_y_m"])],
        "direction_body": [float(c) for c in problem.direction_body(v["dir_p"], v["dir_q"])],
        "direction_board_tilt": [float(v["dir_p"]), float(v["dir_q"])],
        "direction_world": [float(c) for c in u_world],
        "direction_tilt": list(problem.tilts_of(u_world)),
        "direction_from_normal_deg": tilt,
        "angular_impulse_Nms": [float(c) for c in ev["angular_impulse_Nms"]],
        "roll_deg": ev["roll_target_deg"],
        "max_abs_pitch_deg": ev["max_abs_pitch_deg"],
        "pitch_at_target_deg": float(ev["pitch_deg"][-1]),
    }


def _word(delta: float, unit: str, more: str, less: str, what: str, fmt: str = "{:.0f}") -> str:
    if abs(delta) < SAME[unit]:
        return f"the same {what}"
    suffix = {"mm": " mm", "pct": " %", "deg": " deg", "ms": " ms"}[unit]
    return f"{fmt.format(abs(delta))}{suffix} {more if delta > 0 else less}"


def change(problem: StreetPlanProblem, plan_z: np.ndarray) -> dict[str, Any]:
    """The change from the rider's flick to the plan: numbers (``numbers``), phrases (``words``, one per
    aspect, those within the inference's uncertainty marked), a sentence (``sentence``)."""
    fit = problem.fit
    r, p = FLICK.unpack(problem.rider), FLICK.unpack(np.asarray(plan_z, float))
    se = {n: float(fit.stderr.get(f"flick.{n}", 0.0)) for n in FLICK.names}
    out_sign = 1.0 if r["point_y_m"] >= 0 else -1.0  # "out": towards the edge the rider pushed on
    # the push's tilts from the deck's normal: in the board's frame, where the push is fixed (the
    # street fit's and the plan's one form)
    tilt = {k: math.degrees(math.atan(p[k]) - math.atan(r[k])) for k in ("dir_p", "dir_q")}
    # (and, as before the push turned with the deck, the world directions at each pulse's middle as
    # tilts of one frame, `r_ref`)
    world = [problem.tilts_of(problem.evaluate(z)["direction_world"]) for z in (problem.rider, plan_z)]
    tilt_ref = [math.degrees(math.atan(world[1][k]) - math.atan(world[0][k])) for k in range(2)]
    numbers = {
        "point_x_mm": 1e3 * (p["point_x_m"] - r["point_x_m"]),
        "point_out_mm": 1e3 * out_sign * (p["point_y_m"] - r["point_y_m"]),
        "impulse_pct": 100.0 * (p["impulse_Ns"] / r["impulse_Ns"] - 1.0) if r["impulse_Ns"] > 0 else math.inf,
        "peak_force_pct": 100.0
        * ((p["impulse_Ns"] / p["duration_s"]) / (r["impulse_Ns"] / r["duration_s"]) - 1.0)
        if r["impulse_Ns"] > 0
        else math.inf,
        "tilt_nose_deg": tilt_ref[0],
        "tilt_out_deg": out_sign * tilt_ref[1],
        "tilt_nose_board_deg": tilt["dir_p"],
        "tilt_out_board_deg": out_sign * tilt["dir_q"],
        "onset_ms": 1e3 * ((p["onset_s"] - problem.start_s) - (r["onset_s"] - problem.start_s)),
        "duration_ms": 1e3 * (p["duration_s"] - r["duration_s"]),
    }
    words, within = [], []
    for name, key, unit, more, less, what, decision in ASPECTS:
        phrase = _word(numbers[key], unit, more, less, what)
        delta, s = p[decision] - r[decision], se[decision]
        if s > 0 and abs(delta) < WITHIN_SE * s and not phrase.startswith("the same"):
            phrase += " (within the inference's uncertainty)"
            within.append(name)
        words.append(phrase)
    pushed = [w for w in words if not w.startswith("the same")]
    sentence = (
        "Flick " + ", ".join(pushed) + "." if pushed else "The plan is the rider's own flick: no change."
    )
    # what the recording pins down: the roll impulse (the torque about the long axis over the flick)
    roll_p = float(problem.evaluate(plan_z)["angular_impulse_Nms"][0])
    roll_r = float(problem.evaluate(problem.rider)["angular_impulse_Nms"][0])
    se_r = float(fit.derived_stderr.get("roll_impulse_Nms", 0.0))
    pct = 100.0 * (roll_p / roll_r - 1.0) if roll_r else math.inf
    numbers["roll_impulse_pct"] = pct
    determined = _word(pct, "pct", "larger", "smaller", "roll impulse")
    if determined.startswith("the same"):
        determined = "the same roll impulse"
    else:
        determined = "a roll impulse " + determined
    if roll_r and se_r > 0:
        determined += f" (what the recording pins down: yours to +-{100 * se_r / abs(roll_r):.0f} %)"
    if pushed:
        sentence = sentence[:-1] + f", for {determined}."
    return {
        "numbers": numbers,
        "words": words,
        "within_uncertainty": within,
        "roll_impulse": {"plan_Nms": roll_p, "rider_Nms": roll_r, "rider_se_Nms": se_r, "words": determined},
        "sentence": sentence,
    }


def inferred_numbers(problem: StreetPlanProblem) -> dict[str, Any]:
    """The rider's inferred flick (`flick_numbers`) with the street fit's standard errors."""
    fit = problem.fit
    out = flick_numbers(problem, problem.rider)
    se = {n: float(fit.stderr.get(f"flick.{n}", 0.0)) for n in FLICK.names}
    out.update(
        impulse_se_Ns=se["impulse_Ns"],
        onset_se_s=se["onset_s"],
        duration_se_s=se["duration_s"],
        point_se_m=[se["point_x_m"], se["point_y_m"]],
        direction_tilt_se=[se["dir_p"], se["dir_q"]],
        edge=str(fit.edge),
    )
    return out


def at_bound(problem: StreetPlanProblem, z: np.ndarray) -> list[str]:
    """The plan's decisions on a bound of the box, and the peak force at its limit (one phrase each)."""
    lo, hi = problem.bounds()
    words = []
    for k, name in enumerate(FLICK.names):
        span = hi[k] - lo[k]
        if name == "onset_s" and z[k] - lo[k] <= 1e-6 * span:
            words.append(
                f"onset_s at the model's start ({lo[k]:.4g} s): before it the tail is on the ground, which "
                "the model does not describe"
            )
        elif z[k] - lo[k] <= 1e-6 * span:
            words.append(f"{name} at its lower bound {lo[k]:.4g}")
        elif hi[k] - z[k] <= 1e-6 * span:
            words.append(f"{name} at its upper bound {hi[k]:.4g}")
    v = FLICK.unpack(z)
    peak = problem.peak_share * v["impulse_Ns"] / v["duration_s"]
    if peak >= problem.force_max_N * (1 - 1e-4):
        words.append(f"peak force at [plan] force_max_N ({problem.force_max_N:g} N)")
    if math.hypot(v["dir_p"], v["dir_q"]) >= problem.tan_cone * (1 - 1e-4):
        words.append(f"direction on the [plan] cone ({problem.experiment.plan.cone_deg:g} deg)")
    return words
