"""The tricks of a session: the timeline with every trick shaded and labelled, and a panel per trick."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)
from kickflip.dynamics.experiment import Experiment
from kickflip.sensing.recording import Recording
from kickflip.sensing.sessions.mounting import axes_matrix, tilt_matrix
from kickflip.sensing.sessions.report import TrickReport
from kickflip.sensing.sessions.samples import sample_quality

_COLORS = ("tab:blue", "tab:orange", "tab:green")
#: trick panels per row
_COLUMNS = 4


def _board_signals(rec: Recording, exp: Experiment, report: TrickReport):
    keep = sample_quality(rec).keep
    tilt = tilt_matrix(*np.radians(report.mounting["tilt_deg"]))
    m = tilt @ axes_matrix(exp.sensor.axes)
    bias = np.asarray(report.gyro_bias.get("bias_dps", np.zeros(3)), float)
    t = rec.time_s[keep]
    rates = (rec.gyro_dps[keep] - (np.linalg.inv(axes_matrix(exp.sensor.axes)) @ bias)) @ m.T
    return t, rates, np.linalg.norm(rec.acc_g[keep], axis=1)


def tricks_figure(rec: Recording, exp: Experiment, report: TrickReport, title: str = "") -> Figure:
    """Top: board rates (deg/s) and |a| (g) over the whole recording, each trick shaded and labelled
    with its kind, roll and airtime; below: one panel per trick from before the pop to after the
    landing, with the pop, takeoff, free fall and landing marked."""
    t, rates, amag = _board_signals(rec, exp, report)
    tricks = report.tricks
    rows = (len(tricks) + _COLUMNS - 1) // _COLUMNS
    fig = plt.figure(figsize=(13, 4.6 + 2.8 * rows))
    gs = fig.add_gridspec(
        2 + rows, _COLUMNS, height_ratios=[2.2, 1.0] + [1.6] * rows, hspace=0.6, wspace=0.45
    )
    ax_w = fig.add_subplot(gs[0, :])
    ax_a = fig.add_subplot(gs[1, :], sharex=ax_w)
    for k, name in enumerate("xyz"):
        ax_w.plot(t, rates[:, k], color=_COLORS[k], lw=0.8, label=f"rate {name} (board)")
    ax_a.plot(t, amag, color="0.3", lw=0.8, label="|a|")
    top = float(np.max(np.abs(rates))) if len(rates) else 1.0
    for i, tr in enumerate(tricks, start=1):
        for ax in (ax_w, ax_a):
            ax.axvspan(tr.pop_s, tr.landing_s, color="tab:red", alpha=0.15, lw=0)
        ax_w.text(
            0.5 * (tr.pop_s + tr.landing_s),
            top * (1.02 if i % 2 else 0.82),
            f"{i} {tr.kind}\n{tr.roll_deg:.0f} deg, {1e3 * tr.airtime_s:.0f} ms",
            ha="center",
            va="bottom",
            fontsize=7,
        )
    ax_w.set_ylim(-1.15 * top, 1.45 * top)
    ax_w.set_ylabel("rate (deg/s)")
    ax_w.legend(loc="lower left", fontsize=7, ncol=3)
    ax_a.set_ylabel("|a| (g)")
    ax_a.set_xlabel("time (s)")
    n_found = f"{len(tricks)} trick{'s' if len(tricks) != 1 else ''}"
    ax_w.set_title(
        f"{title}: {n_found}; gyro bias from {report.gyro_bias.get('from', '-')}" if title else n_found
    )
    for i, tr in enumerate(tricks):
        ax = fig.add_subplot(gs[2 + i // _COLUMNS, i % _COLUMNS])
        sel = (t > tr.pop_s - 0.15) & (t < tr.landing_s + 0.2)
        for k in range(3):
            ax.plot(t[sel], rates[sel, k], ".-", color=_COLORS[k], lw=0.8, ms=2)
        ax2 = ax.twinx()
        ax2.plot(t[sel], amag[sel], color="0.5", lw=0.7)
        ax2.set_ylim(0, max(float(amag[sel].max()) if sel.any() else 1.0, 2.0) * 2.2)
        ax2.tick_params(labelsize=6, colors="0.4")
        ax2.yaxis.set_major_locator(MaxNLocator(4))
        ax.yaxis.set_major_locator(MaxNLocator(5))
        column = i % _COLUMNS
        if column == 0:
            ax.set_ylabel("rate (deg/s)", fontsize=7)
        if column == _COLUMNS - 1 or i == len(tricks) - 1:
            ax2.set_ylabel("|a| (g, grey)", fontsize=7, color="0.4")
        if i + _COLUMNS >= len(tricks):
            ax.set_xlabel("time (s)", fontsize=7)
        for when, style, label in (
            (tr.pop_s, "k-", "pop"),
            (tr.takeoff_s, "k--", "takeoff"),
            (tr.free_fall_s, "k:", "free fall"),
            (tr.landing_s, "r-", "landing"),
        ):
            ax.axvline(when, color=style[0], ls=style[1:], lw=0.9, label=label)
        ax.set_title(
            f"{i + 1} {tr.kind}: roll {tr.roll_deg:.0f}, heading {tr.yaw_deg:.0f} deg, "
            f"air {1e3 * tr.airtime_s:.0f} ms{'' if tr.landed else ' (not landed)'}",
            fontsize=7,
        )
        ax.tick_params(labelsize=6)
        if i == 0:
            ax.legend(fontsize=6, loc="lower left")
    return fig
