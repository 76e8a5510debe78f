"""Angles and rates of simulated flips against time."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)
from kickflip.dynamics.simulate import Trajectory

_AXES = ("roll / x", "pitch / y", "yaw / z")
_STYLE = {"rigid": "-", "paper": "--"}


def trajectory_figure(
    trajs: Sequence[Trajectory], title: str = "", flick: tuple[float, float] | None = None
) -> Figure:
    """Two panels: ZYX angles (deg) and body rates (deg/s) against time, one line style per model."""
    fig, (ax_a, ax_r) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for tr in trajs:
        ls = _STYLE.get(tr.model, "-")
        for k in range(3):
            ax_a.plot(
                tr.time_s,
                tr.euler_deg[:, k],
                ls,
                color=colors[k],
                label=f"{_AXES[k].split()[0]} ({tr.model})",
            )
            ax_r.plot(tr.time_s, tr.rates_dps[:, k], ls, color=colors[k], label=f"{'pqr'[k]} ({tr.model})")
    for ax in (ax_a, ax_r):
        if flick is not None:
            ax.axvspan(flick[0], flick[1], color="0.85", zorder=0, label="flick")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=2, loc="best")
    ax_a.set_ylabel("angle (deg, ZYX)")
    ax_r.set_ylabel("body rate (deg/s)")
    ax_r.set_xlabel("time (s)")
    ax_a.set_title(title or "simulated flip")
    fig.tight_layout()
    return fig
