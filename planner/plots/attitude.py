"""Estimated attitude of a recording against time, with the flip's events marked."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)
from kickflip.sensing.events import Events
from kickflip.sensing.filters.common import Attitude
from kickflip.sensing.filters.ekf import as_flights
from kickflip.sensing.recording import Recording

_COLORS = ("tab:blue", "tab:orange", "tab:green")
_NAMES = ("roll", "pitch", "yaw")
_LABEL = {"ekf": "default EKF", "complementary": "paper complementary", "kalman": "paper Kalman"}


def attitude_figure(
    att: Attitude,
    others: Sequence[Attitude] = (),
    events: Events | Sequence[Events] | None = None,
    rec: Recording | None = None,
    title: str = "",
) -> Figure:
    """Top: roll, pitch, yaw (deg) of ``att`` (solid) and ``others`` (dashed); bottom: the
    accelerometer magnitude (g), where the default filter trusted it, and the events."""
    fig, (ax, ax_a) = plt.subplots(
        2, 1, figsize=(9, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]}
    )
    e = att.euler_deg
    for k in range(3):
        ax.plot(
            att.time_s,
            e[:, k],
            "-",
            color=_COLORS[k],
            lw=1.6,
            label=f"{_NAMES[k]} ({_LABEL.get(att.filter, att.filter)})",
        )
    for o in others:
        eo = o.euler_deg
        for k in range(3):
            ax.plot(
                o.time_s,
                eo[:, k],
                "--",
                color=_COLORS[k],
                lw=1.0,
                alpha=0.8,
                label=f"{_NAMES[k]} ({_LABEL.get(o.filter, o.filter)})",
            )
    if rec is not None:
        anorm = np.linalg.norm(rec.acc_g, axis=1)
        ax_a.plot(rec.time_s, anorm, color="0.3", lw=1.0, label="|a| (g)")
        if att.accel_used is not None:
            used = np.where(att.accel_used, anorm, np.nan)
            ax_a.plot(rec.time_s, used, ".", color="tab:green", ms=3, label="used by the filter")
        sat = rec.gyro_saturated.any(axis=1)
        if sat.any():
            ax_a.plot(rec.time_s[sat], anorm[sat], "x", color="tab:red", ms=4, label="gyro at full scale")
        ax_a.set_ylabel("|a| (g)")
    for a in (ax, ax_a):
        for i, ev in enumerate(as_flights(events)):
            a.axvspan(
                ev.flick_start_s,
                ev.flick_end_s,
                color="0.85",
                zorder=0,
                label="flick" if a is ax and i == 0 else None,
            )
            if ev.landing_s is not None:
                a.axvline(
                    ev.landing_s,
                    color="tab:red",
                    ls=":",
                    lw=1.2,
                    label="landing" if a is ax and i == 0 else None,
                )
        a.grid(alpha=0.3)
    ax.set_ylabel("angle (deg, ZYX, unwrapped)")
    ax_a.set_xlabel("time (s)")
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    ax_a.legend(fontsize=7, loc="upper left")
    ax.set_title(title or "attitude")
    fig.tight_layout()
    return fig
