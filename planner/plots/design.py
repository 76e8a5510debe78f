"""The design figure: the two explanations' predicted gyro rates under the recording's own flick
and under the designed one, with their difference against the noise, one row of panels per pair."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)

_COLOURS = ("tab:blue", "tab:orange", "tab:green")
_AXES = ("x (roll)", "y (pitch)", "z (yaw)")


def _flick_text(f) -> str:
    tilt = float(np.degrees(np.arccos(min(1.0, -f.direction[2]))))
    return (
        f"{f.force_N:.2f} N for {1e3 * f.duration_s:.0f} ms at ({1e3 * f.point_m[0]:.0f}, "
        f"{1e3 * f.point_m[1]:.0f}) mm, {tilt:.0f} deg off vertical"
    )


def design_figure(report) -> Figure:
    """Per pair: left the recording's own flick, right the designed flick; top the predicted rates
    of model A (solid) and model B (dashed) per axis as fitted to the recording, bottom their
    difference after both are refitted to come closest (what the separation measures) against the
    +-1 noise band."""
    pairs = report.pairs
    if not pairs:
        fig = plt.figure(figsize=(8, 2.5))
        fig.text(0.5, 0.5, f"{report.source}\n{report.message}", ha="center", va="center", wrap=True)
        return fig
    fig, axes = plt.subplots(
        2 * len(pairs),
        2,
        figsize=(13, 5.5 * len(pairs)),
        gridspec_kw={"height_ratios": [3, 2] * len(pairs)},
        squeeze=False,
    )
    for i, p in enumerate(pairs):
        a, b = p.effects
        for j, (key, flick, sep) in enumerate(
            (
                ("current", p.current, p.current_separation),
                ("designed", p.designed, p.designed_separation),
            )
        ):
            tr = p.traces[key]
            t_ms = 1e3 * np.asarray(tr["time_s"])
            top, bottom = axes[2 * i, j], axes[2 * i + 1, j]
            for k in range(3):
                c = _COLOURS[k]
                top.plot(t_ms, tr["a_dps"][:, k], "-", color=c, lw=1.6, label=f"{_AXES[k]}: A")
                top.plot(t_ms, tr["b_dps"][:, k], "--", color=c, lw=1.2, label=f"{_AXES[k]}: B")
                diff = tr["a_refit_dps"][:, k] - tr["b_refit_dps"][:, k]
                bottom.plot(t_ms, diff, "-", color=c, lw=1.2, label=f"{_AXES[k]}")
            noise = report.noise_dps
            bottom.axhspan(-noise, noise, color="0.85", label=f"+-noise ({noise:.2f} deg/s)")
            for ax in (top, bottom):
                ax.axvline(1e3 * tr["flick_end_s"], color="0.5", lw=0.8, ls=":")
                ax.grid(alpha=0.3)
            which = "the recording's own flick" if key == "current" else "the designed flick"
            top.set_title(
                f"A = + {a}, B = + {b}: {which}\n{_flick_text(flick)}\nseparation chi-square "
                f"{sep.chi2:.3g} ({sep.sigma:.1f} sigma; {sep.fixed:.3g} without the refit)",
                fontsize=9,
            )
            top.set_ylabel("predicted rate (deg/s)")
            bottom.set_ylabel("A - B refitted (deg/s)")
            bottom.set_xlabel("time from the flick start (ms); dotted: flick end")
            if j == 0:
                top.legend(fontsize=7, ncol=2, loc="best")
                bottom.legend(fontsize=8, loc="best")
    fig.suptitle(
        f"kickflip design: {report.source}: both explanations fitted to it (top); their difference "
        "after refitting both to come closest (bottom)",
        fontsize=11,
    )
    fig.tight_layout()
    return fig
