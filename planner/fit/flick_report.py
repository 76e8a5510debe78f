"""What a street fit says about the flick: the JSON of ``kickflip flick`` and its sentences.

The point and the magnitude of a toe's push trade off through the torque: a push twice as hard
half as far from the long axis turns the board the same way.  What one recording determines is
the angular impulse about the long axis (``roll_impulse_Nms``: the torque ``y F`` over the flick,
from the roll rate's change and the board's roll inertia); the point and the impulse separately
follow only from what the other axes and the shape of the rise add, and their correlation says
how little that is.  A parameter is "not pinned down" when its standard error exceeds half its
range of plausible values (`LOOSE_SHARE`) or it correlates beyond `TIGHT_CORRELATION` with another.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from kickflip.planner.fit.street import FLICK_NAMES, GYRO_SCALE_TOLERANCE, StreetFit, edge_sign

#: a parameter whose standard error is beyond this share of its plausible span is not pinned down
LOOSE_SHARE = 0.25
#: the roll impulse's relative standard error beyond this many times the roll-rate change's: the
#: board's absolute inertia is not fixed by the rates (an inertia effect fitted), and the summary says so
INERTIA_SHARE = 2.0
#: correlations beyond this are reported as a trade-off
TIGHT_CORRELATION = 0.95
#: plausible span of each flick parameter (for `LOOSE_SHARE`)
SPANS = {
    "flick.impulse_Ns": None,  # relative: its own value
    "flick.onset_s": 0.02,
    "flick.duration_s": 0.03,
    "flick.shape": 1.0,
    "flick.point_x_m": 0.2,
    "flick.point_y_m": 0.1,
    "flick.dir_p": 1.0,
    "flick.dir_q": 1.0,
}
WORDS = {
    "flick.impulse_Ns": "the push's impulse",
    "flick.onset_s": "its onset",
    "flick.duration_s": "its duration",
    "flick.shape": "its shape (0 a half-sine, 1 a raised cosine)",
    "flick.point_x_m": "the point along the board",
    "flick.point_y_m": "the point across the deck",
    "flick.dir_p": "the direction's tilt towards the nose",
    "flick.dir_q": "the direction's tilt across the deck",
}


def _not_pinned(fit: StreetFit) -> list[str]:
    out = []
    for n in FLICK_NAMES:
        se = fit.stderr.get(n, 0.0)
        span = SPANS[n] if SPANS[n] is not None else abs(fit.params[n])
        if n in fit.names and (se > LOOSE_SHARE * span or not np.isfinite(se)):
            out.append(n)
    return out


def _trade_offs(fit: StreetFit) -> list[tuple[str, str, float]]:
    pairs = []
    names = [n for n in FLICK_NAMES if n in fit.names]
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            c = fit.correlation_of(a, b)
            if abs(c) > TIGHT_CORRELATION:
                pairs.append((a, b, c))
    return pairs


def flick_json(fit: StreetFit, stance: str) -> dict[str, Any]:
    """The JSON of ``kickflip flick`` (docs/interfaces.md)."""
    p, se, d, dse = fit.params, fit.stderr, fit.derived, fit.derived_stderr
    w = fit.window
    corr = (
        fit.correlation_of("flick.point_y_m", "flick.impulse_Ns") if "flick.point_y_m" in fit.names else 0.0
    )
    return {
        "source": w.source,
        "trick": w.index,
        "kind": w.trick.kind,
        "window": {
            "pop_s": w.pop_s,
            "takeoff_s": w.takeoff_s,
            "free_fall_s": w.free_fall_s,
            "landing_s": w.landing_s,
            "model_start_s": w.start_s,
            "fit_end_s": w.end_s,
            "samples": int(len(w.time_s)),
            "initial_quat": [float(x) for x in w.quat0],
            "initial_rate_dps": [float(x) for x in np.degrees(w.omega0_rps)],
        },
        "flick": {
            "impulse_Ns": p["flick.impulse_Ns"],
            "impulse_se_Ns": se["flick.impulse_Ns"],
            "peak_force_N": d["peak_force_N"],
            "peak_force_se_N": dse["peak_force_N"],
            "onset_s": p["flick.onset_s"],
            "onset_se_s": se["flick.onset_s"],
            "duration_s": p["flick.duration_s"],
            "duration_se_s": se["flick.duration_s"],
            "point_m": [p["flick.point_x_m"], p["flick.point_y_m"]],
            "point_se_m": [se["flick.point_x_m"], se["flick.point_y_m"]],
            "direction_world": list(fit.direction_world),
            "direction_tilt": [p["flick.dir_p"], p["flick.dir_q"]],
            "direction_tilt_se": [se["flick.dir_p"], se["flick.dir_q"]],
            "direction_from_normal_deg": _tilt_deg(p),
            "edge": fit.edge,
            "edge_y_sign": edge_sign(fit.edge, stance),
            "shape": "half-sine to raised cosine blend",
            "shape_value": p.get("flick.shape", 1.0),
            "shape_se": se.get("flick.shape", 0.0),
        },
        "determined": {
            "roll_impulse_Nms": d["roll_impulse_Nms"],
            "roll_impulse_se_Nms": dse["roll_impulse_Nms"],
            "roll_rate_change_dps": d["roll_rate_change_dps"],
            "roll_rate_change_se_dps": dse["roll_rate_change_dps"],
            "roll_inertia_kgm2": fit.roll_inertia_kgm2,
            "pitch_impulse_Nms": d["pitch_impulse_Nms"],
            "pitch_impulse_se_Nms": dse["pitch_impulse_Nms"],
            "yaw_impulse_Nms": d["yaw_impulse_Nms"],
            "yaw_impulse_se_Nms": dse["yaw_impulse_Nms"],
            "point_impulse_correlation": corr,
            "gyro_scale_tolerance": 0.0 if "gyro_scale" in fit.effects else GYRO_SCALE_TOLERANCE,
        },
        "not_determined": _not_pinned(fit),
        "trade_offs": [{"a": a, "b": b, "correlation": c} for a, b, c in _trade_offs(fit)],
        "edges": [
            {"edge": e.edge, "cost": e.cost, "at_bound": list(e.at_bound), "evaluations": e.iterations}
            for e in fit.edges
        ],
        "initial_rates_dps": [
            float(np.degrees(p[n]))
            for n in ("initial.rate_x_rps", "initial.rate_y_rps", "initial.rate_z_rps")
        ],
        "effects": list(fit.effects),
        "params": dict(p),
        "stderr": dict(se),
        "rms_dps": fit.rms_dps,
        "rms_flight_dps": fit.rms_flight_dps,
        "rms_flight_per_axis_dps": list(fit.rms_flight_per_axis_dps),
        "noise_dps": [float(x) for x in fit.sigma_dps],
        "noise_ratio": fit.noise_ratio,
        "chi2": fit.chi2,
        "stderr_scale": fit.stderr_scale,
        "solve_time_s": fit.solve_time_s,
        "summary": flick_sentences(fit),
        "warnings": list(fit.warnings),
    }


def _tilt_deg(p: dict[str, float]) -> float:
    """The push's angle from the deck's downward normal, deg."""
    return float(np.degrees(np.arctan(np.hypot(p["flick.dir_p"], p["flick.dir_q"]))))


def flick_sentences(fit: StreetFit) -> list[str]:
    """The flick in words and numbers: what the recording determines and what it does not."""
    p, se, d, dse = fit.params, fit.stderr, fit.derived, fit.derived_stderr
    rel_impulse = dse["roll_impulse_Nms"] / max(abs(d["roll_impulse_Nms"]), 1e-12)
    rel_rate = dse["roll_rate_change_dps"] / max(abs(d["roll_rate_change_dps"]), 1e-12)
    if rel_impulse > INERTIA_SHARE * rel_rate:
        # the board's absolute inertia is free (an inertia effect fitted): the rate change is what is left
        determined = (
            f"determined: the roll rate changed by {d['roll_rate_change_dps']:.0f} +- "
            f"{dse['roll_rate_change_dps']:.0f} deg/s; the roll impulse {d['roll_impulse_Nms']:.4f} +- "
            f"{dse['roll_impulse_Nms']:.4f} N m s carries the board's roll inertia "
            f"({fit.roll_inertia_kgm2:.4g} kg m^2 as fitted), which the rates do not fix with "
            f"{', '.join(fit.effects)} fitted (a free board's rates show only the inertias' ratios): its "
            "standard error holds the spread the inertia's bounds allow"
        )
    else:
        determined = (
            f"determined: the roll impulse (the torque about the long axis over the flick, y x impulse) "
            f"{d['roll_impulse_Nms']:.4f} +- {dse['roll_impulse_Nms']:.4f} N m s: the roll rate changed by "
            f"{d['roll_rate_change_dps']:.0f} +- {dse['roll_rate_change_dps']:.0f} deg/s with the board's "
            f"roll inertia {fit.roll_inertia_kgm2:.4g} kg m^2 (an error in that inertia scales the impulse, "
            "not the rate change; the standard errors include the gyro's "
            f"+-{100 * GYRO_SCALE_TOLERANCE:.0f} % sensitivity tolerance)"
        )
    lines = [
        f"the toe pushed on the {fit.edge}-side edge (weighted SSR "
        + ", ".join(f"{e.edge} {e.cost:.4g}" for e in fit.edges)
        + ")",
        determined,
        f"the push: impulse {p['flick.impulse_Ns']:.3f} +- {se['flick.impulse_Ns']:.3f} N s (peak "
        f"{d['peak_force_N']:.0f} +- {dse['peak_force_N']:.0f} N), from {p['flick.onset_s']:.4f} +- "
        f"{se['flick.onset_s']:.4f} s for {1e3 * p['flick.duration_s']:.1f} +- "
        f"{1e3 * se['flick.duration_s']:.1f} ms, at [{1e3 * p['flick.point_x_m']:.0f} +- "
        f"{1e3 * se['flick.point_x_m']:.0f}, {1e3 * p['flick.point_y_m']:.0f} +- "
        f"{1e3 * se['flick.point_y_m']:.0f}] mm, tilted {_tilt_deg(p):.0f} deg from the deck's "
        "downward normal",
    ]
    if "flick.point_y_m" in fit.names:
        c = fit.correlation_of("flick.point_y_m", "flick.impulse_Ns")
        lines.append(
            f"point across the deck and impulse trade off through the torque (correlation {c:+.3f}): the "
            "recording fixes their product far better than either"
        )
    lines.append(
        "the roll impulse is all that rolled the board while the feet were on as the model sees it: "
        "a back foot's scoop pushing across the tail at deck height rolls it too, and without a scoop in "
        "the model the gyro cannot tell the two apart"
        + ("" if any("scoop" in e for e in fit.effects) else " (no scoop fitted)")
    )
    loose = _not_pinned(fit)
    if loose:
        lines.append("not pinned down by this recording: " + ", ".join(WORDS[n] for n in loose))
    lines.append(
        "the onset and duration are as the gyro saw them: a sensor low-pass filter delays and widens them "
        "(its delay is not known unless [sensor] delay_ms says)"
    )
    return lines
